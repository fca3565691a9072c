"""Taxel binning: a hydroelastic contact surface becomes a tactile pressure image.

Pad frame P (used by every function here): x runs across the pad (taxel
columns), y along the pad (taxel rows), z along the pad's outward normal.
Taxel ``(r, c)`` covers ``x in [x0 + c*pitch, x0 + (c+1)*pitch)``,
``y in [y0 + r*pitch, y0 + (r+1)*pitch)``; z is ignored (a face is projected
onto the sensing plane). A taxel reports the force on it divided by its area,
i.e. the pressure averaged over the whole taxel (uncovered parts count as
zero), so ``image.sum() * pitch**2`` is the normal force carried by the pad.

Faces much larger than a taxel would drop their whole force into one taxel;
:func:`subdivide_triangles` splits them into sub-triangles no longer than a
given edge (a quarter pitch by default: a uniform pressure then reads
within 10 % on every taxel) with the pressure interpolated linearly,
which integrates a linear pressure field exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from scenex_drake.errors import ScenexError

#: subdivision of one triangle is capped at MAX_SPLIT x MAX_SPLIT pieces.
MAX_SPLIT = 64


@dataclass(frozen=True)
class TaxelGrid:
    """A pad's taxel layout in its pad frame P.

    Attributes:
        rows: taxels along the pad (y).
        cols: taxels across the pad (x).
        pitch: taxel edge length (m).
        origin: (x0, y0), corner of taxel (0, 0) in P (m); ``None`` centres
            the grid on P's origin.
    """

    rows: int
    cols: int
    pitch: float
    origin: tuple[float, float] | None = None

    def __post_init__(self):
        if int(self.rows) < 1 or int(self.cols) < 1:
            raise ScenexError(f"taxel grid needs rows, cols >= 1, got {self.rows!r} x {self.cols!r}")
        if not (np.isfinite(self.pitch) and self.pitch > 0):
            raise ScenexError(f"taxel pitch must be a positive length in metres, got {self.pitch!r}")
        object.__setattr__(self, "rows", int(self.rows))
        object.__setattr__(self, "cols", int(self.cols))
        object.__setattr__(self, "pitch", float(self.pitch))
        if self.origin is None:
            object.__setattr__(self, "origin", (-0.5 * self.cols * self.pitch, -0.5 * self.rows * self.pitch))
        else:
            object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def size(self) -> int:
        return self.rows * self.cols

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.cols

    @property
    def taxel_area(self) -> float:
        return self.pitch**2

    def taxel_center(self, row: int, col: int) -> np.ndarray:
        """Centre (x, y) of taxel (row, col) in P (m)."""
        x0, y0 = self.origin
        return np.array([x0 + (col + 0.5) * self.pitch, y0 + (row + 0.5) * self.pitch])

    def locate(self, xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside) of points ``xy`` (n, >=2) in P."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        x0, y0 = self.origin
        col = np.floor((xy[:, 0] - x0) / self.pitch).astype(np.int64)
        row = np.floor((xy[:, 1] - y0) / self.pitch).astype(np.int64)
        inside = (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)
        return row, col, inside


def bin_faces(centroids, areas, pressures, grid: TaxelGrid) -> np.ndarray:
    """Pressure image (rows, cols) in Pa from contact-surface faces.

    Each face's force p*A goes to the taxel holding its centroid; faces whose
    centroid falls outside the pad are ignored.

    Args:
        centroids: (n, 2 or 3) face centroids in the pad frame P (m).
        areas: (n,) face areas (m^2).
        pressures: (n,) face pressures (Pa).
        grid: the pad's taxel layout.
    """
    c = np.asarray(centroids, dtype=float)
    a = np.asarray(areas, dtype=float).ravel()
    p = np.asarray(pressures, dtype=float).ravel()
    if c.size == 0:
        return np.zeros(grid.shape)
    if c.ndim != 2 or c.shape[1] < 2 or not (c.shape[0] == a.size == p.size):
        raise ScenexError(
            f"faces need centroids (n, 2|3), areas (n,), pressures (n,); got {c.shape}, {a.shape}, {p.shape}"
        )
    row, col, inside = grid.locate(c)
    flat = row[inside] * grid.cols + col[inside]
    force = np.bincount(flat, weights=(p * a)[inside], minlength=grid.size)
    return (force / grid.taxel_area).reshape(grid.shape)


def fan_triangulate(vertices, vertex_pressures, faces, face_centroids, centroid_pressures):
    """Splits polygons into triangles fanned around each face centroid.

    Args:
        vertices: (V, 3) vertex positions.
        vertex_pressures: (V,) pressure at each vertex (Pa).
        faces: list of vertex-index sequences (counter-clockwise polygons).
        face_centroids: (F, 3) centroid of each face.
        centroid_pressures: (F,) pressure at each centroid (Pa).

    Returns:
        (triangles (T, 3, 3), pressures (T, 3)): corner positions and corner
        pressures, T = total number of polygon edges.
    """
    v = np.asarray(vertices, dtype=float)
    pv = np.asarray(vertex_pressures, dtype=float)
    fc = np.asarray(face_centroids, dtype=float)
    pc = np.asarray(centroid_pressures, dtype=float)
    if len(faces) == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    counts = np.fromiter((len(f) for f in faces), dtype=np.int64, count=len(faces))
    first = np.concatenate([np.asarray(f, dtype=np.int64) for f in faces])
    # next vertex of each polygon edge, wrapping at the polygon's end
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    local = np.arange(first.size) - starts
    second = first[starts + (local + 1) % np.repeat(counts, counts)]
    owner = np.repeat(np.arange(len(faces)), counts)
    tris = np.stack([fc[owner], v[first], v[second]], axis=1)
    prs = np.stack([pc[owner], pv[first], pv[second]], axis=1)
    return tris, prs


@lru_cache(maxsize=MAX_SPLIT)
def _split_pattern(n: int) -> np.ndarray:
    """Barycentric (a, b) of the centroids of the n*n sub-triangles."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = (i + j) <= n - 1
    down = (i + j) <= n - 2
    ups = np.stack([(3 * i[up] + 1), (3 * j[up] + 1)], axis=1)
    downs = np.stack([(3 * i[down] + 2), (3 * j[down] + 2)], axis=1)
    return np.concatenate([ups, downs]).astype(float) / (3.0 * n)


