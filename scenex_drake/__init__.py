"""scenex_drake: multi-modal tabletop scene exploration (Bohg et al., IROS 2010) in Drake."""

from pathlib import Path

__version__ = "0.1.0"

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_DIR = PACKAGE_DIR.parent
MODELS_DIR = REPO_DIR / "models"
DIAGRAMS_DIR = REPO_DIR / "diagrams"
