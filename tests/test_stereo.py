"""Stereo depth (SGBM) against Drake's rendered depth image, and the StereoDepth system."""

import numpy as np
import pytest
from _vision_scene import build_scene, default_views
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from scenex_drake.errors import ScenexError
from scenex_drake.systems.stereo_depth import StereoDepth, force_update
from scenex_drake.vision.stereo import (
    CameraIntrinsics,
    SgbmParams,
    compute_disparity,
    depth_of_disparity,
    disparity_to_camera_points,
    stereo_view,
    transform_points,
)


@pytest.fixture(scope="module")
def scene():
    return build_scene(default_views())


@pytest.fixture(scope="module")
def views(scene):
    return [stereo_view(v.left, v.right, scene.intrinsics, scene.baseline, v.X_WC) for v in scene.views]


def _image(rgb):
    im = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    im.mutable_data[:, :, :3] = rgb
    im.mutable_data[:, :, 3] = 255
    return im


def test_depth_median_error_below_1cm_at_about_1m(scene, views):
    for k, (v, sv) in enumerate(zip(scene.views, views)):
        z = depth_of_disparity(sv.disparity, scene.intrinsics, scene.baseline)
        both = np.isfinite(z) & np.isfinite(v.depth)
        err = np.abs(z[both] - v.depth[both])
        print(f"view {k}: depth median {np.median(v.depth[both]):.3f} m, median |error| {1000 * np.median(err):.2f} mm,"
              f" p90 {1000 * np.percentile(err, 90):.2f} mm, valid {both.mean():.2f}")
        assert 0.7 < np.median(v.depth[both]) < 1.3
        assert np.median(err) <= 0.01
        # textured table and objects: matching must cover most of what the camera sees
        assert both.sum() >= 0.6 * np.isfinite(v.depth).sum()


