"""Figure / background / flat-surface segmentation (Björkman & Kragic 2010).

The approach the paper relies on (its ref. [4], Sec. IV-A). Every pixel of
the left image takes one of three labels:

* FIGURE: the fixated object. Its position in (u, v, d) (pixel column, row,
  disparity: a projective 3D position) is a Gaussian N(p_f, Δ_f); its colour a
  hue–saturation histogram c_f.
* BACKGROUND: uniform over the image, disparity Gaussian N(d_b, Δ_b), colour
  histogram c_b.
* SURFACE: the flat supporting plane, uniform over the image, disparity
  Gaussian around the plane d = α u + β v + δ with variance Δ_s, colour c_s.

The plane is initialised by RANSAC on (u, v, d); the figure by the points
within ``init_radius`` of the fixation point; everything else starts as
background. Then, as in EM, per-pixel label marginals are computed by loopy
sum-product belief propagation with a Potts prior on the 4-connected image
grid, and θ_f, θ_b, θ_s (plus the label priors) are re-estimated from the
marginals, for ``n_iterations`` rounds.

Pixels without a valid disparity keep a colour-only data term (and the
figure's image-plane Gaussian), so BP can fill small stereo holes. Pixels
outside the foveal window (``roi_radius`` around the fixation point, see
SegmentationParams) are not segmented: label UNSEEN.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from scenex_drake.errors import ScenexError
from scenex_drake.vision.stereo import CameraIntrinsics, disparity_to_camera_points

FIGURE, BACKGROUND, SURFACE = 0, 1, 2
UNSEEN = -1
N_LABELS = 3


@dataclass(frozen=True)
class SegmentationParams:
    """Settings of the figure/ground/surface segmentation.

    Attributes:
        downsample: segment on an image this many times smaller (speed);
            labels are upsampled back by pixel replication.
        n_iterations: EM-like rounds (BP marginals, then parameter update).
        n_bp_iterations: loopy BP sweeps per round.
        potts: Potts penalty λ; neighbours with different labels are
            weighted exp(-λ).
        hue_bins, sat_bins: hue–saturation histogram size.
        hist_pseudocount: pseudo count added to every histogram bin.
        init_radius: figure initialised from points within this distance (m)
            of the fixation point, minus plane inliers.
        roi_radius: the foveal window: only pixels whose 3D point lies within
            this distance (m) of the fixation point are segmented (stereo
            holes join when they touch the window); the rest is UNSEEN and
            gives no evidence to the grid.
        ransac_iterations: RANSAC samples for the initial plane.
        ransac_threshold: plane inlier tolerance (px of disparity).
        min_variance: variance floor (px^2) for every spatial Gaussian.
        seed: RANSAC seed.
    """

    downsample: int = 2
    n_iterations: int = 6
    n_bp_iterations: int = 10
    potts: float = 1.5
    hue_bins: int = 18
    sat_bins: int = 8
    hist_pseudocount: float = 1.0
    init_radius: float = 0.05
    roi_radius: float = 0.15
    ransac_iterations: int = 200
    ransac_threshold: float = 0.5
    min_variance: float = 0.25
    seed: int = 0

    def __post_init__(self):
        if self.downsample < 1:
            raise ScenexError(f"segmentation downsample must be an integer >= 1, got {self.downsample}")
        if self.n_iterations < 1 or self.n_bp_iterations < 1:
            raise ScenexError("segmentation n_iterations and n_bp_iterations must be >= 1")
        if not self.init_radius > 0 or not self.roi_radius > 0:
            raise ScenexError("segmentation init_radius and roi_radius must be positive lengths (m)")


@dataclass
class Segmentation:
    """Result of one segmentation (full image resolution).

    Attributes:
        labels: (H, W) int8 in {FIGURE, BACKGROUND, SURFACE, UNSEEN}.
        marginals: (H, W, 3) label marginals (rows of UNSEEN pixels are 1/3).
        plane: (α, β, δ) of the surface disparity d = α u + β v + δ.
        p_f, cov_f: figure mean and covariance in (u, v, d) (full-res px).
        d_b, var_b: background disparity mean and variance.
        var_s: surface disparity residual variance.
        fixation_px: (u, v) of the fixation point.
    """

    labels: np.ndarray
    marginals: np.ndarray
    plane: np.ndarray
    p_f: np.ndarray
    cov_f: np.ndarray
    d_b: float
    var_b: float
    var_s: float
    fixation_px: np.ndarray


def ransac_disparity_plane(u, v, d, iterations=200, threshold=0.5, seed=0, candidates=None):
    """Plane d = α u + β v + δ with the most inliers, refit by least squares.

    ``candidates`` (bool per point, optional): the hypotheses are drawn from
    these points only (those on the known support plane), the inliers counted
    over all; fewer than 10 candidates: drawn from all.

    Returns:
        (α, β, δ) and the inlier mask.
    """
    n = len(d)
    if n < 3:
        raise ScenexError("RANSAC plane needs at least 3 points with a valid disparity")
    rng = np.random.default_rng(seed)
    A = np.column_stack([u, v, np.ones(n)])
    pool = np.arange(n)
    if candidates is not None and np.count_nonzero(candidates) >= 10:
        pool = np.flatnonzero(candidates)
    best, best_count = None, -1
    for _ in range(iterations):
        idx = rng.choice(pool, 3, replace=False)
        try:
            coef = np.linalg.solve(A[idx], d[idx])
        except np.linalg.LinAlgError:
            continue
        count = int(np.count_nonzero(np.abs(A @ coef - d) < threshold))
        if count > best_count:
            best, best_count = coef, count
    if best is None:
        raise ScenexError("RANSAC found no plane: all samples degenerate")
    inliers = np.abs(A @ best - d) < threshold
    coef, *_ = np.linalg.lstsq(A[inliers], d[inliers], rcond=None)
    return coef, np.abs(A @ coef - d) < threshold


def hs_bins(rgb: np.ndarray, hue_bins: int, sat_bins: int) -> np.ndarray:
    """Flat hue–saturation bin index of each pixel of an RGB uint8 image."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2HSV)
    h = np.minimum(hsv[..., 0].astype(np.int64) * hue_bins // 180, hue_bins - 1)
    s = np.minimum(hsv[..., 1].astype(np.int64) * sat_bins // 256, sat_bins - 1)
    return h * sat_bins + s


def _histogram(bins, weights, n_bins, pseudo):
    hist = np.bincount(bins, weights=weights, minlength=n_bins) + pseudo
    return hist / hist.sum()


def _potts_message(h, e):
    # sum over l' of psi(l, l') h(l') with psi = 1 if equal else e
    m = h + e * (h.sum(axis=-1, keepdims=True) - h)
    return m / m.sum(axis=-1, keepdims=True)


def loopy_bp(data: np.ndarray, potts: float, iterations: int) -> np.ndarray:
    """Marginals of a Potts MRF on the 4-connected grid by sum-product BP.

    Args:
        data: (H, W, L) positive per-pixel likelihoods.
        potts: penalty λ; a label change between neighbours costs exp(-λ).
        iterations: synchronous message sweeps.

    Returns:
        (H, W, L) normalised beliefs.
    """
    data = data / data.sum(axis=-1, keepdims=True)
    data = np.maximum(data, 1e-12)
    e = float(np.exp(-potts))
    uni = np.full_like(data, 1.0 / data.shape[-1])
    from_l, from_r, from_u, from_d = uni.copy(), uni.copy(), uni.copy(), uni.copy()
    for _ in range(iterations):
        b = data * from_l * from_r * from_u * from_d
        b /= b.sum(axis=-1, keepdims=True)
        new_l, new_r, new_u, new_d = uni.copy(), uni.copy(), uni.copy(), uni.copy()
        new_l[:, 1:] = _potts_message(b / from_r, e)[:, :-1]
        new_r[:, :-1] = _potts_message(b / from_l, e)[:, 1:]
        new_u[1:, :] = _potts_message(b / from_d, e)[:-1, :]
        new_d[:-1, :] = _potts_message(b / from_u, e)[1:, :]
        from_l, from_r, from_u, from_d = new_l, new_r, new_u, new_d
    b = data * from_l * from_r * from_u * from_d
    return b / b.sum(axis=-1, keepdims=True)


def _gauss_log(x, mean, cov):
    """Log density of N(mean, cov) at rows of x."""
    k = x.shape[1]
    diff = x - mean
    L = np.linalg.cholesky(cov)
    z = np.linalg.solve(L, diff.T)
    return -0.5 * np.sum(z * z, axis=0) - np.log(np.diag(L)).sum() - 0.5 * k * np.log(2 * np.pi)


def _weighted_gauss(x, w, floor):
    sw = w.sum()
    mean = (w[:, None] * x).sum(axis=0) / sw
    diff = x - mean
    cov = (w[:, None] * diff).T @ diff / sw
    return mean, cov + floor * np.eye(x.shape[1])


def fixation_pixel(p_WFix: np.ndarray, X_WC: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Pixel (u, v) at which the world point p_WFix appears in the camera X_WC."""
    X_CW = np.linalg.inv(np.asarray(X_WC, float))
    p_C = X_CW[:3, :3] @ np.asarray(p_WFix, float) + X_CW[:3, 3]
    if p_C[2] <= 0:
        raise ScenexError(f"fixation point {list(p_WFix)} is behind the camera")
    return intrinsics.project(p_C[None])[0]


def segment(rgb: np.ndarray, disparity: np.ndarray, intrinsics: CameraIntrinsics, baseline: float,
            fixation_px, params: SegmentationParams = SegmentationParams(), support=None) -> Segmentation:
    """Segment the fixated object, the supporting surface and the background.

    Args:
        rgb: left colour image (H, W, 3|4) uint8.
        disparity: left disparity (H, W) px, NaN where invalid.
        intrinsics, baseline: the stereo pair (for the metric init/ROI radii).
        fixation_px: (u, v) pixel of the fixation point (e.g. the image
            centre for a head fixating along its optical axis, or
            ``fixation_pixel`` of a world point).
        params: settings.
        support: (H, W) bool of the pixels whose point lies on the known
            supporting surface (the table top), optional: the initial plane
            is fitted to hypotheses from these. Without it the plane with the
            most points in the window wins, and a tall box's front face can
            fill more of it than the table does (the box became "surface",
            nothing was segmented).
    """
    H, W = disparity.shape
    k = params.downsample
    u0, v0 = float(fixation_px[0]), float(fixation_px[1])
    if not (0 <= u0 < W and 0 <= v0 < H):
        raise ScenexError(f"fixation pixel ({u0:.1f}, {v0:.1f}) lies outside the {W}x{H} image")
    p_C = disparity_to_camera_points(disparity, intrinsics, baseline)
    valid_full = np.isfinite(disparity)

    # Fixation point in 3D: median of the valid points around the fixation pixel.
    r = 4
    while True:
        win = (slice(max(0, int(v0) - r), int(v0) + r + 1), slice(max(0, int(u0) - r), int(u0) + r + 1))
        if np.count_nonzero(valid_full[win]) >= 5 or r > max(H, W):
            break
        r *= 2
    if not np.any(valid_full[win]):
        raise ScenexError("no valid disparity anywhere near the fixation point")
    p_fix = np.median(p_C[win][valid_full[win]], axis=0)

    # Work on the downsampled grid: colours averaged, geometry subsampled.
    rgb_s = cv2.resize(np.ascontiguousarray(rgb[..., :3]), (W // k, H // k), interpolation=cv2.INTER_AREA) if k > 1 \
        else np.ascontiguousarray(rgb[..., :3])
    h, w = rgb_s.shape[:2]
    disp_s = disparity[: h * k : k, : w * k : k].astype(np.float64)
    pC_s = p_C[: h * k : k, : w * k : k]
    vv, uu = np.mgrid[0:h, 0:w]
    uu = uu * float(k)
    vv = vv * float(k)
    valid = np.isfinite(disp_s)
    dist_fix = np.linalg.norm(np.where(valid[..., None], pC_s, np.inf) - p_fix, axis=-1)
    # ROI: pixels with a 3D point near the fixation; invalid ones by image distance at fixation depth.
    roi_px = intrinsics.fx * params.roi_radius / p_fix[2]
    roi_valid = valid & (dist_fix <= params.roi_radius)
    in_roi = roi_valid.copy()
    if np.any(~valid) and np.any(valid):
        # a stereo hole joins the window when it is near the fixation in the image
        # and touches the window or its nearest valid pixel is in it (so holes in
        # the sky beyond the table do not, but holes at object edges do)
        _, (ri, ci) = ndimage.distance_transform_edt(~valid, return_indices=True)
        touching = ndimage.binary_dilation(roi_valid, iterations=3)
        in_roi |= ~valid & (np.hypot(uu - u0, vv - v0) <= roi_px) & (roi_valid[ri, ci] | touching)
    if not in_roi.any():
        raise ScenexError("the foveal window around the fixation is empty")
    # Only the foveal window carries evidence: run everything on its bounding box.
    hf, wf = h, w
    rows, cols = np.flatnonzero(in_roi.any(axis=1)), np.flatnonzero(in_roi.any(axis=0))
    crop = (slice(max(rows[0] - 2, 0), min(rows[-1] + 3, hf)), slice(max(cols[0] - 2, 0), min(cols[-1] + 3, wf)))
    rgb_s, disp_s, uu, vv = rgb_s[crop], disp_s[crop], uu[crop], vv[crop]
    on_support = None if support is None else np.asarray(support, bool)[: h * k : k, : w * k : k][crop]
    valid, in_roi, dist_fix = valid[crop], in_roi[crop], dist_fix[crop]
    h, w = valid.shape

    bins = hs_bins(rgb_s, params.hue_bins, params.sat_bins)
    n_bins = params.hue_bins * params.sat_bins
    m_valid = valid & in_roi
    if np.count_nonzero(m_valid) < 10:
        raise ScenexError("too few valid stereo points in the foveal window to segment")
    U, V, D = uu[m_valid], vv[m_valid], disp_s[m_valid]
    plane, inl = ransac_disparity_plane(U, V, D, params.ransac_iterations, params.ransac_threshold, params.seed,
                                        None if on_support is None else on_support[m_valid])

    # Initial responsibilities (one-hot) on valid ROI pixels.
    resp = np.zeros((h, w, N_LABELS))
    fig0 = np.zeros((h, w), bool)
    fig0[m_valid] = (dist_fix[m_valid] <= params.init_radius) & ~inl
    if np.count_nonzero(fig0) < 3:
        raise ScenexError("no non-planar points within init_radius of the fixation point: nothing to segment")
    sur0 = np.zeros((h, w), bool)
    sur0[m_valid] = inl
    resp[..., FIGURE] = fig0
    resp[..., SURFACE] = sur0 & ~fig0
    resp[..., BACKGROUND] = m_valid & ~fig0 & ~sur0

    X_all = np.dstack([uu, vv, np.nan_to_num(disp_s)])
    img_area = float(W * H)
    floor = params.min_variance
    for _ in range(params.n_iterations):
        # --- parameter update from the current marginals (M step) ---
        wv = resp[m_valid]
        X = np.column_stack([U, V, D])
        p_f, cov_f = _weighted_gauss(X, wv[:, FIGURE], floor)
        d_b, var_b = _weighted_gauss(D[:, None], wv[:, BACKGROUND] + 1e-9, floor)
        d_b, var_b = float(d_b[0]), float(var_b[0, 0])
        ws = wv[:, SURFACE] + 1e-9
        A = np.column_stack([U, V, np.ones_like(U)])
        sq = np.sqrt(ws)
        plane, *_ = np.linalg.lstsq(A * sq[:, None], D * sq, rcond=None)
        var_s = float((ws * (A @ plane - D) ** 2).sum() / ws.sum()) + floor
        roi_resp = resp[in_roi]
        prior = roi_resp.sum(axis=0) + 1.0
        prior /= prior.sum()
        hists = [_histogram(bins[in_roi], roi_resp[:, j], n_bins, params.hist_pseudocount) for j in range(N_LABELS)]

        # --- data term (log likelihood per label) ---
        logl = np.zeros((h, w, N_LABELS))
        for j in range(N_LABELS):
            logl[..., j] = np.log(hists[j][bins]) + np.log(prior[j])
        Xv = X_all[valid]
        logl_v = logl[valid]
        logl_v[:, FIGURE] += _gauss_log(Xv, p_f, cov_f)
        logl_v[:, BACKGROUND] += -np.log(img_area) + _gauss_log(Xv[:, 2:], np.array([d_b]), np.array([[var_b]]))
        res = Xv[:, 2] - (plane[0] * Xv[:, 0] + plane[1] * Xv[:, 1] + plane[2])
        logl_v[:, SURFACE] += -np.log(img_area) - 0.5 * res**2 / var_s - 0.5 * np.log(2 * np.pi * var_s)
        logl[valid] = logl_v
        inv = ~valid
        if np.any(inv):
            logl[inv, FIGURE] += _gauss_log(X_all[inv][:, :2], p_f[:2], cov_f[:2, :2])
            logl[inv, BACKGROUND] += -np.log(img_area)
            logl[inv, SURFACE] += -np.log(img_area)
        logl[~in_roi] = 0.0  # outside the fovea: no evidence
        data = np.exp(logl - logl.max(axis=-1, keepdims=True))

        # --- marginals (E step, with spatial smoothing) ---
        resp = loopy_bp(data, params.potts, params.n_bp_iterations)

    labels_c = np.argmax(resp, axis=-1).astype(np.int8)
    labels_c[~in_roi] = UNSEEN
    resp[~in_roi] = 1.0 / N_LABELS
    labels_s = np.full((hf, wf), UNSEEN, np.int8)
    labels_s[crop] = labels_c
    resp_c, resp = resp, np.full((hf, wf, N_LABELS), 1.0 / N_LABELS)
    resp[crop] = resp_c
    h, w = hf, wf
    labels = np.full((H, W), UNSEEN, np.int8)
    labels[: h * k, : w * k] = np.repeat(np.repeat(labels_s, k, axis=0), k, axis=1)
    marg = np.full((H, W, N_LABELS), 1.0 / N_LABELS)
    marg[: h * k, : w * k] = np.repeat(np.repeat(resp, k, axis=0), k, axis=1)
    return Segmentation(labels, marg, np.asarray(plane, float), p_f, cov_f, d_b, var_b, var_s,
                        np.array([u0, v0]))
