"""A real package: the wheel ships models/ and diagrams/, and an installed `scenex` runs anywhere."""

import json
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest
import tomllib

import scenex_drake
from scenex_drake import DIAGRAMS_DIR, MODELS_DIR

REPO = Path(__file__).resolve().parents[1]


def test_every_sub_package_and_data_folder_is_in_the_wheel_list():
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    code = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "scenex_drake").rglob("__init__.py")}
    data = {"scenex_drake.models", "scenex_drake.models.textures", "scenex_drake.diagrams"}
    assert listed == code | data
    assert config["package-dir"] == {"scenex_drake.models": "models", "scenex_drake.diagrams": "diagrams"}


def test_source_checkout_finds_models_and_diagrams_at_the_top_level():
    # in a checkout (PYTHONPATH or editable install) the folders sit next to the package
    assert MODELS_DIR == REPO / "models" and (MODELS_DIR / "package.xml").is_file()
    assert DIAGRAMS_DIR == REPO / "diagrams" and (DIAGRAMS_DIR / "tabletop_paper_demo.yaml").is_file()
    assert Path(scenex_drake.__file__).resolve().parent == REPO / "scenex_drake"


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_simulates_from_any_folder(tmp_path):
    import setuptools

    assert int(setuptools.__version__.split(".")[0]) >= 77, "the offline wheel build needs setuptools>=77"
    # build from a copy: setuptools writes build/ and *.egg-info next to the sources
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "scenex_drake", "models", "diagrams"):
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(REPO / name, src / name)
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "-q", "-w", str(wheels), str(src)], check=True, timeout=120, cwd=tmp_path)
    (wheel,) = wheels.glob("scenex_drake-*.whl")

    # no PYTHONPATH: the checkout under test must not be importable in the fresh venv
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["DRAKE_ALLOW_NETWORK"] = "none"
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index",
                    "-q", str(wheel)], check=True, timeout=120, env=env)
    # the heavy dependencies (drake, numpy, ...) come from this interpreter's site-packages,
    # added as a plain path: its .pth files (the editable install's finder) are not run
    import pydrake

    deps = Path(pydrake.__file__).resolve().parents[1]
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             check=True, capture_output=True, text=True).stdout.strip()
    Path(purelib, "zz_host_dependencies.pth").write_text(f"{deps}\n")

    where = subprocess.run([str(python), "-c", "import scenex_drake as s; print(s.__file__); print(s.MODELS_DIR)"],
                           check=True, capture_output=True, text=True, env=env, cwd=tmp_path).stdout.split()
    assert all(Path(p).is_relative_to(env_dir) for p in where), where

    work = tmp_path / "elsewhere"
    work.mkdir()
    done = subprocess.run([str(env_dir / "bin" / "scenex"), "simulate", "--budget", "0", "--out", "out",
                           "--no-record", "--quiet"], capture_output=True, text=True, env=env, cwd=work,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    metrics = json.loads((work / "out" / "metrics.json").read_text())
    assert metrics["scenario"] == "tabletop_paper_demo"
    assert metrics["final"]["measurements"] == 0
    assert 0.5 < metrics["vision_og_auc"] <= 1.0
