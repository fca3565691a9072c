"""Labelled points → voxels → table-aligned fine occupancy grid (Sec. III, Fig. 2).

Object points are placed into a voxel grid over the table; voxels holding at
least ``min_points_per_voxel`` object points are occupied and projected down
onto the fine grid as occupied evidence. Cells where points of the supporting
surface were seen (and no object voxel projects) get empty evidence. All
other cells keep no evidence: they stay unknown at P = 0.5, which is what
leaves the space occluded behind objects unknown, as in Fig. 2.

Point labels (shared by the whole vision package):
``LABEL_BACKGROUND`` = 0, ``LABEL_SURFACE`` = 1, objects ``>= LABEL_OBJECT``
(= 2 + index of the fixation that segmented them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from scenex_drake.core.grid import GridSpec, OccupancyGrid
from scenex_drake.errors import ScenexError

LABEL_BACKGROUND, LABEL_SURFACE, LABEL_OBJECT = 0, 1, 2


@dataclass(frozen=True)
class ProjectionParams:
    """Inverse sensor model and voxelisation of the visual projection.

    Attributes:
        p_occ_object: P(occ | object voxel above the cell) written to cells.
        p_occ_surface: P(occ | table surface seen in the cell).
        voxel_height: voxel edge along the table normal (m); the horizontal
            voxel edge is the fine grid resolution.
        min_points_per_voxel: object points a voxel needs to count occupied.
        min_height, max_height: object points are kept between these heights
            above the table (m): below, they are indistinguishable from the
            table; above, they are not on the table.
        surface_tolerance: surface points farther than this from the table
            plane (m) are not used as empty evidence.
    """

    p_occ_object: float = 0.9
    p_occ_surface: float = 0.2
    voxel_height: float = 0.01
    min_points_per_voxel: int = 2
    min_height: float = 0.008
    max_height: float = 0.6
    surface_tolerance: float = 0.01

    def __post_init__(self):
        if not (0.5 < self.p_occ_object < 1.0 and 0.0 < self.p_occ_surface < 0.5):
            raise ScenexError("projection probabilities need 0.5 < p_occ_object < 1 and 0 < p_occ_surface < 0.5")
        if not self.voxel_height > 0 or self.min_points_per_voxel < 1:
            raise ScenexError("projection voxel_height must be > 0 m and min_points_per_voxel >= 1")


def remove_outliers(points: np.ndarray, k: int = 8, std_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal: keep points whose mean distance to their
    ``k`` nearest neighbours is within ``std_ratio`` standard deviations of
    the mean over the cloud.

    Args:
        points: (N, 3+) array, first three columns xyz (m).

    Returns:
        bool mask of the inliers.
    """
    n = len(points)
    if n <= k:
        return np.ones(n, bool)
    dist, _ = cKDTree(points[:, :3]).query(points[:, :3], k=k + 1)
    mean = dist[:, 1:].mean(axis=1)
    return mean <= mean.mean() + std_ratio * mean.std()


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices of one representative point per ``voxel``-sized cube (first hit)."""
    keys = np.floor(points[:, :3] / voxel).astype(np.int64)
    _, idx = np.unique(keys, axis=0, return_index=True)
    return np.sort(idx)


def to_table_frame(X_WT: np.ndarray, p_W: np.ndarray) -> np.ndarray:
    """Points in the table frame T (x, y on the top surface, z up from it)."""
    X_TW = np.linalg.inv(np.asarray(X_WT, float))
    return p_W @ X_TW[:3, :3].T + X_TW[:3, 3]


def object_voxels(p_T: np.ndarray, spec: GridSpec, params: ProjectionParams = ProjectionParams()):
    """Occupied voxels of object points given in the table frame.

    Returns:
        (M, 3) int array of occupied voxel indices (row, col, layer).
    """
    keep = (p_T[:, 2] >= params.min_height) & (p_T[:, 2] <= params.max_height)
    rows, cols, inside = spec.cell_of(p_T[keep, :2])
    layer = np.floor(p_T[keep, 2] / params.voxel_height).astype(np.int64)
    vox = np.column_stack([rows, cols, layer])[inside]
    if len(vox) == 0:
        return np.zeros((0, 3), np.int64)
    uniq, counts = np.unique(vox, axis=0, return_counts=True)
    return uniq[counts >= params.min_points_per_voxel]


def projection_evidence(p_W: np.ndarray, labels: np.ndarray, X_WT: np.ndarray, spec: GridSpec,
                        params: ProjectionParams = ProjectionParams()):
    """Cells with object evidence and cells with surface evidence.

    Args:
        p_W: (N, 3) world points (m).
        labels: (N,) point labels (LABEL_*).
        X_WT: table frame in world (4x4); the grid lies in its xy plane.
        spec: the fine grid.

    Returns:
        (occupied, empty) bool masks of ``spec.shape``; disjoint (an object
        voxel above a cell wins over the surface seen next to it).
    """
    labels = np.asarray(labels)
    if len(p_W) != len(labels):
        raise ScenexError(f"{len(p_W)} points but {len(labels)} labels")
    p_T = to_table_frame(X_WT, np.asarray(p_W, float)[:, :3])
    occupied = np.zeros(spec.shape, bool)
    vox = object_voxels(p_T[labels >= LABEL_OBJECT], spec, params)
    occupied[vox[:, 0], vox[:, 1]] = True
    surf = p_T[(labels == LABEL_SURFACE) & (np.abs(p_T[:, 2]) <= params.surface_tolerance)]
    rows, cols, inside = spec.cell_of(surf[:, :2])
    empty = np.zeros(spec.shape, bool)
    empty[rows[inside], cols[inside]] = True
    return occupied, empty & ~occupied


def project_to_grid(grid: OccupancyGrid, p_W: np.ndarray, labels: np.ndarray, X_WT: np.ndarray,
                    params: ProjectionParams = ProjectionParams()) -> tuple[np.ndarray, np.ndarray]:
    """Add one projection of a labelled cloud to ``grid`` (inverse sensor model, Eq. 2).

    Returns:
        the (occupied, empty) masks that were applied.
    """
    occupied, empty = projection_evidence(p_W, labels, X_WT, grid.spec, params)
    grid.update_inverse(occupied, params.p_occ_object)
    grid.update_inverse(empty, params.p_occ_surface)
    return occupied, empty


def pack_grid(grid: OccupancyGrid) -> np.ndarray:
    """Grid as one float vector [log-odds (row-major), known mask (0/1)]."""
    return np.concatenate([grid.logodds.ravel(), grid.observed.ravel().astype(float)])


def unpack_grid(vector: np.ndarray, spec: GridSpec, grid: OccupancyGrid | None = None) -> OccupancyGrid:
    """Inverse of ``pack_grid``."""
    vector = np.asarray(vector, float).ravel()
    if vector.size != 2 * spec.size:
        raise ScenexError(f"packed grid must have {2 * spec.size} entries for shape {spec.shape}, got {vector.size}")
    grid = grid if grid is not None else OccupancyGrid(spec)
    grid.logodds = vector[: spec.size].reshape(spec.shape).copy()
    grid.observed = vector[spec.size:].reshape(spec.shape) > 0.5
    return grid
