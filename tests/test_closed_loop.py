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
from pydrake.geometry import Meshcat, MeshcatParams

from browser import CHROMIUM, colour_masks, screenshot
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
    # the replay opens framed on the grid: the hand (yellow pads, black fingers) fills the view
    assert m["yellow"].sum() > 2000, f"{m['yellow'].sum()} pad-yellow pixels"
    assert m["black"].sum() > 5000, f"{m['black'].sum()} finger-black pixels"
    assert m["spread"] > 0.1


def test_closed_loop_diagram_names_every_system_and_wire():
    from scenex_drake.sim.diagram_cli import closed_loop_dot

    dot = closed_loop_dot(load_scenario(SCENE))
    for name in ("station", "stereo_depth", "segmentation", "cloud_aggregator", "grid_projection",
                 "grid_estimator", "gp_predictor", "exploration_planner", "fingertip_ik_controller",
                 "tactile_array", "contact_detector", "haptic"):
        assert name in dot, name
    for port in ("p_WF_desired", "motion_yaw", "vision_grid", "coarse_grid", "gp_variance", "measurement",
                 "iiwa_position", "at_target", "ik_failed", "blocked", "proximal_pressure", "distal_pressure"):
        assert port in dot, port
