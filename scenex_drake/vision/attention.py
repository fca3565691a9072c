"""Attention: object candidates from a wide view of the table (the paper's ref. [8]).

Rasolzadeh et al. (2010) let a peripheral view direct where the foveal cameras
fixate. Here the wide view is a stereo cloud of the whole table; the table
plane is found by RANSAC, points above it are binned into voxels, and the voxels' 3D connected blobs
(``scipy.ndimage.label``) that rest on the table become candidates, ranked by footprint area (most salient first).

Frames: W world; T the table frame (x, y on the top surface, z up). Heights
are measured from the RANSAC plane, xy in T.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from scenex_drake.errors import ScenexError


@dataclass(frozen=True)
class AttentionParams:
    """Settings of the candidate search.

    Attributes:
        cell: height-map cell edge (m).
        min_height: points higher than this above the plane are "above" (m).
        max_height: points higher than this are ignored (not on the table) (m).
        rest_height: a blob rests on the table when its lowest point is below
            this height (m); a hand or arm over the table does not.
        min_points: points a height-map cell needs to count.
        min_area: smallest blob footprint kept (m^2).
        ransac_iterations, ransac_threshold: plane fit (samples, inlier
            distance in m).
        max_tilt: largest angle between the fitted plane's normal and the
            table frame's z (rad); beyond it the known table plane is used.
        merge_distance: a candidate centred within this distance (m) of a
            larger one is a piece of it: dropped.
        seed: RANSAC seed.
    """

    cell: float = 0.01
    min_height: float = 0.012
    max_height: float = 0.45
    rest_height: float = 0.03
    min_points: int = 2
    min_area: float = 4e-4
    ransac_iterations: int = 150
    ransac_threshold: float = 0.004
    max_tilt: float = 0.25
    merge_distance: float = 0.03
    seed: int = 0

    def __post_init__(self):
        if not (self.cell > 0 and 0 < self.min_height < self.max_height and self.rest_height > 0):
            raise ScenexError("attention needs cell > 0, 0 < min_height < max_height and rest_height > 0 (m)")


@dataclass(frozen=True)
class Candidate:
    """One object candidate.

    Attributes:
        p_W: fixation point in W (m): footprint centre at half the height.
        center_T: (x, y) footprint centre in T (m).
        area: footprint area seen from above (m^2).
        height: highest point above the table (m).
        radius: half the diagonal of the footprint's bounding box (m).
        n_points: points in the blob.
    """

    p_W: np.ndarray
    center_T: np.ndarray
    area: float
    height: float
    radius: float
    n_points: int

    def fovea_radius(self, minimum: float, margin: float = 0.03) -> float:
        """A foveal window (m) that holds the whole candidate, at least ``minimum``."""
        return max(float(minimum), float(np.hypot(self.radius, 0.5 * self.height)) + margin)


def fit_plane_ransac(p: np.ndarray, iterations: int = 150, threshold: float = 0.004, seed: int = 0,
                     up=(0.0, 0.0, 1.0), max_tilt: float = 0.6):
    """Plane n.p = d with the most inliers among points ``p`` (N, 3), refit by least squares.

    Samples whose normal is more than ``max_tilt`` (rad) from ``up`` are
    skipped (the table is roughly level); the normal returned points along
    ``up``.

    Returns:
        (n (3,), d) and the inlier mask.
    """
    p = np.asarray(p, float)
    if len(p) < 3:
        raise ScenexError("table plane RANSAC needs at least 3 points")
    up = np.asarray(up, float) / np.linalg.norm(up)
    rng = np.random.default_rng(seed)
    best, best_count = None, -1
    cos_max = np.cos(max_tilt)
    for _ in range(iterations):
        a, b, c = p[rng.choice(len(p), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n /= norm
        if abs(n @ up) < cos_max:
            continue
        count = int(np.count_nonzero(np.abs(p @ n - n @ a) < threshold))
        if count > best_count:
            best, best_count = (n, n @ a), count
    if best is None:
        raise ScenexError("table plane RANSAC found no level plane among the points")
    n, d = best
    inl = np.abs(p @ n - d) < threshold
    # least squares refit: the normal is the smallest principal direction of the inliers
    q = p[inl]
    centroid = q.mean(axis=0)
    n = np.linalg.svd(q - centroid, full_matrices=False)[2][-1]
    n = n if n @ up > 0 else -n
    d = float(n @ centroid)
    return n, d, np.abs(p @ n - d) < threshold


def table_heights(p_W: np.ndarray, X_WT: np.ndarray, params: AttentionParams = AttentionParams()):
    """xy in T and heights above the RANSAC table plane of world points (N, 3).

    The plane is fitted to the points within 3 cm of the known table top
    (so a big object top cannot win); if RANSAC fails or tilts more than
    ``params.max_tilt``, the known table plane (z = 0 in T) is used.

    Returns:
        xy_T (N, 2), h (N,) in m.
    """
    X_WT = np.asarray(X_WT, float)
    X_TW = np.linalg.inv(X_WT)
    p_T = p_W @ X_TW[:3, :3].T + X_TW[:3, 3]
    near = np.abs(p_T[:, 2]) < 0.03
    h = p_T[:, 2]
    if np.count_nonzero(near) >= 50:
        try:
            n, d, _ = fit_plane_ransac(p_T[near], params.ransac_iterations, params.ransac_threshold, params.seed)
            if np.arccos(min(1.0, n[2])) <= params.max_tilt:
                h = p_T @ n - d
        except ScenexError:
            pass
    return p_T[:, :2], h


def voxel_blobs(xy_T: np.ndarray, h: np.ndarray, region, params: AttentionParams = AttentionParams()):
    """Blobs of the points above the table: 3D connected components of occupied voxels.

    Voxels are ``params.cell`` cubes over ``region`` from the table up to
    ``max_height``; connecting in 3D (not on a 2D height map) keeps a hand
    held over an object apart from the object.

    Args:
        xy_T: (N, 2) positions in T (m). h: (N,) heights (m).
        region: (xmin, ymin, xmax, ymax) in T (m).

    Returns:
        (per-point blob label (N,) int, 0 = not in a blob; per-point voxel
        (row, col) indices (N, 2); the map's corner (x0, y0)).
    """
    x0, y0, x1, y1 = (float(v) for v in region)
    cols = max(int(np.ceil((x1 - x0) / params.cell)), 1)
    rows = max(int(np.ceil((y1 - y0) / params.cell)), 1)
    layers = max(int(np.ceil(params.max_height / params.cell)), 1)
    above = (h > params.min_height) & (h <= params.max_height)
    c = np.floor((xy_T[:, 0] - x0) / params.cell).astype(np.int64)
    r = np.floor((xy_T[:, 1] - y0) / params.cell).astype(np.int64)
    z = np.minimum(np.floor(np.maximum(h, 0.0) / params.cell).astype(np.int64), layers - 1)
    inside = above & (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    counts = np.zeros((rows, cols, layers), np.int64)
    np.add.at(counts, (r[inside], c[inside], z[inside]), 1)
    occupied = counts >= params.min_points
    # a vertical closing joins the layers of one object's face that stereo holes split;
    # not sideways, where it would bridge two objects a few cm apart
    occupied = ndimage.binary_closing(occupied, structure=np.ones((1, 1, 3)), border_value=0) | occupied
    labels, _ = ndimage.label(occupied, structure=np.ones((3, 3, 3)))
    point_blob = np.zeros(len(h), np.int64)
    point_blob[inside] = labels[r[inside], c[inside], z[inside]]
    return point_blob, np.column_stack([r, c]), (x0, y0)


def split_footprint(rr: np.ndarray, cc: np.ndarray, min_core: float = 1.5, min_separation: float = 4.0) -> list:
    """Splits a blob's footprint cells where it narrows (touching objects in clutter).

    Cores are local maxima of the distance to the footprint's edge at least
    ``min_core`` cells deep; cores closer than ``min_separation`` cells, or
    joined without a neck (the distance to the edge on the line between them
    stays above 0.6 of the shallower core's), are one. With two or more
    cores every cell goes to its nearest core.

    Args:
        rr, cc: (n,) row and column of each footprint cell.

    Returns:
        a list of bool masks over the n cells, one per part.
    """
    r0, c0 = rr.min() - 1, cc.min() - 1
    mask = np.zeros((rr.max() - r0 + 2, cc.max() - c0 + 2), bool)
    mask[rr - r0, cc - c0] = True
    dist = ndimage.distance_transform_edt(mask)
    peaks = mask & (dist >= min_core) & (dist == ndimage.maximum_filter(dist, size=3))
    plabels, n = ndimage.label(peaks, structure=np.ones((3, 3)))
    if n < 2:
        return [np.ones(len(rr), bool)]
    centres = np.array(ndimage.center_of_mass(peaks, plabels, range(1, n + 1)))
    depth = np.array(ndimage.maximum(dist, plabels, range(1, n + 1)))
    def necked(i, j):
        # the footprint narrows on the way from core i to core j: two objects
        t = np.linspace(0.0, 1.0, 16)[:, None]
        line = np.round(centres[i] + t * (centres[j] - centres[i])).astype(int)
        return dist[line[:, 0], line[:, 1]].min() < 0.6 * min(depth[i], depth[j])

    keep = []  # deepest first; a core near a deeper one, or joined to it without a neck, is part of it
    for i in np.argsort(-depth):
        if all(np.hypot(*(centres[i] - centres[j])) >= min_separation and necked(i, j) for j in keep):
            keep.append(i)
    if len(keep) < 2:
        return [np.ones(len(rr), bool)]
    d = np.stack([np.hypot(rr - r0 - centres[i][0], cc - c0 - centres[i][1]) for i in keep])
    owner = np.argmin(d, axis=0)
    return [owner == k for k in range(len(keep))]


def find_candidates(p_W: np.ndarray, X_WT: np.ndarray, region, params: AttentionParams = AttentionParams()) -> list:
    """Object candidates on the table, most salient (largest footprint) first.

    Args:
        p_W: (N, 3) world points of the wide view(s) (m); NaN rows are ignored.
        X_WT: table frame in W (4x4).
        region: (xmin, ymin, xmax, ymax) in T where candidates may lie (m).
        params: settings.

    Returns:
        a list of :class:`Candidate`; empty when nothing stands on the table.
    """
    p_W = np.asarray(p_W, float).reshape(-1, 3)
    p_W = p_W[np.all(np.isfinite(p_W), axis=1)]
    if len(p_W) < 3:
        return []
    xy, h = table_heights(p_W, X_WT, params)
    point_blob, rc, (x0, y0) = voxel_blobs(xy, h, region, params)
    out = []
    X_WT = np.asarray(X_WT, float)
    parts = []
    for k in range(1, int(point_blob.max()) + 1):
        pts = np.flatnonzero(point_blob == k)
        if not len(pts):
            continue
        cells, inverse = np.unique(rc[pts], axis=0, return_inverse=True)
        for part in split_footprint(cells[:, 0], cells[:, 1]):
            parts.append((pts[part[inverse.ravel()]], cells[part]))
    for idx, cells in parts:
        pts = np.zeros(len(h), bool)
        pts[idx] = True
        rr, cc = cells.T
        area = len(rr) * params.cell**2
        if area < params.min_area or h[pts].min() > params.rest_height:
            continue
        # centre of the cells, not of the points: the points crowd on the faces the camera sees
        cx = x0 + (cc.mean() + 0.5) * params.cell
        cy = y0 + (rr.mean() + 0.5) * params.cell
        top = float(np.percentile(h[pts], 98))
        radius = 0.5 * np.hypot((cc.max() - cc.min() + 1) * params.cell, (rr.max() - rr.min() + 1) * params.cell)
        p_W_fix = X_WT[:3, :3] @ np.array([cx, cy, 0.5 * top]) + X_WT[:3, 3]
        out.append(Candidate(p_W_fix, np.array([cx, cy]), float(area), top, float(radius), int(pts.sum())))
    out.sort(key=lambda c: -c.area)
    # pieces of one object split by a stereo hole: keep the largest
    kept = []
    for c in out:
        if all(np.hypot(*(c.center_T - k.center_T)) > params.merge_distance for k in kept):
            kept.append(c)
    return kept
