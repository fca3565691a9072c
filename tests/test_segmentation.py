"""Figure / background / surface segmentation: IoU against Drake's label image, BP, RANSAC."""

import itertools

import numpy as np
import pytest
from _vision_scene import build_scene, default_views

from scenex_drake.errors import ScenexError
from scenex_drake.systems.segmentation import Segmentation
from scenex_drake.systems.stereo_depth import force_update
from scenex_drake.vision import segmentation as seg
from scenex_drake.vision.projection import LABEL_BACKGROUND, LABEL_OBJECT, LABEL_SURFACE
from scenex_drake.vision.stereo import stereo_view


@pytest.fixture(scope="module")
def scene():
    return build_scene(default_views())


@pytest.fixture(scope="module")
def segmented(scene):
    out = []
    for v in scene.views:
        sv = stereo_view(v.left, v.right, scene.intrinsics, scene.baseline, v.X_WC)
        fix = seg.fixation_pixel(v.target, v.X_WC, scene.intrinsics)
        out.append((sv, seg.segment(v.left, sv.disparity, scene.intrinsics, scene.baseline, fix)))
    return out


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_each_fixated_object_iou_at_least_0_8(scene, segmented):
    for k, (v, (_, s)) in enumerate(zip(scene.views, segmented)):
        obj = scene.objects[k]
        truth = v.label == scene.labels[obj.name]
        iou = _iou(s.labels == seg.FIGURE, truth)
        print(f"view {k} fixating {obj.name}: IoU {iou:.3f} ({truth.sum()} true px)")
        assert iou >= 0.8


def test_surface_label_covers_the_seen_table(scene, segmented):
    v, (sv, s) = scene.views[0], segmented[0]
    table = (v.label == scene.table_label) & (s.labels != seg.UNSEEN) & sv.valid
    frac = np.mean(s.labels[table] == seg.SURFACE)
    print(f"table pixels in the fovea labelled surface: {frac:.3f}")
    assert frac > 0.9
    # the fitted plane predicts the table's disparity to well under a pixel
    vv, uu = np.nonzero(table)
    pred = s.plane[0] * uu + s.plane[1] * vv + s.plane[2]
    assert np.median(np.abs(pred - sv.disparity[table])) < 0.3


def test_ransac_recovers_a_disparity_plane_among_outliers():
    rng = np.random.default_rng(1)
    u, v = rng.uniform(0, 640, 700), rng.uniform(0, 480, 700)
    d = 0.01 * u + 0.1 * v + 20.0 + rng.normal(0, 0.05, 700)
    d[:200] = rng.uniform(20, 120, 200)  # 29% outliers
    coef, inl = seg.ransac_disparity_plane(u, v, d, threshold=0.3, seed=0)
    assert np.allclose(coef, [0.01, 0.1, 20.0], atol=[1e-3, 1e-3, 0.05])
    assert inl[200:].mean() > 0.99 and inl[:200].mean() < 0.05


def test_bp_on_a_chain_gives_exact_marginals():
    rng = np.random.default_rng(2)
    data = rng.uniform(0.1, 1.0, (1, 5, 3))
    lam = 0.8
    got = seg.loopy_bp(data, lam, iterations=8)[0]
    exact = np.zeros((5, 3))
    for labels in itertools.product(range(3), repeat=5):
        w = np.prod([data[0, i, lab] for i, lab in enumerate(labels)])
        w *= np.exp(-lam * sum(a != b for a, b in zip(labels, labels[1:])))
        for i, lab in enumerate(labels):
            exact[i, lab] += w
    exact /= exact.sum(axis=1, keepdims=True)
    assert np.allclose(got, exact, atol=1e-10)


