"""Labelled points → voxels → table-aligned fine occupancy grid (Sec. III, Fig. 2).

Object points are placed into a voxel grid over the table; voxels holding at
least ``min_points_per_voxel`` object points are occupied and projected down
onto the fine grid as occupied evidence. Cells where points of the supporting
surface were seen (and no object voxel projects) get empty evidence. All
other cells keep no evidence: they stay unknown at P = 0.5, which is what
leaves the space occluded behind objects unknown, as in Fig. 2.

:func:`view_evidence` does this for one whole stereo view: every cell whose
table surface the view sees is empty evidence, not only the fovea's; cells in
the shadow of anything above the table (where a pixel's ray, continued past
the point it hit, meets the table) and cells under objects standing on the
table get none. :func:`project_view` applies one Bayes update (Eq. 2) per view.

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
        min_table_points: table points a fine cell needs in one view to get
            empty evidence from it.
    """

    p_occ_object: float = 0.9
    p_occ_surface: float = 0.2
    voxel_height: float = 0.01
    min_points_per_voxel: int = 2
    min_height: float = 0.008
    max_height: float = 0.6
    surface_tolerance: float = 0.01
    min_table_points: int = 3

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


def _ray_table_hits(uv: np.ndarray, X_TC: np.ndarray, intrinsics) -> np.ndarray:
    """Where the camera rays through pixels ``uv`` (N, 2) meet the table plane z_T = 0.

    Returns:
        (M, 2) xy in T of the rays that go down to the table (m).
    """
    d_C = np.column_stack([(uv[:, 0] - intrinsics.cx) / intrinsics.fx, (uv[:, 1] - intrinsics.cy) / intrinsics.fy,
                           np.ones(len(uv))])
    d_T = d_C @ X_TC[:3, :3].T
    o = X_TC[:3, 3]
    down = d_T[:, 2] < -1e-9
    t = -o[2] / d_T[down, 2]
    return o[:2] + t[:, None] * d_T[down, :2]


