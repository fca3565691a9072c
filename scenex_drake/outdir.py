"""Output folders: made once, checked, with one line when that cannot be done."""

from __future__ import annotations

from pathlib import Path

from scenex_drake.errors import ScenexError


def make_out_dir(out) -> Path:
    """Creates the folder ``out`` (and its parents) or checks it is one; ScenexError naming ``--out`` otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ScenexError(f"--out {str(out)!r} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenexError(f"--out {str(out)!r} cannot be created: {exc.strerror or exc}") from None
    return out
