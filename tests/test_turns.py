"""The hand's turns in place: the whole arm shares the yaw (core.motion.fastest_yaw_step), and a
sweep that keeps its heading has no turn phase of its own."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenex_drake.core.motion import cruise_timing, fastest_yaw_step
from scenex_drake.errors import ScenexError
from scenex_drake.planning.finger_pose import pointing_error
from scenex_drake.sim.params import fingertip_ik
from scenex_drake.sim.scenario import Scenario
from scenex_drake.sim.station import make_arm_plant

TIP_Z = 0.75 + 0.02


def _toy_jacobian():
    # joints 0 and 1 yaw the tip (w_z = 1); joint 0 also pushes it along x, which joint 2
    # (a pure slide) must undo
    J = np.zeros((6, 3))
    J[2, 0] = J[2, 1] = 1.0
    J[3, 0], J[3, 2] = 0.5, 1.0
    return J


def test_the_fastest_yaw_step_drives_both_yaw_joints_at_their_limits_and_holds_the_tip():
    J, v = _toy_jacobian(), np.array([2.0, 1.0, 4.0])
    dq = fastest_yaw_step(J, 0.1, v)
    # both at their limits for the same time t: 2 t + 1 t = 0.1, and joint 2 undoes 0.5 dq_0
    t = 0.1 / 3.0
    assert dq == pytest.approx([2 * t, t, -t], abs=1e-9)
    assert J @ dq == pytest.approx([0, 0, 0.1, 0, 0, 0], abs=1e-9)
    # least squares (what an IK kept near the last waypoint does) takes longer at these limits
    ls = np.linalg.lstsq(J, np.array([0, 0, 0.1, 0, 0, 0]), rcond=None)[0]
    assert np.max(np.abs(ls) / v) > 1.2 * np.max(np.abs(dq) / v)


def test_the_fastest_yaw_step_keeps_a_joint_at_its_limit_and_says_when_none_can_turn():
    J, v = _toy_jacobian(), np.array([2.0, 1.0, 4.0])
    q, lo, hi = np.zeros(3), -np.ones(3), np.array([0.0, 1.0, 1.0])  # joint 0 at its upper limit
    dq = fastest_yaw_step(J, 0.1, v, q, lo, hi)
    assert dq == pytest.approx([0.0, 0.1, 0.0], abs=1e-9)
    assert fastest_yaw_step(J, 0.1, v, q, lo, np.zeros(3)) is None
    with pytest.raises(ScenexError, match="Jacobian"):
        fastest_yaw_step(np.zeros((3, 3)), 0.1, v)


@pytest.fixture(scope="module")
def ik():
    sc = Scenario()
    return fingertip_ik(make_arm_plant(sc), sc), np.array(sc.robot.iiwa_q0)


def _turn_seconds(ik, q, x, y, yaw, turn):
    yaw1 = yaw + turn
    ok, phases, why = ik.plan_move(q, [x + 0.03 * math.cos(yaw1), y + 0.03 * math.sin(yaw1), TIP_Z], yaw1)
    assert ok and len(phases) == 2, why
    qs, tips = phases[0]
    return cruise_timing(qs, ik.v_max, ik.a_limits, 0.9, tips, 0.3)[0], qs, tips


def test_a_turn_in_place_shares_the_yaw_with_the_arm_and_is_faster_than_the_wrist_led_one(ik, monkeypatch):
    ik, q0 = ik
    cases = [(0.55, 0.0, 0.0, 0.5 * math.pi), (0.65, 0.2, 0.5 * math.pi, -0.5 * math.pi),
             (0.6, -0.25, 0.0, math.pi)]
    solved = [ik.solve([x, y, TIP_Z], yaw, q0) for x, y, yaw, _ in cases]
    assert all(r.ok for r in solved)
    starts = [r.q for r in solved]
    fast = []
    for (x, y, yaw, turn), q in zip(cases, starts):
        T, qs, tips = _turn_seconds(ik, q, x, y, yaw, turn)
        fast.append(T)
        assert np.max(np.linalg.norm(tips - tips[0], axis=1)) < 1e-3  # the tip stays where it is
        assert all(math.degrees(pointing_error(ik.fingertip_pose(qq).rotation())) < 0.5 for qq in qs)
        assert abs(qs[-1, -1] - qs[0, -1]) < 0.8 * abs(turn)  # the wrist makes under 80 % of it
    monkeypatch.setattr(ik, "whole_arm_turns", False)
    slow = [_turn_seconds(ik, q, x, y, yaw, turn)[0] for (x, y, yaw, turn), q in zip(cases, starts)]
    assert all(f < s for f, s in zip(fast, slow)), (fast, slow)
    assert sum(fast) < 0.95 * sum(slow), (fast, slow)


def test_a_sweep_that_keeps_its_heading_has_no_turn_phase(ik):
    ik, q0 = ik
    q = ik.solve([0.55, 0.0, TIP_Z], 0.0, q0).q
    ok, phases, why = ik.plan_move(q, [0.58, 0.0, TIP_Z], 0.0)
    assert ok and len(phases) == 1, (why, len(phases))
    ok, phases, why = ik.plan_move(q, [0.58, 0.0, TIP_Z], math.radians(1.0))  # a real turn keeps its phase
    assert ok and len(phases) == 2, (why, len(phases))


def test_the_turn_benchmark_prints_both_ways_and_names_a_bad_option():
    script = Path(__file__).resolve().parents[1] / "scripts" / "bench_turns.py"
    run = subprocess.run([sys.executable, str(script), "--points", "1"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "| whole arm | quarter turn |" in run.stdout and "| wrist-led (least squares) | quarter turn |" in run.stdout
    ratio = float(run.stdout.split("ratio ")[1].split("x")[0])
    assert ratio > 1.02, run.stdout
    bad = subprocess.run([sys.executable, str(script), "--points", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--points must be in 1..8" in bad.stderr


def _winding():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "wrist_winding.py"
    spec = importlib.util.spec_from_file_location("wrist_winding", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_wrist_model_forces_the_fourth_quarter_turn_the_same_way_the_long_way_round():
    ww = _winding()
    # +x, +y, -x, -y, +x: four quarter turns the same way (a block circled), 70 deg of joint 7
    # each from 0 at the start: the third reaches -210 < -173, so it goes the long way (+200)
    cells = [(0, 0), (0, 1), (1, 1), (1, 0), (0, 0), (0, 1)]
    hs = ww.headings(cells)
    assert hs == [0.0, 90.0, 180.0, -90.0, 0.0]
    assert ww.long_turns(hs, 0.0, 70.0, 200.0, 173.0, lookahead=False) == 1
    # mounted so that the wrist starts at +150 (offset 150): room for all four the short way
    assert ww.long_turns(hs, 150.0, 70.0, 200.0, 173.0, lookahead=False) == 0
    # back and forth across the wrist's range: lookahead can do no better than 1 here
    assert ww.long_turns(hs, 0.0, 70.0, 200.0, 173.0, lookahead=True) == 1
    # a hop (not neighbours) is skipped: the wrist keeps where it was
    assert ww.headings([(0, 0), (0, 1), (3, 3), (3, 4)]) == [0.0, None, 0.0]


def test_the_wrist_script_names_a_file_that_is_not_a_run(tmp_path):
    bad = tmp_path / "measurements.jsonl"
    bad.write_text('{"index": 1}\n')
    script = Path(__file__).resolve().parents[1] / "scripts" / "wrist_winding.py"
    run = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "not a run's measurements.jsonl" in run.stderr
    good = tmp_path / "run" / "measurements.jsonl"
    good.parent.mkdir()
    good.write_text("\n".join(json.dumps({"cell": c}) for c in [(0, 0), (0, 1), (1, 1), (1, 0), (0, 0), (0, 1)]))
    bad.unlink()
    run = subprocess.run([sys.executable, str(script), str(tmp_path), "--step", "90"], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0 and "| +0 | 1 |" in run.stdout, run.stdout
