"""scenex_drake: multi-modal tabletop scene exploration (Bohg et al., IROS 2010) in Drake."""

from importlib import resources
from pathlib import Path

__version__ = "0.1.0"


def _data_dir(name: str) -> Path:
    """The folder ``name`` ('models' or 'diagrams') as a real directory.

    A wheel ships the repository's top-level ``models/`` and ``diagrams/`` as the
    package data ``scenex_drake/models`` and ``scenex_drake/diagrams`` (see
    pyproject.toml); a source checkout (editable install, PYTHONPATH) has them
    next to the package instead.
    """
    installed = resources.files(__name__).joinpath(name)
    if installed.is_dir():
        return Path(str(installed))
    return Path(__file__).resolve().parent.parent / name


PACKAGE_DIR = Path(__file__).resolve().parent
#: our SDF models and their package.xml (Drake package ``scenex``)
MODELS_DIR = _data_dir("models")
#: the shipped scenario YAML files
DIAGRAMS_DIR = _data_dir("diagrams")
