"""The vision chain on the real station and the demo scenario (Sec. VIII-B)."""

import numpy as np
import pytest

from scenex_drake import DIAGRAMS_DIR
from scenex_drake.core.grid import expit
from scenex_drake.sim.scenario import load_scenario
from scenex_drake.sim.vision import fixations_on_objects, object_footprints, run_vision, save_run, summarize
from scenex_drake.systems.grid_estimator import GridEstimator
from scenex_drake.systems.messages import HapticMeasurement
from scenex_drake.vision.projection import pack_grid
from scenex_drake.vision.report import UNKNOWN_RGB


@pytest.fixture(scope="module")
def demo():
    scenario = load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml")
    run = run_vision(scenario, progress=False)
    return scenario, run, summarize(run, scenario)


def test_stereo_depth_error_on_the_station(demo):
    scenario, run, s = demo
    for k, (v, err) in enumerate(zip(run.views, s["depth_median_error"])):
        z = np.median(v.depth[np.isfinite(v.disparity) & np.isfinite(v.depth)])
        print(f"view {k}: median depth {z:.3f} m, median |stereo - rendered| {1000 * err:.2f} mm")
        assert 0.7 < z < 1.4
        assert err <= 0.01


def test_each_fixated_object_segmented_with_iou_0_8(demo):
    scenario, run, s = demo
    assert len(s["iou"]) == len(scenario.head.fixations) == 2
    print("figure IoU per fixation:", [round(i, 3) for i in s["iou"]])
    assert min(s["iou"]) >= 0.8


def test_vision_grid_auc_and_hidden_object_unknown(demo):
    scenario, run, s = demo
    print(f"vision-only fine grid AUC against the true footprints: {s['auc']:.3f} "
          f"(known fraction {s['known_fraction']:.3f})")
    for name, o in s["objects"].items():
        print(f"  {name}: {o['cells']} cells, {o['known_cells']} known, {o['occupied_cells']} occupied")
    assert s["auc"] >= 0.8
    hidden = [o.name for o in run.station.object_configs if not o.visible]
    assert hidden == ["hidden_cylinder"]
    fp = object_footprints(scenario, run.fine.spec, run.station.object_configs)
    assert fp["hidden_cylinder"].sum() > 20
    assert not run.fine.observed[fp["hidden_cylinder"]].any()
    assert np.allclose(run.fine.prob()[fp["hidden_cylinder"]], 0.5)
    for name in ("red_box", "green_cylinder"):
        assert s["objects"][name]["occupied_cells"] >= 0.6 * s["objects"][name]["cells"]
    # the hidden object is rendered (it occludes) but none of its pixels has a stereo point
    body = int(run.station.object_body("hidden_cylinder").index())
    assert all(np.count_nonzero(v.label == body) > 100 for v in run.views)
    assert not any(np.isfinite(v.disparity[v.label == body]).any() for v in run.views)


def test_demo_planning_grid_auc_stays_at_least_0_92(demo):
    from scenex_drake.core.metrics import auc

    scenario, run, _ = demo
    spec = scenario.grid.coarse_spec()
    truth = np.zeros(spec.shape, bool)
    for m in object_footprints(scenario, spec, run.station.object_configs).values():
        truth |= m
    a = auc(run.coarse.prob().ravel(), truth.ravel())
    print(f"demo planning grid after vision: AUC {a:.3f}, known {run.coarse.observed.mean():.3f}")
    assert a >= 0.92
    assert run.fixations == [f.point for f in scenario.head.fixations] and run.objects_found == 2


def test_grid_outputs_feed_the_grid_estimator(demo):
    scenario, run, _ = demo
    proj = run.systems.projection
    ctx = proj.GetMyContextFromRoot(run.context)
    vg = proj.GetOutputPort("vision_grid").Eval(ctx)
    assert vg.shape == (2 * run.fine.spec.size + 1,) and vg[-1] == 1.0
    assert np.allclose(vg[:-1], pack_grid(run.fine))
    assert np.allclose(proj.GetOutputPort("coarse_grid").Eval(ctx), pack_grid(run.coarse))
    est = GridEstimator(scenario.grid.coarse_spec(), scenario.grid.fine_factor)
    ectx = est.CreateDefaultContext()
    est.GetInputPort("vision_grid").FixValue(ectx, vg)
    est.GetInputPort("measurement").FixValue(ectx, HapticMeasurement())
    force_discrete_update_periodic(est, ectx)
    fine = est.GetOutputPort("fine_grid").Eval(ectx)
    assert np.allclose(fine.prob, expit(run.fine.logodds))
    assert np.array_equal(fine.known, run.fine.observed)
    coarse = est.GetOutputPort("coarse_grid").Eval(ectx)
    assert np.allclose(coarse.prob, run.coarse.prob())


def force_discrete_update_periodic(system, context):
    """Runs the (unique) periodic discrete update of ``system`` once."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


def test_outputs_written_as_fig2(demo, tmp_path):
    scenario, run, _ = demo
    files = save_run(run, tmp_path)
    for key in ("view0_left", "view1_segmentation", "cloud_ply", "cloud_top", "grid_fine", "grid_coarse"):
        assert files[key].exists() and files[key].stat().st_size > 1000, key
    cloud = np.load(files["cloud_npz"])
    assert len(cloud["p_W"]) == len(run.cloud) and {1, 2, 3} <= set(np.unique(cloud["labels"]).tolist())
    import cv2

    img = cv2.imread(str(files["grid_fine"]))[:, :, ::-1]
    fp = object_footprints(scenario, run.fine.spec, run.station.object_configs)
    r, c = np.argwhere(fp["hidden_cylinder"])[0]
    rows = run.fine.spec.rows
    assert tuple(img[(rows - 1 - r) * 6 + 3, c * 6 + 3]) == UNKNOWN_RGB  # +y up in the image
    r, c = np.argwhere(fp["red_box"] & (run.fine.prob() > 0.5))[0]
    assert img[(rows - 1 - r) * 6 + 3, c * 6 + 3].max() < 40  # occupied = dark


def test_fixations_on_objects_match_the_hand_picked_ones(demo):
    scenario, run, _ = demo
    auto = fixations_on_objects(scenario, run.station.object_configs)
    assert len(auto) == 2  # the hidden ellipsoid gets no fixation
    for a, f in zip(auto, scenario.head.fixations):
        assert np.allclose(a.point, f.point, atol=1e-9)