def subdivide_triangles(triangles, corner_pressures, max_edge: float):
    """Splits triangles into sub-triangles with edges <= ``max_edge``.

    Each triangle is cut into n*n congruent pieces (n = ceil(longest edge /
    max_edge), at most MAX_SPLIT); each piece carries area A/n^2 and the
    pressure interpolated linearly at its centroid.

    Args:
        triangles: (T, 3, 3) corners.
        corner_pressures: (T, 3) pressures at the corners (Pa).
        max_edge: longest allowed sub-edge (m).

    Returns:
        (centroids (M, 3), areas (M,), pressures (M,)).
    """
    t = np.asarray(triangles, dtype=float).reshape(-1, 3, 3)
    pr = np.asarray(corner_pressures, dtype=float).reshape(-1, 3)
    if t.shape[0] == 0:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    longest = np.max(np.linalg.norm(np.stack([e1, e2, t[:, 2] - t[:, 1]], axis=1), axis=2), axis=1)
    n = np.clip(np.ceil(longest / max_edge), 1, MAX_SPLIT).astype(np.int64)
    out_c, out_a, out_p = [], [], []
    for k in np.unique(n):
        sel = n == k
        ab = _split_pattern(int(k))  # (k*k, 2)
        c = t[sel, 0][:, None, :] + ab[None, :, :1] * e1[sel][:, None, :] + ab[None, :, 1:] * e2[sel][:, None, :]
        p0 = pr[sel, 0][:, None]
        p = (p0 + ab[None, :, 0] * (pr[sel, 1] - pr[sel, 0])[:, None]
             + ab[None, :, 1] * (pr[sel, 2] - pr[sel, 0])[:, None])
        out_c.append(c.reshape(-1, 3))
        out_p.append(p.ravel())
        out_a.append(np.repeat(area[sel] / (k * k), k * k))
    return np.concatenate(out_c), np.concatenate(out_a), np.concatenate(out_p)


def pressure_image(triangles, corner_pressures, grid: TaxelGrid, max_edge: float | None = None) -> np.ndarray:
    """Taxel pressure image (rows, cols) in Pa from triangles in the pad frame.

    Triangles are subdivided to ``max_edge`` (default a quarter pitch) and
    binned by :func:`bin_faces`.
    """
    h = 0.25 * grid.pitch if max_edge is None else float(max_edge)
    c, a, p = subdivide_triangles(triangles, corner_pressures, h)
    return bin_faces(c, a, p, grid)


def fired_centroid(frame, mean, std, grid: TaxelGrid, z: float = 3.0):
    """Pressure-weighted centroid (x, y) in the pad frame P (m) of the taxels
    that fired: those more than ``z`` noise standard deviations above their
    no-contact mean, weighted by their excess pressure. None when none fired.

    Args:
        frame, mean, std: (rows * cols,) pressures (Pa), row-major.
        grid: the pad's taxel layout.
    """
    excess = np.asarray(frame, dtype=float).ravel() - np.asarray(mean, dtype=float).ravel()
    fired = excess > z * np.maximum(np.asarray(std, dtype=float).ravel(), 1e-12)
    if not fired.any():
        return None
    idx = np.flatnonzero(fired)
    rows, cols = np.divmod(idx, grid.cols)
    centres = np.array([grid.taxel_center(r, c) for r, c in zip(rows, cols)])
    w = excess[idx]
    return (centres * w[:, None]).sum(axis=0) / w.sum()
