"""The visual observation of Sec. III as plain functions (no Drake).

``process_view`` turns one stereo pair and its fixation into labelled world
points; ``merge_views`` aggregates several views and removes outliers;
``vision_grid`` voxelises and projects the result onto the fine grid. The
Drake systems in ``scenex_drake.systems`` wrap the same functions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from scenex_drake.core.grid import GridSpec, OccupancyGrid
from scenex_drake.vision import segmentation as seg
from scenex_drake.vision.projection import (
    LABEL_BACKGROUND,
    LABEL_OBJECT,
    LABEL_SURFACE,
    ProjectionParams,
    project_to_grid,
    remove_outliers,
)
from scenex_drake.vision.stereo import CameraIntrinsics, SgbmParams, stereo_view


@dataclass(frozen=True)
class VisionParams:
    """Every setting of the visual pipeline, in one place.

    Attributes:
        sgbm: stereo matcher settings.
        segmentation: figure/ground/surface settings.
        projection: voxelisation and inverse sensor model.
        max_depth: stereo points farther than this are dropped (m).
        outlier_k, outlier_std_ratio: statistical outlier removal on the
            merged cloud (k neighbours, threshold in standard deviations).
    """

    sgbm: SgbmParams = field(default_factory=SgbmParams)
    segmentation: seg.SegmentationParams = field(default_factory=seg.SegmentationParams)
    projection: ProjectionParams = field(default_factory=ProjectionParams)
    max_depth: float = 2.5
    outlier_k: int = 8
    outlier_std_ratio: float = 2.0


_LABEL_OF = {seg.BACKGROUND: LABEL_BACKGROUND, seg.SURFACE: LABEL_SURFACE}


@dataclass
class LabelledCloud:
    """Points with colours and labels.

    Attributes:
        p_W: (N, 3) world positions (m).
        rgb: (N, 3) uint8 colours.
        labels: (N,) int: LABEL_BACKGROUND, LABEL_SURFACE or LABEL_OBJECT + k.
        view: (N,) int index of the view each point came from.
    """

    p_W: np.ndarray
    rgb: np.ndarray
    labels: np.ndarray
    view: np.ndarray

    def __len__(self):
        return len(self.labels)

    def as_array(self) -> np.ndarray:
        """(N, 8) float array [x, y, z, r, g, b (0..1), label, view]."""
        return np.column_stack([self.p_W, self.rgb / 255.0, self.labels, self.view]).astype(float)

    @classmethod
    def from_array(cls, a: np.ndarray) -> LabelledCloud:
        a = np.asarray(a, float).reshape(-1, 8)
        return cls(a[:, :3].copy(), np.round(a[:, 3:6] * 255).astype(np.uint8), a[:, 6].astype(np.int64),
                   a[:, 7].astype(np.int64))

    def subset(self, mask) -> LabelledCloud:
        return LabelledCloud(self.p_W[mask], self.rgb[mask], self.labels[mask], self.view[mask])


@dataclass
class ViewResult:
    """Everything one view produced (kept for plots and tests)."""

    stereo: object
    segmentation: seg.Segmentation
    cloud: LabelledCloud
    seconds: dict


def labelled_cloud(view, labels: np.ndarray, object_index: int, view_index: int = 0) -> LabelledCloud:
    """Valid, segmented pixels of a StereoView as labelled world points.

    Args:
        view: the StereoView.
        labels: its (H, W) segmentation label image (segmentation.FIGURE, ...).
        object_index: k of the fixated object (points labelled LABEL_OBJECT + k).
        view_index: stored with every point.
    """
    lab = labels
    m = view.valid & (lab != seg.UNSEEN)
    pl = lab[m]
    labels = np.where(pl == seg.FIGURE, LABEL_OBJECT + object_index,
                      np.where(pl == seg.SURFACE, LABEL_SURFACE, LABEL_BACKGROUND)).astype(np.int64)
    return LabelledCloud(view.p_W[m], view.rgb[m], labels, np.full(len(labels), view_index, np.int64))


def process_view(left, right, intrinsics: CameraIntrinsics, baseline: float, X_WC, p_WFix=None,
                 object_index: int = 0, view_index: int = 0, params: VisionParams = VisionParams(),
                 excluded=None, excluded_depth=None) -> ViewResult:
    """Stereo, then segmentation around the fixation, of one view.

    Args:
        left, right: colour images (H, W, 3|4) uint8.
        intrinsics, baseline: the stereo pair (px, m).
        X_WC: left camera pose in world (4x4).
        p_WFix: fixation point in world (m); None = the image centre (the
            head fixates along its optical axis).
        object_index: the object hypothesis this fixation makes (label
            LABEL_OBJECT + object_index).
        view_index: stored with every point.
        excluded: (H, W) bool of pixels excluded from observation, or None.
        excluded_depth: the renderer's depth (H, W) in m, for the excluded
            objects' surface points (``StereoView.excluded_p_W``), or None.
    """
    t0 = time.perf_counter()
    sv = stereo_view(left, right, intrinsics, baseline, X_WC, params.sgbm, params.max_depth, excluded, excluded_depth)
    t1 = time.perf_counter()
    if p_WFix is None:
        fix_px = np.array([intrinsics.cx, intrinsics.cy])
    else:
        fix_px = seg.fixation_pixel(p_WFix, X_WC, intrinsics)
    s = seg.segment(sv.rgb, sv.disparity, intrinsics, baseline, fix_px, params.segmentation)
    t2 = time.perf_counter()
    cloud = labelled_cloud(sv, s.labels, object_index, view_index)
    return ViewResult(sv, s, cloud, {"stereo": t1 - t0, "segmentation": t2 - t1})


def merge_views(clouds, params: VisionParams = VisionParams()) -> LabelledCloud:
    """Aggregate labelled clouds (already in world) and remove outliers."""
    clouds = list(clouds)
    merged = LabelledCloud(np.concatenate([c.p_W for c in clouds]), np.concatenate([c.rgb for c in clouds]),
                           np.concatenate([c.labels for c in clouds]), np.concatenate([c.view for c in clouds]))
    return merged.subset(remove_outliers(merged.p_W, params.outlier_k, params.outlier_std_ratio))


def vision_grid(cloud: LabelledCloud, X_WT, spec: GridSpec, params: VisionParams = VisionParams(),
                grid: OccupancyGrid | None = None) -> OccupancyGrid:
    """Voxelise the object points and project cloud evidence onto the fine grid."""
    grid = grid if grid is not None else OccupancyGrid(spec)
    project_to_grid(grid, cloud.p_W, cloud.labels, X_WT, params.projection)
    return grid
