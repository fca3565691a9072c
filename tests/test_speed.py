"""The closed loop's speed-ups keep its numbers: the joint reference's one-shot
sample, transit phases that leave the sweep alone, states shared by Drake's
copies, and the replay recorded at its own frame rate; the kinematic bound on
how fast the finger can measure."""

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenex_drake.core.motion import phase_timing, rest_to_rest_time, touch_time_bound
from scenex_drake.errors import ScenexError
from scenex_drake.planning.trajectory import JointReference, reference_from_phases


def _two_phase_reference(t_start=1.0, **kwargs):
    v_max = np.array([1.0, 2.0, 1.5])
    turn = np.array([[0.0, 0.0, 0.0], [0.1, 0.3, -0.2], [0.2, 0.5, -0.1]])
    slide = np.array([[0.2, 0.5, -0.1], [0.25, 0.45, 0.0], [0.3, 0.4, 0.05]])
    tips_turn = np.zeros((3, 3))  # a turn in place: the tip does not move
    tips_slide = np.array([[0.0, 0.0, 0.0], [0.015, 0.0, 0.0], [0.03, 0.0, 0.0]])
    phases = [(turn, tips_turn), (slide, tips_slide)]
    return reference_from_phases(turn[0], t_start, phases, v_max, 0.5, 0.1, **kwargs), phases, v_max


def test_sample_matches_value_velocity_acceleration_everywhere():
    ref, _, _ = _two_phase_reference()
    assert ref.trajectory.get_number_of_segments() == 4
    worst = 0.0
    for t in np.linspace(0.0, ref.end_time + 1.0, 2003):
        q, v, a = ref.sample(t)
        worst = max(worst, np.abs(q - ref.value(t)).max(), np.abs(v - ref.velocity(t)).max(),
                    np.abs(a - ref.acceleration(t)).max())
        # asked again at the same time: the same numbers
        assert np.array_equal(ref.sample(t)[0], q)
    assert worst < 1e-12
    hold = JointReference.hold([0.1, 0.2], 3.0)
    q, v, a = hold.sample(5.0)
    assert q.tolist() == [0.1, 0.2] and v.tolist() == [0.0, 0.0] and a.tolist() == [0.0, 0.0]


def test_transit_phases_go_faster_and_the_sweep_keeps_its_timing():
    slow, phases, v_max = _two_phase_reference()
    fast, _, _ = _two_phase_reference(transit_fraction=1.0, transit_tip_speed=0.2)
    T_turn_slow, _ = phase_timing(phases[0][0], v_max, 0.5, phases[0][1], 0.1)
    T_turn_fast, _ = phase_timing(phases[0][0], v_max, 1.0, phases[0][1], 0.2)
    T_slide, _ = phase_timing(phases[1][0], v_max, 0.5, phases[1][1], 0.1)
    assert T_turn_fast == pytest.approx(0.5 * T_turn_slow)
    assert slow.end_time == pytest.approx(1.0 + T_turn_slow + T_slide)
    assert fast.end_time == pytest.approx(1.0 + T_turn_fast + T_slide)
    # the same slide, shifted in time: the sweep (the measurement) is untouched
    for u in np.linspace(0.0, 1.0, 11):
        np.testing.assert_allclose(fast.sample(1.0 + T_turn_fast + u * T_slide)[1],
                                   slow.sample(1.0 + T_turn_slow + u * T_slide)[1], atol=1e-12)
    # one phase only: it is the sweep, nothing is transit
    only, _, _ = (reference_from_phases(phases[1][0][0], 0.0, [phases[1]], v_max, 0.5, 0.1, 1.0, 0.2), None, None)
    assert only.end_time == pytest.approx(T_slide)


def test_shared_states_are_not_copied():
    from scenex_drake.core.session import ExplorationSession
    from scenex_drake.systems import fingertip_controller, planner

    ref, _, _ = _two_phase_reference()
    assert copy.deepcopy(ref) is ref
    x = fingertip_controller._State()
    assert copy.deepcopy(x) is x
    s = planner._State(ExplorationSession((2, 3), (0, 0), np.ones((2, 3), bool)), (0, 0))
    assert copy.deepcopy(s) is s


def test_controller_rejects_bad_transit_settings():
    from scenex_drake.errors import ScenexError
    from scenex_drake.systems.fingertip_controller import FingertipController

    class _Ik:  # the checks run before the IK is used
        arm_joints = [None] * 7

    with pytest.raises(ScenexError, match="transit_speed_fraction"):
        FingertipController(_Ik(), transit_speed_fraction=1.5)
    with pytest.raises(ScenexError, match="transit_tip_factor"):
        FingertipController(_Ik(), transit_tip_factor=0.5)


