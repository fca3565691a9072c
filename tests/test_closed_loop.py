"""The whole diagram, closed: vision, then touch with STC on a small scene.

A 5 x 5 patch of 3 cm cells beside the arm's start cell holds a box the cameras
cannot see, so only touch can find it. The run must make at least 10 haptic
measurements with at least one contact and one re-plan, mark the contact cells
occupied, write its results, and its recording.html must show the robot and
the grid in a real browser.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from browser import CHROMIUM, colour_masks, screenshot
from pydrake.geometry import Meshcat, MeshcatParams

from scenex_drake.sim.exploration_run import run_exploration
from scenex_drake.sim.scenario import load_scenario

SCENE = Path(__file__).parent / "data" / "small_closed_loop.yaml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("closed_loop")
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    try:
        metrics = run_exploration(load_scenario(SCENE), out, strategy="stc", budget=12, meshcat=meshcat,
                                  record=True, progress=False)
    finally:
        del meshcat
    return out, metrics


@pytest.mark.slow
def test_closed_loop_measures_contacts_and_replans(run):
    out, m = run
    f = m["final"]
    print(f"\nclosed loop: {f['measurements']} measurements, {f['contacts']} contacts, {f['replans']} plans, "
          f"grid AUC {m['vision_og_auc']:.3f} -> {f['og_auc']:.3f}, GP AUC {f['gp_auc']:.3f}, "
          f"{m['sim_time_s']:.1f} s simulated in {m['wall_time_s']:.1f} s")
    assert f["measurements"] == 12 and len(m["measurements"]) == 12
    assert f["contacts"] >= 1 and f["replans"] >= 2 and f["unreachable"] == 0
    rows = [json.loads(line) for line in (out / "measurements.jsonl").read_text().splitlines()]
    assert rows == m["measurements"]
    assert [r["index"] for r in rows] == list(range(1, 13))
    assert all(a["sim_time"] < b["sim_time"] for a, b in zip(rows, rows[1:]))
    # the box is hidden from vision: its cells stay unknown while the table around it is seen
    # empty (the whole visible table is evidence, issue 11), and touch lifts the grid further
    assert 0.5 < m["vision_og_auc"] < f["og_auc"]
    assert m["vision_objects_found"] == 1 and m["vision_known_fraction"] > 0.2
    assert f["og_auc"] > 0.6 and f["gp_auc"] > 0.6
    # every contact cell lies on the hidden box's footprint (dilated by the pad's reach)
    truth = np.zeros((5, 5), bool)
    truth[1:4, 1:4] = True      # box at (0.535, 0.185), 6 cm: cells with centres within 4.5 cm
    for r in rows:
        if r["contact"]:
            assert truth[tuple(r["cell"])], f"contact at {r['cell']} away from the box"
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("vision_og_auc", "measurements", "final", "wall_time_s", "sim_time_s", "real_time_factor"):
        assert key in metrics
    # scored against where the objects are now as well: the box was barely pushed, so nearly the same
    assert abs(f["og_auc_now"] - f["og_auc"]) < 0.05 and all("og_auc_now" in r for r in rows)
    # and against every cell the box reaches into (its 6 cm on 3 cm cells, placed off the cell lines)
    assert 0.5 < f["og_auc_cover"] <= 1.0 and 0.5 < f["gp_auc_cover"] <= 1.0 and 0.0 < m["vision_og_auc_cover"] <= 1.0
    for name in ("grid_vision", "grid_final", "grid_gp_mean", "grid_gp_variance"):
        assert (out / f"{name}.png").stat().st_size > 5000


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium)")
def test_recording_shows_robot_and_grid_in_a_browser(run, tmp_path):
    out, _ = run
    html = out / "recording.html"
    assert html.stat().st_size > 1_000_000
    png = tmp_path / "replay.png"
    code, err = screenshot(html, png, tmp_path / "chromium")
    assert png.exists(), f"chromium exited {code} without a screenshot: {err[-2000:]}"
    m = colour_masks(png)
    assert m["blue"].sum() > 500, f"{m['blue'].sum()} unknown-blue pixels"
    # the replay opens framed on the grid: the hand (black fingers) fills the view; its yellow
    # pads face the last direction of travel, which may point away from the camera
    assert m["black"].sum() > 5000, f"{m['black'].sum()} finger-black pixels"
    assert m["spread"] > 0.1


def test_the_final_grids_are_vision_plus_every_logged_measurement(run):
    """Replays Eq. 2 from the log over the saved vision grids: a dropped
    no-contact update, a measurement charged to another cell or a fine grid
    left behind fails here."""
    out, m = run
    from scenex_drake.core.grid import TwoLevelGrid
    from scenex_drake.sim.params import world_grid_spec

    sc = load_scenario(SCENE)
    saved = np.load(out / "grids.npz")
    grids = TwoLevelGrid(world_grid_spec(sc), sc.grid.fine_factor)
    grids.coarse.logodds, grids.coarse.observed = saved["vision_coarse_logodds"].copy(), saved["vision_coarse_known"]
    grids.fine.logodds, grids.fine.observed = saved["vision_fine_logodds"].copy(), saved["vision_fine_known"]
    from scenex_drake.core.haptic import charged_contact_logodds

    for r in m["measurements"]:
        eps = sc.touch.p_misplaced if r["contact"] else 0.0   # a no-contact measures the swept cell
        grids.add_cell_logodds(*r["cell"], float(charged_contact_logodds(r["log_p_occ"], r["log_p_emp"], eps)))
    assert sum(not r["contact"] for r in m["measurements"]) >= 8
    np.testing.assert_allclose(saved["final_coarse_logodds"], grids.coarse.logodds, atol=1e-9)
    np.testing.assert_array_equal(saved["final_coarse_known"], grids.coarse.observed)
    np.testing.assert_allclose(saved["final_fine_logodds"], grids.fine.logodds, atol=1e-9)
    np.testing.assert_array_equal(saved["final_fine_known"], grids.fine.observed)
    # every measured cell moved the way its reading says
    for r in m["measurements"]:
        assert (r["log_p_occ"] > r["log_p_emp"]) == r["contact"]


def test_closed_loop_wiring():
    """Where every input of the touch systems comes from, by system and port
    name: a swapped or missing wire fails."""
    from scenex_drake.sim.closed_loop import build_closed_loop

    loop = build_closed_loop(load_scenario(SCENE), None, strategy="stc", budget=1)
    source = {}
    for (dst, dst_port), (src, src_port) in loop.diagram.connection_map().items():
        source[(dst.get_name(), dst.get_input_port(dst_port).get_name())] = (
            src.get_name(), src.get_output_port(src_port).get_name())
    expected = {
        ("grid_estimator", "vision_grid"): ("grid_projection", "vision_grid"),
        ("grid_estimator", "measurement"): ("exploration_planner", "measurement"),
        ("grid_estimator", "view_evidence"): ("grid_projection", "view_evidence"),
        ("fixation_sequencer", "relook_request"): ("exploration_planner", "relook_request"),
        ("gp_predictor", "coarse_grid"): ("grid_estimator", "coarse_grid"),
        ("exploration_planner", "coarse_grid"): ("grid_estimator", "coarse_grid"),
        ("exploration_planner", "gp_prediction"): ("gp_predictor", "prediction"),
        ("exploration_planner", "haptic"): ("contact_detector", "haptic"),
        ("exploration_planner", "controller_status"): ("fingertip_controller", "status"),
        ("fingertip_controller", "fingertip_target"): ("exploration_planner", "fingertip_target"),
        ("fingertip_controller", "iiwa_state"): ("station", "iiwa_state"),
        ("station", "iiwa_state_desired"): ("fingertip_controller", "iiwa_state_desired"),
        ("station", "iiwa_acceleration_desired"): ("fingertip_controller", "iiwa_acceleration_desired"),
        ("tactile_array", "contact_results"): ("station", "contact_results"),
        ("tactile_array", "body_poses"): ("station", "body_poses"),
        ("contact_detector", "proximal_pressure"): ("tactile_array", "proximal_pressure"),
        ("contact_detector", "distal_pressure"): ("tactile_array", "distal_pressure"),
        ("contact_detector", "sample_index"): ("tactile_array", "sample_index"),
        ("fingertip_controller", "haptic"): ("contact_detector", "haptic"),
        ("fingertip_controller", "collision"): ("collision_detector", "haptic"),
        ("fingertip_controller", "torque_external"): ("joint_torque_sensor", "torque_external"),
        ("exploration_planner", "collision"): ("collision_detector", "haptic"),
        ("joint_torque_sensor", "generalized_contact_forces"): ("station", "iiwa_generalized_contact_forces"),
        ("collision_detector", "torque_external"): ("joint_torque_sensor", "torque_external"),
        ("collision_detector", "sample_index"): ("joint_torque_sensor", "sample_index"),
        ("contact_detector", "body_poses"): ("station", "body_poses"),
    }
    touch = ("grid_estimator", "gp_predictor", "exploration_planner", "fingertip_controller", "tactile_array",
             "contact_detector", "joint_torque_sensor", "collision_detector")
    got = {k: v for k, v in source.items() if k[0] in touch or k in expected}
    assert got == expected
    # the stereo chain reads the hidden object's labels and depth (its surface points withhold the
    # table under it); the robot's own links are masked but not occluding
    assert source[("stereo_depth", "left_label_image")] == ("station", "left_label_image")
    assert source[("stereo_depth", "left_depth_image")] == ("station", "left_depth_image")
    stereo, hidden, robot = loop.vision.stereo, loop.station.hidden_labels(), loop.station.robot_labels()
    assert hidden and stereo.occluding_labels.tolist() == sorted(hidden)
    assert set(robot) <= set(stereo.excluded_labels.tolist()) and not set(robot) & set(hidden)
    # transit phases cruise by the arm model's acceleration limits unless the scenario asks for
    # minimum jerk
    assert loop.controller.transit_a_max == pytest.approx([8.57, 8.57, 8.74, 11.36, 12.23, 15.72, 15.72])
    jerk = build_closed_loop(load_scenario(SCENE, overrides=["exploration.transit_timing=min_jerk"]), None,
                             strategy="stc", budget=1)
    assert jerk.controller.transit_a_max is None
    # a contact's charge may be misplaced: the scenario's probability reaches the grid estimator
    assert loop.grid_estimator.p_misplaced == 0.2
    # the gentle pass beside believed objects is off unless the scenario sets it
    assert loop.planner.speed_near_objects == 1.0
    gentle = build_closed_loop(load_scenario(SCENE, overrides=["exploration.speed_near_objects=0.5"]), None,
                               strategy="stc", budget=1)
    assert gentle.planner.speed_near_objects == 0.5


def test_closed_loop_diagram_draws_every_system():
    from scenex_drake.sim.diagram_cli import closed_loop_dot

    dot = closed_loop_dot(load_scenario(SCENE))
    for name in ("station", "stereo_depth", "segmentation", "cloud_aggregator", "grid_projection",
                 "grid_estimator", "gp_predictor", "exploration_planner", "fingertip_controller",
                 "tactile_array", "contact_detector"):
        assert name in dot, name