def test_world_points_match_rendered_depth_reprojected(scene, views):
    v, sv = scene.views[0], views[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        true_disp = scene.intrinsics.fx * scene.baseline / v.depth.astype(np.float64)
    p_true = transform_points(v.X_WC, disparity_to_camera_points(true_disp, scene.intrinsics, scene.baseline))
    both = sv.valid & np.isfinite(v.depth)
    dist = np.linalg.norm(sv.p_W[both] - p_true[both], axis=1)
    print(f"median 3D error {1000 * np.median(dist):.2f} mm")
    assert np.median(dist) <= 0.01
    # the table top is z = 0 in this scene: the lowest points sit on it
    assert abs(np.percentile(sv.p_W[both][:, 2], 5)) < 0.01


def test_reprojection_of_constant_disparity_is_exact():
    intr = CameraIntrinsics(64, 48, 100.0, 100.0, 31.5, 23.5)
    disp = np.full((48, 64), 10.0, np.float32)
    p = disparity_to_camera_points(disp, intr, 0.1)
    assert np.allclose(p[..., 2], 1.0)  # Z = fx B / d
    assert np.isclose(p[23, 41, 0], (41 - 31.5) / 100.0)
    assert np.isclose(p[0, 31, 1], (0 - 23.5) / 100.0)
    X = np.eye(4)
    X[:3, 3] = [1.0, 2.0, 3.0]
    assert np.allclose(transform_points(X, p[0, 0]), p[0, 0] + [1, 2, 3])


def test_shifted_random_texture_gives_the_shift_as_disparity():
    rng = np.random.default_rng(3)
    base = (rng.random((120, 260, 3)) * 255).astype(np.uint8)
    shift = 17
    left, right = base[:, :200], base[:, shift:shift + 200]  # right sees everything 17 px further left
    d = compute_disparity(left, right, SgbmParams(num_disparities=32, block_size=5))
    good = np.isfinite(d)
    print(f"valid {good.mean():.2f}, median |d - {shift}| = {np.median(np.abs(d[good] - shift)):.3f} px")
    assert good[:, 32:].mean() > 0.9
    assert np.median(np.abs(d[good] - shift)) < 0.1


def test_bad_parameters_and_images_are_rejected():
    with pytest.raises(ScenexError, match="num_disparities"):
        SgbmParams(num_disparities=100)
    with pytest.raises(ScenexError, match="block_size"):
        SgbmParams(block_size=4)
    with pytest.raises(ScenexError, match="differ in size"):
        compute_disparity(np.zeros((10, 20, 3), np.uint8), np.zeros((10, 21, 3), np.uint8))
    with pytest.raises(ScenexError, match="uint8"):
        compute_disparity(np.zeros((10, 20, 3)), np.zeros((10, 20, 3)))


def test_stereo_depth_system_samples_into_state(scene, views):
    v = scene.views[1]
    sys = StereoDepth(scene.intrinsics, scene.baseline)
    assert sys.get_name() == "stereo_depth"
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("left_color_image").FixValue(ctx, _image(v.left))
    sys.GetInputPort("right_color_image").FixValue(ctx, _image(v.right))
    sys.GetInputPort("X_WC_left").FixValue(ctx, RigidTransform(v.X_WC))
    assert sys.GetOutputPort("point_cloud").Eval(ctx).shape == (0, 6)  # nothing sampled yet
    force_update(sys, ctx)
    assert sys.GetOutputPort("sample_count").Eval(ctx)[0] == 1
    cloud = sys.GetOutputPort("point_cloud").Eval(ctx)
    p_ref, rgb_ref = views[1].cloud()
    assert cloud.shape == (len(p_ref), 6)
    assert np.allclose(cloud[:, :3], p_ref, atol=1e-9)
    assert np.allclose(cloud[:, 3:] * 255, rgb_ref)
    # a new image on the input does not change the output until the next sample
    sys.GetInputPort("left_color_image").FixValue(ctx, _image(np.zeros_like(v.left)))
    assert sys.GetOutputPort("point_cloud").Eval(ctx).shape == cloud.shape
    view = sys.GetOutputPort("stereo_view").Eval(ctx)
    assert np.array_equal(np.isfinite(view.disparity), views[1].valid)
    # the stored view is a shared read-only snapshot: a clone keeps it when the original samples again
    with pytest.raises(ValueError):
        view.disparity[0, 0] = 1.0
    clone = ctx.Clone()
    force_update(sys, ctx)  # now from the black left image
    assert sys.GetOutputPort("sample_count").Eval(ctx)[0] == 2 and sys.GetOutputPort("sample_count").Eval(clone)[0] == 1
    assert sys.GetOutputPort("point_cloud").Eval(clone).shape == cloud.shape
    assert np.isfinite(sys.GetOutputPort("stereo_view").Eval(ctx).disparity).sum() < 0.5 * len(p_ref)


def test_stereo_depth_periodic_sampling_counts_events(scene):
    v = scene.views[2]
    sys = StereoDepth(scene.intrinsics, scene.baseline, SgbmParams(mode="3way"), period=0.1)
    sim = Simulator(sys)
    ctx = sim.get_mutable_context()
    sys.GetInputPort("left_color_image").FixValue(ctx, _image(v.left))
    sys.GetInputPort("right_color_image").FixValue(ctx, _image(v.right))
    sys.GetInputPort("X_WC_left").FixValue(ctx, RigidTransform(v.X_WC))
    sim.AdvanceTo(0.25)  # events at t = 0, 0.1, 0.2
    assert sys.GetOutputPort("sample_count").Eval(ctx)[0] == 3
    assert len(sys.GetOutputPort("point_cloud").Eval(ctx)) > 50_000


def test_excluded_pixels_get_no_disparity_and_the_occluding_ones_keep_their_rendered_points(scene):
    """Two objects masked by label; only the one named occluding leaves its surface points
    (the renderer's depth at its pixels, in world) in the view, for view_evidence's veto."""
    from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I

    v = scene.views[1]
    names = sorted(scene.labels)[:2]
    masked = [scene.labels[n] for n in names]
    sys = StereoDepth(scene.intrinsics, scene.baseline, excluded_labels=masked, occluding_labels=masked[:1])
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("left_color_image").FixValue(ctx, _image(v.left))
    sys.GetInputPort("right_color_image").FixValue(ctx, _image(v.right))
    sys.GetInputPort("X_WC_left").FixValue(ctx, RigidTransform(v.X_WC))
    h, w = v.label.shape
    label, depth = ImageLabel16I(w, h), ImageDepth32F(w, h)
    label.mutable_data[:, :, 0] = v.label
    depth.mutable_data[:, :, 0] = v.depth
    sys.GetInputPort("left_label_image").FixValue(ctx, label)
    force_update(sys, ctx)
    view = sys.GetOutputPort("stereo_view").Eval(ctx)
    first, both = v.label == masked[0], np.isin(v.label, masked)
    assert first.sum() > 100 and (both & ~first).sum() > 100
    assert view.excluded_p_W is None  # no depth connected: nothing kept
    assert not np.isfinite(view.disparity[both]).any()
    sys.GetInputPort("left_depth_image").FixValue(ctx, depth)
    force_update(sys, ctx)
    view = sys.GetOutputPort("stereo_view").Eval(ctx)
    X = np.asarray(v.X_WC, float)
    vv, uu = np.nonzero(first)
    z = v.depth[first].astype(float)
    p_C = np.column_stack([(uu - scene.intrinsics.cx) * z / scene.intrinsics.fx,
                           (vv - scene.intrinsics.cy) * z / scene.intrinsics.fy, z])
    assert view.excluded_p_W.shape == (first.sum(), 3)
    assert np.allclose(view.excluded_p_W, p_C @ X[:3, :3].T + X[:3, 3], atol=1e-6)
    with pytest.raises(ValueError):
        view.excluded_p_W[0, 0] = 0.0  # part of the read-only snapshot
    with pytest.raises(ScenexError, match="occluding_labels"):
        StereoDepth(scene.intrinsics, scene.baseline, excluded_labels=masked[:1], occluding_labels=masked[1:])