def test_bp_smoothing_removes_label_noise():
    rng = np.random.default_rng(4)
    truth = np.zeros((40, 40), int)
    truth[10:30, 12:28] = 1
    flip = rng.random(truth.shape) < 0.25
    noisy = np.where(flip, 1 - truth, truth)
    data = np.where(noisy[..., None] == np.arange(2), 0.7, 0.3)
    before = np.mean(noisy == truth)
    after = np.mean(np.argmax(seg.loopy_bp(data, 1.5, 15), axis=-1) == truth)
    print(f"pixel accuracy {before:.3f} -> {after:.3f}")
    assert before < 0.8 and after > 0.95


def test_bad_fixation_and_parameters_are_rejected(scene, segmented):
    sv, _ = segmented[0]
    with pytest.raises(ScenexError, match="outside"):
        seg.segment(sv.rgb, sv.disparity, scene.intrinsics, scene.baseline, (900, 10))
    with pytest.raises(ScenexError, match="downsample"):
        seg.SegmentationParams(downsample=0)


def test_segmentation_system_matches_plain_function(scene, segmented):
    sv, s = segmented[1]
    v = scene.views[1]
    sys = Segmentation(scene.intrinsics, scene.baseline)
    assert sys.get_name() == "segmentation"
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("stereo_view").FixValue(ctx, sv)
    sys.GetInputPort("fixation").FixValue(ctx, np.r_[v.target, 4.0, 0.0])
    assert sys.GetOutputPort("segment_count").Eval(ctx)[0] == 0
    force_update(sys, ctx)
    assert sys.GetOutputPort("segment_count").Eval(ctx)[0] == 1
    assert np.array_equal(sys.GetOutputPort("label_image").Eval(ctx), s.labels)
    pts = sys.GetOutputPort("labelled_points").Eval(ctx)
    m = sv.valid & (s.labels != seg.UNSEEN)
    assert pts.shape == (m.sum(), 8)
    found = set(np.unique(pts[:, 6]).tolist())
    assert {LABEL_SURFACE, LABEL_OBJECT + 4} <= found <= {LABEL_BACKGROUND, LABEL_SURFACE, LABEL_OBJECT + 4}
    assert np.count_nonzero(pts[:, 6] == LABEL_OBJECT + 4) == np.count_nonzero(m & (s.labels == seg.FIGURE))
    # figure points sit where the fixated object is (green can at (0.60, -0.12), r = 0.04 m)
    obj = pts[pts[:, 6] == LABEL_OBJECT + 4]
    assert np.median(np.hypot(obj[:, 0] - 0.60, obj[:, 1] + 0.12)) < 0.04


def test_fixation_on_empty_table_warns_once_and_goes_on(scene, segmented, caplog):
    sv, _ = segmented[0]
    sys = Segmentation(scene.intrinsics, scene.baseline)
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("stereo_view").FixValue(ctx, sv)
    sys.GetInputPort("fixation").FixValue(ctx, np.array([0.40, -0.30, 0.0, 2.0, 0.0]))  # bare table
    with caplog.at_level("WARNING", logger="scenex_drake.vision"):
        force_update(sys, ctx)
    msgs = [r.getMessage() for r in caplog.records if r.name == "scenex_drake.vision"]
    print(msgs)
    assert len(msgs) == 1 and "fixation 2 at (0.400, -0.300, 0.000)" in msgs[0] and "\n" not in msgs[0]
    assert sys.GetOutputPort("segment_count").Eval(ctx)[0] == 1
    assert sys.GetOutputPort("found").Eval(ctx)[0] == 0
    assert np.all(sys.GetOutputPort("label_image").Eval(ctx) == seg.UNSEEN)
    assert len(sys.GetOutputPort("labelled_points").Eval(ctx)) == 0
    # a wide look (k < 0) is not segmented and does not warn
    caplog.clear()
    sys.GetInputPort("fixation").FixValue(ctx, np.array([np.nan, np.nan, np.nan, -1.0, 0.0]))
    force_update(sys, ctx)
    assert not caplog.records and sys.GetOutputPort("segment_count").Eval(ctx)[0] == 2