def view_evidence(view, figure: np.ndarray | None, X_WT: np.ndarray, spec: GridSpec, intrinsics,
                  params: ProjectionParams = ProjectionParams(), attention=None):
    """Occupied and empty cells of one stereo view (the whole image, Fig. 2).

    * occupied: voxels of the ``figure`` pixels' points (the segmented object);
    * empty: cells with at least ``min_table_points`` points on the table
      plane, except cells shadowed by anything above the table or excluded
      from observation (the pixel's ray continued down to the table), cells
      under an object resting on the table or under an excluded object's
      surface (``view.excluded_p_W``), and occupied cells.

    Args:
        view: a StereoView (``p_W`` per pixel, NaN invalid; ``X_WC``;
            ``excluded`` pixels give no evidence and cast a shadow; no cell
            under an ``excluded_p_W`` point is empty).
        figure: (H, W) bool of the segmented object's pixels, or None.
        X_WT: table frame in W (4x4). spec: the fine grid (in T).
        intrinsics: the left camera's CameraIntrinsics.
        params: inverse sensor model and gates.
        attention: AttentionParams for the resting-object test (default).

    Returns:
        (occupied, empty) bool masks of ``spec.shape``, disjoint.
    """
    from scenex_drake.vision.attention import AttentionParams, voxel_blobs

    attention = attention or AttentionParams()
    H, W = view.disparity.shape
    valid = np.isfinite(view.disparity)
    excluded = view.excluded if getattr(view, "excluded", None) is not None else np.zeros((H, W), bool)
    valid &= ~excluded
    X_TW = np.linalg.inv(np.asarray(X_WT, float))
    p_T = np.full((H, W, 3), np.nan)
    p_T[valid] = view.p_W[valid] @ X_TW[:3, :3].T + X_TW[:3, 3]
    h = p_T[..., 2]
    occupied = np.zeros(spec.shape, bool)
    if figure is not None:
        fig = valid & np.asarray(figure, bool)
        vox = object_voxels(p_T[fig], spec, params)
        occupied[vox[:, 0], vox[:, 1]] = True
    table = valid & (np.abs(h) <= params.surface_tolerance)
    rows, cols, inside = spec.cell_of(p_T[table][:, :2])
    counts = np.zeros(spec.shape, np.int64)
    np.add.at(counts, (rows[inside], cols[inside]), 1)
    empty = counts >= params.min_table_points
    # shadows: rays of pixels that hit something above the table, or an excluded object
    above = valid & (h > params.min_height) & (h <= params.max_height)
    vv, uu = np.nonzero(above | excluded)
    X_TC = X_TW @ np.asarray(view.X_WC, float)
    hits = _ray_table_hits(np.column_stack([uu, vv]).astype(float), X_TC, intrinsics)
    rows, cols, inside = spec.cell_of(hits)
    veto = np.zeros(spec.shape, bool)
    veto[rows[inside], cols[inside]] = True
    # under objects resting on the table (their lowest points would pass as table)
    ab = p_T[above]
    if len(ab):
        g = spec.extent
        region = (spec.origin[0], spec.origin[1], spec.origin[0] + g[0], spec.origin[1] + g[1])
        blob, _, _ = voxel_blobs(ab[:, :2], ab[:, 2], region, attention)
        resting = np.zeros(int(blob.max()) + 1, bool)
        for k in range(1, len(resting)):
            resting[k] = ab[blob == k, 2].min() <= attention.rest_height
        on = resting[blob] & (blob > 0)
        rows, cols, inside = spec.cell_of(ab[on, :2])
        under = np.zeros(spec.shape, bool)
        under[rows[inside], cols[inside]] = True
        veto |= under
    # under an excluded object: the table seen below a round one's overhang is no sign of free
    # space (a hidden ellipsoid's cells were seen "empty" from its rim inwards, random seed 15)
    hidden = getattr(view, "excluded_p_W", None)
    if hidden is not None and len(hidden):
        q = to_table_frame(X_WT, np.asarray(hidden, float))
        rows, cols, inside = spec.cell_of(q[:, :2])
        veto[rows[inside], cols[inside]] = True
    return occupied, empty & ~veto & ~occupied


def project_view(grid: OccupancyGrid, view, figure, X_WT, intrinsics,
                 params: ProjectionParams = ProjectionParams()) -> tuple[np.ndarray, np.ndarray]:
    """One Bayes update (Eq. 2, inverse sensor model) of ``grid`` with one view's evidence.

    Returns:
        the (occupied, empty) masks that were applied.
    """
    occupied, empty = view_evidence(view, figure, X_WT, grid.spec, intrinsics, params)
    grid.update_inverse(occupied, params.p_occ_object)
    grid.update_inverse(empty, params.p_occ_surface)
    return occupied, empty


def view_heights(view, figure: np.ndarray | None, X_WT: np.ndarray, spec: GridSpec,
                 params: ProjectionParams = ProjectionParams()) -> np.ndarray:
    """Per cell of ``spec``, the height (m above the table top) of the highest point of the
    segmented object (``figure`` pixels, as for the occupied evidence) one view saw above it,
    between ``min_height`` and ``max_height``; 0 elsewhere. The arm plans around these
    (``planning.clearance``). Only segmented points count: stereo also matches pixels where
    nothing is (the empty background beyond the table gave points up to 0.4 m over the grid)."""
    if figure is None:
        return np.zeros(spec.shape)
    fig = np.isfinite(view.disparity) & np.asarray(figure, bool)
    if getattr(view, "excluded", None) is not None:
        fig &= ~view.excluded
    p_T = to_table_frame(X_WT, view.p_W[fig])
    h = p_T[:, 2]
    keep = (h > params.min_height) & (h <= params.max_height)
    rows, cols, inside = spec.cell_of(p_T[keep, :2])
    out = np.zeros(spec.shape)
    np.maximum.at(out, (rows[inside], cols[inside]), h[keep][inside])
    return out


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
