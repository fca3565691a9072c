"""Starting Drake's Meshcat server for the commands: localhost only, clear errors."""

from __future__ import annotations

from scenex_drake.errors import ScenexError


def start_meshcat(port: int, alternative: str = ""):
    """A Meshcat on localhost, or a one-line error saying why it could not start."""
    from pydrake.geometry import Meshcat, MeshcatParams

    try:
        return Meshcat(MeshcatParams(host="localhost", port=port or None))
    except RuntimeError as exc:
        if "DRAKE_ALLOW_NETWORK" in str(exc):
            hint = f" or pass {alternative}" if alternative else ""
            raise ScenexError("Meshcat is disabled by DRAKE_ALLOW_NETWORK; add 'meshcat' to it "
                              f"(it serves on localhost only){hint}") from None
        where = f"localhost:{port}" if port else "a free localhost port"
        raise ScenexError(f"Meshcat could not listen on {where} ({exc}); is the port in use?") from None