def test_start_recording_sets_the_replay_frame_rate():
    pydrake_geometry = pytest.importorskip("pydrake.geometry")
    from pydrake.math import RigidTransform

    from scenex_drake.sim.station import start_recording

    try:
        meshcat = pydrake_geometry.Meshcat(pydrake_geometry.MeshcatParams(host="localhost", port=None))
    except RuntimeError as exc:
        pytest.skip(f"no Meshcat here: {exc}")
    try:
        meshcat.SetObject("/box", pydrake_geometry.Box(0.1, 0.1, 0.1))
        start_recording(meshcat, fps=5.0)
        for k in range(21):  # 25 Hz for 0.8 s
            meshcat.SetTransform("/box", RigidTransform([0.01 * k, 0.0, 0.0]), 0.04 * k)
        meshcat.StopRecording()
        recording = meshcat.get_mutable_recording()
        assert recording.frames_per_second() == 5.0
        assert recording.frame(0.8) == 4  # 0.8 s is frame 4 of the replay, not 20
    finally:
        del meshcat


def test_a_long_transit_cruises_between_ramps_within_the_joint_limits():
    from scenex_drake.core.motion import cruise_position, cruise_timing

    v_max = np.array([1.48, 2.36])
    a_max = np.array([8.57, 15.72])
    # a wrist turn of 90 degrees with a little shoulder motion, as the arm turns the finger in place
    qs = np.column_stack([np.linspace(0.0, 0.1, 10), np.linspace(0.0, np.pi / 2, 10)])
    T_jerk, _ = phase_timing(qs, v_max, 0.9)
    T, u, ramp = cruise_timing(qs, v_max, a_max, 0.9)
    need = (np.pi / 2) / (0.9 * 2.36)
    # the ramp the wrist's acceleration limit asks for: 1.5 x its cruise speed / a_max
    assert ramp == pytest.approx(1.5 * 0.9 * 2.36 / 15.72)
    assert T == pytest.approx(need + ramp) and T < 0.7 * T_jerk
    s = cruise_position(np.linspace(0.0, T, 501), T, ramp)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0) and np.all(np.diff(s) > 0)
    ref = reference_from_phases(qs[0], 0.0, [(qs, None), (qs[-2:][::-1], None)], v_max, 0.5,
                                transit_fraction=0.9, a_max=a_max)
    ts = np.linspace(0.0, T, 3001)
    v = np.array([ref.sample(t)[1] for t in ts])
    a = np.array([ref.sample(t)[2] for t in ts])
    # the wrist at its share, within the spline's overshoot at the ramps' ends
    assert np.abs(v[:, 1]).max() == pytest.approx(0.9 * v_max[1], rel=0.05)
    assert np.all(np.abs(v).max(axis=0) <= 1.05 * 0.9 * v_max)
    assert np.all(np.abs(a).max(axis=0) <= a_max)
    # the sweep after it keeps its minimum-jerk timing
    T_sweep, _ = phase_timing(qs[-2:][::-1], v_max, 0.5)
    assert ref.end_time == pytest.approx(T + T_sweep)


def test_a_short_transit_keeps_minimum_jerk_and_no_limits_mean_no_cruise():
    from scenex_drake.core.motion import cruise_timing

    v_max = np.array([1.48, 2.36])
    a_max = np.array([8.57, 15.72])
    short = np.array([[0.0, 0.0], [0.0, 0.02]])  # its ramp would outlast a minimum-jerk move
    T_jerk, u_jerk = phase_timing(short, v_max, 0.9)
    T, u, ramp = cruise_timing(short, v_max, a_max, 0.9)
    assert ramp is None and T == T_jerk and np.array_equal(u, u_jerk)
    # the same 90 degree turn as above in 4 steps: the spline through so few waypoints cannot
    # follow a cruise (it overshot the speed share by up to 19 %), so it keeps minimum jerk
    coarse = np.column_stack([np.linspace(0.0, 0.1, 5), np.linspace(0.0, np.pi / 2, 5)])
    assert cruise_timing(coarse, v_max, a_max, 0.9)[2] is None
    assert cruise_timing(coarse, v_max, a_max, 0.9, min_segments=4)[2] is not None
    with pytest.raises(ScenexError, match="acceleration limits"):
        cruise_timing(coarse, v_max, [8.57, np.nan], 0.9)