def test_fixation_along_the_optical_axis_uses_the_image_centre(scene, segmented):
    # the test views look straight at their object, so the image centre is on it
    sv, _ = segmented[0]
    v = scene.views[0]
    sys = Segmentation(scene.intrinsics, scene.baseline)
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("stereo_view").FixValue(ctx, sv)
    sys.GetInputPort("fixation").FixValue(ctx, np.array([np.nan, np.nan, np.nan, 0.0, 0.0]))
    force_update(sys, ctx)
    labels = sys.GetOutputPort("label_image").Eval(ctx)
    iou = _iou(labels == seg.FIGURE, v.label == scene.labels[scene.objects[0].name])
    print(f"centre-fixation IoU {iou:.3f}")
    assert iou >= 0.8


def test_periodic_segmentation_follows_the_stereo_sample(scene):
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import ImageRgba8U

    from scenex_drake.systems.stereo_depth import StereoDepth

    v = scene.views[0]
    builder = DiagramBuilder()
    stereo = builder.AddSystem(StereoDepth(scene.intrinsics, scene.baseline, period=0.1))
    segm = builder.AddSystem(Segmentation(scene.intrinsics, scene.baseline, period=0.1, offset=0.05))
    builder.Connect(stereo.GetOutputPort("stereo_view"), segm.GetInputPort("stereo_view"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    for port, rgb in (("left_color_image", v.left), ("right_color_image", v.right)):
        im = ImageRgba8U(rgb.shape[1], rgb.shape[0])
        im.mutable_data[:, :, :3] = rgb
        im.mutable_data[:, :, 3] = 255
        stereo.GetInputPort(port).FixValue(stereo.GetMyMutableContextFromRoot(ctx), im)
    stereo.GetInputPort("X_WC_left").FixValue(stereo.GetMyMutableContextFromRoot(ctx), RigidTransform(v.X_WC))
    segm.GetInputPort("fixation").FixValue(segm.GetMyMutableContextFromRoot(ctx), np.r_[v.target, 0.0, 0.0])
    sim.AdvanceTo(0.07)  # stereo at t = 0, segmentation at t = 0.05 on that sample
    sctx = segm.GetMyContextFromRoot(ctx)
    assert segm.GetOutputPort("segment_count").Eval(sctx)[0] == 1
    labels = segm.GetOutputPort("label_image").Eval(sctx)
    assert _iou(labels == seg.FIGURE, v.label == scene.labels[scene.objects[0].name]) >= 0.8


def test_a_tall_box_filling_the_fovea_is_the_figure_when_the_table_is_the_support():
    """A 25 cm box seen from 0.6 m, fixated at mid-height: its front face holds more of the
    foveal window than the table, so the plane with the most points is the box (which then
    is "surface" and nothing is segmented). With the table's known height as the support
    prior the initial plane is the table and the box is the figure."""
    from _vision_scene import TABLE_TOP, SceneObject

    box = SceneObject("tall_box", "box", (0.05, 0.08, 0.25), (0.55, 0.0), (0.9, 0.6, 0.1, 1.0))
    sc = build_scene([(np.array([0.0, 0.0, 0.45]), (0.55, 0.0, 0.12))], objects=(box,))
    v = sc.views[0]
    sv = stereo_view(v.left, v.right, sc.intrinsics, sc.baseline, v.X_WC)
    fix = seg.fixation_pixel(v.target, v.X_WC, sc.intrinsics)
    truth = v.label == sc.labels["tall_box"]
    support = np.abs(sv.p_W[..., 2] - TABLE_TOP) <= 0.01
    with_support = seg.segment(v.left, sv.disparity, sc.intrinsics, sc.baseline, fix, support=support)
    iou = _iou(with_support.labels == seg.FIGURE, truth)
    try:
        plain = seg.segment(v.left, sv.disparity, sc.intrinsics, sc.baseline, fix)
        iou_plain = _iou(plain.labels == seg.FIGURE, truth)
    except ScenexError:
        iou_plain = 0.0
    print(f"tall box IoU: {iou:.3f} with the table as support, {iou_plain:.3f} with the largest plane")
    assert iou >= 0.8 and iou_plain < 0.5
