"""Pictures of grids, in the colours of the paper's Fig. 2: grey levels for the
occupancy probability (white = empty, black = occupied), blue for unseen cells."""

from __future__ import annotations

from pathlib import Path

import numpy as np

UNKNOWN_RGB = (0.25, 0.45, 0.95)


def grid_rgb(prob, known=None) -> np.ndarray:
    """(rows, cols, 3) float image; row 0 (table -y) at the bottom when shown with origin='lower'."""
    p = np.clip(np.asarray(prob, dtype=float), 0.0, 1.0)
    rgb = np.repeat((1.0 - p)[..., None], 3, axis=2)
    if known is not None:
        rgb[~np.asarray(known, dtype=bool)] = UNKNOWN_RGB
    return rgb


def save_grid_png(path, values, known=None, title: str = "", kind: str = "occupancy", truth=None,
                  extent=None) -> Path:
    """Writes one grid as a PNG.

    Args:
        path: output file.
        values: (rows, cols) probabilities (kind 'occupancy') or any scalar
            field (kind 'field', e.g. the GP variance, drawn with a colour bar).
        known: known mask; unknown cells are drawn blue (occupancy only).
        truth: optional true footprint mask, outlined in red.
        extent: (x0, x1, y0, y1) in metres for the axes; default cell indices.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5, 5 * values.shape[0] / max(values.shape[1], 1) + 0.4))
    if kind == "occupancy":
        ax.imshow(grid_rgb(values, known), origin="lower", extent=extent, interpolation="nearest")
    else:
        im = ax.imshow(np.asarray(values, float), origin="lower", extent=extent, interpolation="nearest",
                       cmap="viridis")
        fig.colorbar(im, ax=ax, shrink=0.8)
    if truth is not None and np.any(truth):
        ax.contour(np.asarray(truth, float), levels=[0.5], colors="red", linewidths=1.0, origin="lower",
                   extent=extent)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)" if extent else "col")
    ax.set_ylabel("y (m)" if extent else "row")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
