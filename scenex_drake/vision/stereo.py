"""Stereo depth: semi-global matching on a rectified pair, reprojection to 3D.

The stereo head has parallel optical axes and identical intrinsics, so the
rendered pair is already rectified: a point at depth Z appears in the right
image shifted left by the disparity ``d = fx * B / Z`` (B = baseline).

Camera frame convention (Drake's): +x right, +y down, +z forward (optical
axis). Pixel (u, v) = (column, row); the principal point (cx, cy) is in the
same pixel coordinates as ``u`` and ``v``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scenex_drake.errors import ScenexError


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of one camera of the (rectified) pair.

    Attributes:
        width, height: image size (px).
        fx, fy: focal lengths (px).
        cx, cy: principal point (px, same convention as pixel indices).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov_y(cls, width: int, height: int, fov_y: float) -> CameraIntrinsics:
        """Square pixels, centred principal point (Drake's CameraInfo(w, h, fov_y))."""
        if not 0 < fov_y < np.pi:
            raise ScenexError(f"camera fov_y must be in (0, pi) rad, got {fov_y}")
        f = 0.5 * height / np.tan(0.5 * fov_y)
        return cls(int(width), int(height), f, f, width / 2.0 - 0.5, height / 2.0 - 0.5)

    def project(self, p_C: np.ndarray) -> np.ndarray:
        """Pixel coordinates (n, 2) [u, v] of camera-frame points (n, 3)."""
        p_C = np.atleast_2d(p_C)
        z = p_C[:, 2]
        return np.column_stack([self.fx * p_C[:, 0] / z + self.cx, self.fy * p_C[:, 1] / z + self.cy])


@dataclass(frozen=True)
class SgbmParams:
    """Parameters of OpenCV's semi-global block matcher (cv2.StereoSGBM).

    P1/P2 are given per channel and per block pixel, as OpenCV's documentation
    recommends (P1 = 8*cn*bs^2, P2 = 32*cn*bs^2); cn = 3 here.

    Attributes:
        min_disparity: smallest disparity searched (px).
        num_disparities: disparity search range (px, multiple of 16). With
            fx ~ 580 px and B = 0.093 m, 128 px reaches down to Z ~ 0.42 m.
        block_size: matching window edge (odd, px).
        p1_factor, p2_factor: smoothness penalties per channel and block pixel.
        disp12_max_diff: left-right consistency tolerance (px); < 0 disables.
        uniqueness_ratio: margin (%) by which the best match must win.
        speckle_window_size: largest speckle region removed (px); 0 disables.
        speckle_range: disparity variation inside a connected component (px).
        pre_filter_cap: truncation of the x-derivative prefilter.
        mode: "sgbm" (5 paths), "hh" (8 paths, full), "3way" (fastest).
    """

    min_disparity: int = 0
    num_disparities: int = 128
    block_size: int = 5
    p1_factor: int = 8
    p2_factor: int = 32
    disp12_max_diff: int = 1
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    pre_filter_cap: int = 63
    mode: str = "sgbm"

    _MODES = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "hh": cv2.STEREO_SGBM_MODE_HH, "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY}

    def __post_init__(self):
        if self.num_disparities < 16 or self.num_disparities % 16:
            raise ScenexError(f"sgbm num_disparities must be a positive multiple of 16, got {self.num_disparities}")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ScenexError(f"sgbm block_size must be an odd positive integer, got {self.block_size}")
        if self.mode not in self._MODES:
            raise ScenexError(f"sgbm mode must be one of {sorted(self._MODES)}, got {self.mode!r}")

    def matcher(self, channels: int = 3) -> cv2.StereoSGBM:
        area = channels * self.block_size**2
        return cv2.StereoSGBM_create(
            minDisparity=self.min_disparity,
            numDisparities=self.num_disparities,
            blockSize=self.block_size,
            P1=self.p1_factor * area,
            P2=self.p2_factor * area,
            disp12MaxDiff=self.disp12_max_diff,
            uniquenessRatio=self.uniqueness_ratio,
            speckleWindowSize=self.speckle_window_size,
            speckleRange=self.speckle_range,
            preFilterCap=self.pre_filter_cap,
            mode=self._MODES[self.mode],
        )


def _rgb(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
        raise ScenexError(f"stereo images must be (H, W, 3|4) uint8 arrays, got {image.shape} {image.dtype}")
    return np.ascontiguousarray(image[:, :, :3])


def compute_disparity(left: np.ndarray, right: np.ndarray, params: SgbmParams = SgbmParams()) -> np.ndarray:
    """Disparity of the left image (px, float32), NaN where matching failed.

    Args:
        left, right: rectified colour images (H, W, 3 or 4) uint8 (RGB[A]).
        params: SGBM settings.
    """
    left, right = _rgb(left), _rgb(right)
    if left.shape != right.shape:
        raise ScenexError(f"left and right images differ in size: {left.shape} vs {right.shape}")
    raw = params.matcher(3).compute(left, right)  # fixed point, 4 fractional bits
    disp = raw.astype(np.float32) / 16.0
    disp[raw <= (params.min_disparity - 1) * 16] = np.nan
    disp[disp <= 0] = np.nan
    # The leftmost columns have no full search range (OpenCV marks them invalid
    # too; explicit here so the contract does not hang on that).
    disp[:, : params.min_disparity + params.num_disparities - 1] = np.nan
    return disp


def disparity_to_camera_points(disp: np.ndarray, intrinsics: CameraIntrinsics, baseline: float) -> np.ndarray:
    """Camera-frame points (H, W, 3) in metres of a disparity map; NaN where invalid."""
    if not baseline > 0:
        raise ScenexError(f"stereo baseline must be a positive length in metres, got {baseline}")
    h, w = disp.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = intrinsics.fx * baseline / disp.astype(np.float64)
    z[~np.isfinite(z) | (z <= 0)] = np.nan
    x = (u - intrinsics.cx) * z / intrinsics.fx
    y = (v - intrinsics.cy) * z / intrinsics.fy
    return np.dstack([x, y, z])


def depth_of_disparity(disp: np.ndarray, intrinsics: CameraIntrinsics, baseline: float) -> np.ndarray:
    """Depth Z (m) along the optical axis of a disparity map; NaN where invalid."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = intrinsics.fx * baseline / disp.astype(np.float64)
    z[~np.isfinite(z) | (z <= 0)] = np.nan
    return z


def transform_points(X_AB: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """Apply a 4x4 homogeneous transform X_AB to points p_B (..., 3)."""
    X_AB = np.asarray(X_AB, dtype=float)
    return p_B @ X_AB[:3, :3].T + X_AB[:3, 3]


@dataclass
class StereoView:
    """One stereo observation, kept in image layout for segmentation.

    Attributes:
        rgb: left colour image (H, W, 3) uint8.
        disparity: left disparity (H, W) float32 px, NaN invalid.
        p_W: world points (H, W, 3) m, NaN where disparity is invalid.
        X_WC: left camera pose in world, 4x4.
        excluded: (H, W) bool of pixels excluded from observation (their
            disparity is NaN; they give no evidence but do occlude), or None.
        excluded_p_W: (N, 3) world points (m) of the occluding excluded
            objects' surfaces seen in this view (the hidden objects, not the
            robot's masked links), or None. They only withhold evidence:
            no cell under them is seen empty (``view_evidence``).
    """

    rgb: np.ndarray
    disparity: np.ndarray
    p_W: np.ndarray
    X_WC: np.ndarray
    excluded: np.ndarray | None = None
    excluded_p_W: np.ndarray | None = None

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.disparity)

    def cloud(self) -> tuple[np.ndarray, np.ndarray]:
        """Valid points: (N, 3) world positions (m) and (N, 3) uint8 colours."""
        m = self.valid
        return self.p_W[m], self.rgb[m]


def depth_points_W(depth: np.ndarray, mask: np.ndarray, intrinsics: CameraIntrinsics, X_WC) -> np.ndarray:
    """(N, 3) world points (m) of the ``mask`` pixels of a depth image (Z along
    the optical axis, m; non-finite or non-positive depths are left out)."""
    v, u = np.nonzero(np.asarray(mask, bool))
    z = np.asarray(depth, np.float64)[v, u]
    ok = np.isfinite(z) & (z > 0)
    u, v, z = u[ok], v[ok], z[ok]
    p_C = np.column_stack([(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z])
    return transform_points(X_WC, p_C)


def stereo_view(left, right, intrinsics: CameraIntrinsics, baseline: float, X_WC,
                params: SgbmParams = SgbmParams(), max_depth: float = np.inf, excluded=None,
                excluded_depth=None, occluding=None) -> StereoView:
    """Disparity, reprojection and transform to world of one stereo pair.

    Args:
        left, right: rectified colour images (H, W, 3|4) uint8.
        intrinsics: pinhole intrinsics of the left camera (equal for both).
        baseline: distance between the optical centres (m), right camera at
            +baseline along the left camera's x axis.
        X_WC: pose of the left camera in world (4x4).
        params: SGBM settings.
        max_depth: points farther than this (m) are dropped as invalid.
        excluded: (H, W) bool of left pixels excluded from observation
            (invalid disparity), or None. It is grown by the matcher's half
            window: a pixel beside an excluded object can take its disparity.
        excluded_depth: the renderer's depth image (H, W) in m, read only at
            the ``occluding`` pixels for the view's ``excluded_p_W``; None =
            unknown.
        occluding: (H, W) bool, the excluded pixels of objects that hide the
            table under them (the scene's hidden objects, not the robot's own
            links, which are masked but stand high over the table); default
            all of ``excluded`` (before the growing).
    """
    disp = compute_disparity(left, right, params)
    hidden = (None if excluded is None or excluded_depth is None
              else depth_points_W(excluded_depth, excluded if occluding is None else occluding, intrinsics, X_WC))
    if excluded is not None:
        grow = params.block_size // 2 + 1
        kernel = np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)
        excluded = cv2.dilate(np.asarray(excluded, np.uint8), kernel).astype(bool)
        disp[excluded] = np.nan
    p_C = disparity_to_camera_points(disp, intrinsics, baseline)
    if np.isfinite(max_depth):
        disp[p_C[:, :, 2] > max_depth] = np.nan
    p_W = transform_points(X_WC, p_C)
    p_W[~np.isfinite(disp)] = np.nan
    return StereoView(_rgb(left).copy(), disp, p_W, np.asarray(X_WC, dtype=float).copy(),
                      None if excluded is None else excluded.copy(), hidden)