def test_rest_to_rest_time_coasts_when_the_move_is_long_and_not_when_it_is_short():
    assert rest_to_rest_time(0.1, 1.0, 1.0) == pytest.approx(2.0 * math.sqrt(0.1))  # never at full speed
    assert rest_to_rest_time(math.pi / 2, math.pi / 2, 2 * math.pi) == pytest.approx(1.25)  # 1 s coasting + 0.25
    assert rest_to_rest_time(-0.3, 0.15) == pytest.approx(2.0)
    with pytest.raises(ScenexError, match="speed > 0"):
        rest_to_rest_time(0.1, 0.0)


def test_the_touch_bound_charges_a_sweep_per_cell_a_turn_per_change_of_way_and_a_hop_across():
    # two cells straight on, a quarter turn into the third, a hop three cells along
    cells = [(0, 0), (1, 0), (2, 0), (2, 1), (5, 1)]
    got = touch_time_bound(cells, 0.03, 0.15, math.pi / 2)
    np.testing.assert_allclose(got, [0.2, 0.2, 1.0, 0.4])  # the turn outlasts its sweep; hop 6 cm at 0.3 m/s
    got = touch_time_bound(cells, 0.03, 0.15, math.pi / 2, yaw_accel=2 * math.pi, hop_speed=0.6)
    np.testing.assert_allclose(got, [0.2, 0.2, 1.25, 0.3])
    # turning back (a half turn) costs twice the quarter turn's coasting; a slow turn never beats the sweep
    assert touch_time_bound([(0, 0), (1, 0), (0, 0)], 0.03, 0.15, math.pi / 2)[1] == pytest.approx(2.0)
    assert touch_time_bound([(0, 0), (1, 0), (1, 1)], 0.03, 0.15, 100.0)[1] == pytest.approx(0.2)
    with pytest.raises(ScenexError, match="yaw_rate"):
        touch_time_bound(cells, 0.03, 0.15, 0.0)
    # the same cell again or a diagonal neighbour is a hop: no turn charged, neither on the sweep after it
    got = touch_time_bound([(0, 0), (0, 0), (1, 1), (2, 1), (2, 2)], 0.03, 0.15, math.pi / 2)
    np.testing.assert_allclose(got, [0.2, 0.2 + (math.sqrt(2.0) - 1.0) * 0.1, 0.2, 1.0])
    with pytest.raises(ScenexError, match=r"\(N, 2\)"):
        touch_time_bound([(0, 0, 0), (1, 0, 0)], 0.03, 0.15, 1.0)
    with pytest.raises(ScenexError, match="hop_speed > 0"):
        touch_time_bound(cells, 0.03, 0.15, 1.0, hop_speed=0.0)
    # under the loop's rules the turn comes before a minimum-jerk sweep of 0.375 s (0.03 m at 0.15 m/s peak)
    got = touch_time_bound(cells, 0.03, 0.15, math.pi / 2, faithful=True)
    np.testing.assert_allclose(got, [0.375, 0.375, 1.375, 0.2 + 0.375])


def test_the_bound_script_prints_a_run_against_its_bound_and_names_a_file_that_is_not_a_run(tmp_path):
    script = Path(__file__).resolve().parents[1] / "scripts" / "bound_touch_time.py"
    cells, times = [(0, 0), (1, 0), (2, 0), (2, 1), (5, 1), (5, 2)], [2.0, 2.5, 3.0, 4.5, 5.5, 6.2]
    run = tmp_path / "metrics.json"
    run.write_text(json.dumps({"measurements": [{"cell": c, "sim_time": t} for c, t in zip(cells, times)],
                               "grid": {"cell": 0.03}, "sim_time_s": 7.0}))
    out = subprocess.run([sys.executable, str(script), str(tmp_path), "--yaw-rate-deg", "90", "--yaw-accel", "1e9"],
                         capture_output=True, text=True, check=True).stdout
    row = [c.strip() for c in out.splitlines()[-1].split("|")[1:-1]]
    # 7 s for 6; floor (0.2 + 0.2 + 1.0 + 0.4 + 0.2) / 5 intervals, and with the 2 s start over 6
    assert row[1:5] == ["6", "1.17", "0.40", "0.67"]
    # straight, turn, the sweep after the hop, the hop: n, taken / floor
    assert row[5:] == ["2, 1.0 / 0.4", "1, 1.5 / 1.0", "1, 0.7 / 0.2", "1, 1.0 / 0.4"]
    bad = tmp_path / "bad" / "metrics.json"
    bad.parent.mkdir()
    bad.write_text("[1, 2]")
    res = subprocess.run([sys.executable, str(script), str(bad)], capture_output=True, text=True)
    assert res.returncode == 2 and "bad/metrics.json: not a run's metrics.json" in res.stderr


