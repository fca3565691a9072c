"""Files a vision run leaves behind: images, labelled cloud, grids (as Fig. 2)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from scenex_drake.core.grid import OccupancyGrid
from scenex_drake.plots import UNKNOWN_RGB as PLOT_UNKNOWN_RGB
from scenex_drake.plots import grid_rgb
from scenex_drake.vision import segmentation as seg
from scenex_drake.vision.projection import LABEL_OBJECT, LABEL_SURFACE

#: RGB of never-seen cells (Fig. 2: "blue labels are unseen cells")
UNKNOWN_RGB = tuple(int(round(255 * v)) for v in PLOT_UNKNOWN_RGB)
#: overlay colours of the segmentation labels (RGB)
SEG_RGB = {seg.FIGURE: (255, 40, 40), seg.BACKGROUND: (60, 60, 200), seg.SURFACE: (40, 200, 60)}


def grid_image(grid: OccupancyGrid, scale: int = 8) -> np.ndarray:
    """RGB uint8 image of a grid in the colours of ``scenex_drake.plots.grid_rgb``
    (grey level = 1 - P(occ), blue unknown); the table's +y points up, +x right."""
    img = np.round(255 * grid_rgb(grid.prob(), grid.observed)).astype(np.uint8)[::-1]
    return np.kron(img, np.ones((scale, scale, 1), np.uint8))


def segmentation_overlay(rgb: np.ndarray, labels: np.ndarray, alpha: float = 0.45) -> np.ndarray:
    """The left image with the segmentation labels blended in (UNSEEN left as is)."""
    out = rgb[..., :3].astype(float).copy()
    for lab, col in SEG_RGB.items():
        m = labels == lab
        out[m] = (1 - alpha) * out[m] + alpha * np.asarray(col, float)
    return np.round(out).astype(np.uint8)


def write_png(path, rgb: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path


def write_ply(path, p_W: np.ndarray, rgb: np.ndarray, labels: np.ndarray) -> Path:
    """ASCII PLY with x y z (m, world), red green blue (uint8) and an int label."""
    path = Path(path)
    header = ("ply\nformat ascii 1.0\n"
              f"element vertex {len(p_W)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\n"
              "property int label\nend_header\n")
    with open(path, "w") as f:
        f.write(header)
        rows = np.column_stack([p_W, rgb, labels])
        np.savetxt(f, rows, fmt=["%.5f"] * 3 + ["%d"] * 4)
    return path


def top_view_png(path, p_W: np.ndarray, labels: np.ndarray, title: str = "labelled cloud, top view") -> Path:
    """Scatter plot of the cloud seen from above, coloured by label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    groups = [(labels < LABEL_SURFACE, "background", "0.6"), (labels == LABEL_SURFACE, "table", "tab:green")]
    for k in np.unique(labels[labels >= LABEL_OBJECT]):
        groups.append((labels == k, f"object {k - LABEL_OBJECT}", None))
    for m, name, col in groups:
        if np.any(m):
            step = max(1, int(m.sum() // 20000))
            ax.scatter(p_W[m, 0][::step], p_W[m, 1][::step], s=0.5, c=col, label=name)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, world)")
    ax.set_ylabel("y (m, world)")
    ax.set_title(title)
    ax.legend(markerscale=10, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