def test_the_motion_log_records_every_phase_and_the_budget_script_sums_them_by_kind(tmp_path, caplog):
    import logging

    with caplog.at_level(logging.DEBUG, logger="scenex_drake.motion"):
        ref, phases, v_max = _two_phase_reference()
    lines = [r.getMessage() for r in caplog.records if r.name == "scenex_drake.motion"]
    assert len(lines) == 2 and lines[0].startswith("phase t=1.0000 ") and "sweep=0" in lines[0]
    assert "sweep=1 xy=0.0300 z=0.0000" in lines[1] and "timing=min_jerk" in lines[1]
    T_turn = float(lines[0].split("T=")[1].split()[0])
    assert float(lines[1].split("t=")[1].split()[0]) == pytest.approx(1.0 + T_turn, abs=1e-4)
    # the last joint stands for joint 7 in this 3-joint arm (0.1 rad); the largest move is 0.5 rad
    assert "q7=0.1000 dq=0.5000" in lines[0]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        import phase_budget
    finally:
        sys.path.pop(0)
    assert [phase_budget.phase_kind(*a) for a in ((True, 0.03, 0.0, 0.0), (True, 0.0, 0.18, 0.0),
                                                  (False, 0.0, 0.0, 1.3), (False, 0.0, 0.0, 0.002),
                                                  (False, 0.0, 0.1, 0.0), (False, 0.09, 0.0, 0.2))] == [
        "sweep", "descent", "turn", "touch-up", "rise", "across"]
    log = tmp_path / "debug.log"
    log.write_text("\n".join(f"2026-12-24 scenex_drake.motion DEBUG: {x}" for x in lines) + "\nnoise\n")
    (tmp_path / "metrics.json").write_text(json.dumps({"sim_time_s": 3.5}))
    script = Path(__file__).resolve().parents[1] / "scripts" / "phase_budget.py"
    out = subprocess.run([sys.executable, str(script), str(log)], capture_output=True, text=True, check=True).stdout
    row = [c.strip() for c in out.splitlines()[-1].split("|")[1:-1]]
    T_sweep = float(lines[1].split("T=")[1].split()[0])
    assert row[1] == f"{T_turn + T_sweep:.1f}" and row[2] == "3.5"
    assert row[3].startswith("1, ") and row[4].startswith("1, ") and row[5] == "0, 0.0 (0 %)"
    empty = tmp_path / "empty.log"
    empty.write_text("nothing here\n")
    res = subprocess.run([sys.executable, str(script), str(empty)], capture_output=True, text=True)
    assert res.returncode == 2 and "no 'phase' lines" in res.stderr


def test_a_descent_onto_the_table_cruises_at_the_sweep_speed_and_a_level_sweep_keeps_minimum_jerk():
    from scenex_drake.planning.trajectory import is_descent

    v_max, a_max = np.array([1.5, 1.5, 2.0]), np.array([8.0, 8.0, 15.0])
    n = 18  # 18 cm down in 1 cm steps, the joints moving little (the tip speed decides)
    qs = np.column_stack([np.linspace(0.0, 0.05, n + 1), np.linspace(0.0, -0.08, n + 1), np.zeros(n + 1)])
    down = np.column_stack([np.full(n + 1, 0.5), np.zeros(n + 1), np.linspace(0.95, 0.77, n + 1)])
    level = np.column_stack([np.linspace(0.5, 0.68, n + 1), np.zeros(n + 1), np.full(n + 1, 0.77)])
    assert is_descent(down) and not is_descent(level) and not is_descent(down[::-1]) and not is_descent(None)
    jerk_T = phase_timing(qs, v_max, 0.5, down, 0.15)[0]
    assert jerk_T == pytest.approx(1.875 * 0.18 / 0.15)
    ref = reference_from_phases(qs[0], 0.0, [(qs, down)], v_max, 0.5, 0.15, a_max=a_max)
    # 0.18 m at 0.15 m/s plus one ramp (at least 0.05 s): well under minimum jerk's 2.25 s
    assert 1.2 < ref.end_time < 0.7 * jerk_T
    # without the acceleration limits (minimum jerk everywhere) it keeps minimum jerk
    assert reference_from_phases(qs[0], 0.0, [(qs, down)], v_max, 0.5, 0.15).end_time == pytest.approx(jerk_T)
    # a level sweep of the same length keeps minimum jerk with them too
    assert reference_from_phases(qs[0], 0.0, [(qs, level)], v_max, 0.5, 0.15, a_max=a_max).end_time == \
        pytest.approx(jerk_T)
