"""Fingertip motion: pure timing/orientation logic (core.motion), global IK on
the station's controller plant (planning.fingertip_ik), joint references
(planning.trajectory), and the FingertipController driving the station's arm."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from scenex_drake.core.motion import (
    cartesian_waypoints,
    min_jerk,
    phase_timing,
    within_reach,
    wrap_angle,
    yaw_from_direction,
)
from scenex_drake.planning.finger_pose import finger_down_rotation, pointing_error
from scenex_drake.planning.fingertip_ik import FingertipIk, solve_fingertip_ik
from scenex_drake.planning.trajectory import reference_from_phases
from scenex_drake.sim import models as M
from scenex_drake.sim.params import fingertip_ik
from scenex_drake.sim.scenario import ObjectConfig, Scenario
from scenex_drake.sim.station import build_station, make_arm_plant
from scenex_drake.systems.fingertip_controller import FingertipController
from scenex_drake.systems.messages import FingertipTarget, MotionStatus

# the default scenario: table top at z = 0.75, the arm's base on it at the origin;
# the fingertip sweeps 2 cm over the table (ExplorationConfig.fingertip_height)
TABLE_Z = 0.75
TIP_Z = TABLE_Z + 0.02
Q_NOMINAL = np.array(Scenario().robot.iiwa_q0)


# ------------------------------------------------------------------ pure logic

def test_a_target_is_the_same_within_a_micrometre_and_a_milliradian_whatever_its_speed():
    a = FingertipTarget((0.5, 0.1, 0.77), 0.3)
    assert a.same_as(FingertipTarget((0.5 + 9e-7, 0.1, np.float64(0.77)), 0.3 + 2 * math.pi + 5e-4))
    assert a.same_as(FingertipTarget((0.5, 0.1, 0.77), 0.3, speed_scale=0.5))
    assert not a.same_as(FingertipTarget((0.5, 0.1 - 2e-6, 0.77), 0.3))
    assert not a.same_as(FingertipTarget((0.5, 0.1, 0.77), 0.3 + 2e-3))
    assert not a.same_as(FingertipTarget((0.5, 0.1, 0.77), 0.3, approach=True))
    assert not a.same_as(FingertipTarget()) and not FingertipTarget().same_as(FingertipTarget())


def test_yaw_from_direction_and_wrap():
    assert yaw_from_direction([1, 0]) == 0.0
    assert yaw_from_direction([0, 2]) == pytest.approx(math.pi / 2)
    assert yaw_from_direction([-1, -1]) == pytest.approx(-3 * math.pi / 4)
    assert yaw_from_direction([0, 0], fallback=0.3) == 0.3
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)


def test_finger_down_rotation_axes():
    R = finger_down_rotation(math.pi / 2).matrix()
    assert R[:, 2] == pytest.approx([0, 0, -1])  # finger axis down
    assert R[:, 0] == pytest.approx([0, 1, 0], abs=1e-12)  # pads face +y
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert pointing_error(finger_down_rotation(1.0)) == pytest.approx(0.0, abs=1e-7)


def test_within_reach_is_planar_distance_to_base():
    assert within_reach([0.78, 0.0, 5.0], [0, 0, 0]) == (True, pytest.approx(0.78))
    ok, d = within_reach([0.7, 0.7, 0.0], [0.1, 0.1, 0.0])
    assert not ok and d == pytest.approx(math.sqrt(0.72))


def test_min_jerk_clips_and_is_symmetric():
    assert min_jerk(np.array([-1.0, 0.0, 0.5, 1.0, 2.0])).tolist() == pytest.approx([0, 0, 0.5, 1, 1])
    assert min_jerk(0.25) + min_jerk(0.75) == pytest.approx(1.0)
    assert min_jerk(0.1) == pytest.approx(10e-3 - 15e-4 + 6e-5)


def test_cartesian_waypoints_spacing_and_turn_direction():
    wps = cartesian_waypoints([0, 0, 0.1], 0.0, [0.025, 0, 0.1], 0.0)
    assert len(wps) == 3  # 2.5 cm in steps of at most 1 cm
    assert wps[0][0] == pytest.approx([0.025 / 3, 0, 0.1]) and wps[-1][0] == pytest.approx([0.025, 0, 0.1])
    turn = cartesian_waypoints([0, 0, 0], 0.0, [0, 0, 0], math.pi / 2)
    assert len(turn) == 9 and turn[0][1] == pytest.approx(math.radians(10))
    long = cartesian_waypoints([0, 0, 0], 0.0, [0, 0, 0], math.pi / 2, long_way=True)
    assert len(long) == 27 and long[0][1] == pytest.approx(-math.radians(10))
    assert wrap_angle(long[-1][1]) == pytest.approx(math.pi / 2)
    assert len(cartesian_waypoints([0, 0, 0], 0.0, [1.0, 0, 0], 0.0, max_count=40)) == 40


def ts_at(u):
    """Minimum-jerk time fraction at which the path parameter reaches u."""
    s = np.linspace(0, 1, 200001)
    return float(s[np.searchsorted(min_jerk(s), u)])


def test_phase_timing_keeps_joints_under_their_speed_share():
    v_max = np.array([1.0, 2.0])
    qs = np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.8]])
    T, u = phase_timing(qs, v_max, 0.5)
    # segment needs: 0.2 / 0.5 = 0.4 s, 0.8 / 1.0 = 0.8 s -> T = 1.875 * 1.2 s
    assert T == pytest.approx(2.25) and u == pytest.approx([0.0, 1 / 3, 1.0])
    ref = reference_from_phases(qs[0], 1.0, [(qs, None)], v_max, 0.5)
    assert ref.end_time == pytest.approx(1.0 + T)
    ts = np.linspace(1.0, 1.0 + T, 4001)
    q = np.array([ref.value(t) for t in ts])
    v = np.array([ref.velocity(t) for t in ts])
    a = np.array([ref.acceleration(t) for t in ts])
    # the spline passes each waypoint at its minimum-jerk time, within 10 % of the joint's share
    assert np.all(np.abs(v).max(axis=0) <= 0.5 * v_max * 1.1)
    assert ref.value(0.0) == pytest.approx(qs[0]) and ref.value(9.0) == pytest.approx(qs[-1])
    # it passes the middle waypoint when the minimum-jerk scaling reaches u = 1/3
    t_knot = 1.0 + T * ts_at(1 / 3)
    assert ref.value(t_knot) == pytest.approx([0.2, 0.0], abs=2e-5)
    # velocity and acceleration are the derivatives of the position (what the controller feeds forward)
    dt = np.diff(ts)[:, None]
    np.testing.assert_allclose(np.diff(q, axis=0) / dt, 0.5 * (v[1:] + v[:-1]), atol=2e-3)
    np.testing.assert_allclose((np.diff(v, axis=0) / dt)[1:-1], (0.5 * (a[1:] + a[:-1]))[1:-1], atol=5e-2)
    # at rest at both ends and outside the move: no velocity kink into the hold
    assert ref.velocity(1.0) == pytest.approx([0, 0], abs=1e-9) and ref.velocity(1.0 + T) == pytest.approx([0, 0])
    assert ref.velocity(0.5) == pytest.approx([0, 0]) and ref.acceleration(9.0) == pytest.approx([0, 0])
    # the tip-speed cap: 3 cm at 0.1 m/s
    T2, _ = phase_timing(np.zeros((2, 2)), v_max, 0.5, tip_points=[[0, 0, 0], [0.03, 0, 0]], tip_speed=0.1)
    assert T2 == pytest.approx(1.875 * 0.3)


# ------------------------------------------------------- the station's plant
@pytest.fixture(scope="module")
def scenario():
    return Scenario()  # arm base level with the table top (z = 0.75), table centre x = 0.55


@pytest.fixture(scope="module")
def ik(scenario):
    return fingertip_ik(make_arm_plant(scenario), scenario)


# ---------------------------------------------------------------------- IK
@pytest.mark.parametrize("x, y, yaw", [(0.55, 0.0, 0.0), (0.5, 0.3, math.pi / 2), (0.45, -0.35, 2.5),
                                       (0.7, 0.2, -1.0), (0.4, 0.3, math.pi)])
def test_reachable_targets_solve_down_and_along_yaw(ik, x, y, yaw):
    ok, q, err, reason = solve_fingertip_ik(ik, [x, y, TIP_Z], yaw, Q_NOMINAL)
    assert ok, reason
    X = ik.fingertip_pose(q)
    assert np.linalg.norm(X.translation() - [x, y, TIP_Z]) < 2e-3
    assert err < 2e-3
    assert math.degrees(pointing_error(X.rotation())) < 1.0
    pad = X.rotation().matrix()[:, 0]
    assert abs(math.degrees(wrap_angle(math.atan2(pad[1], pad[0]) - yaw))) < 1.0
    assert np.all(q >= ik.q_lower) and np.all(q <= ik.q_upper)


def test_out_of_reach_and_infeasible_targets_fail_with_a_reason(ik):
    ok, q, err, reason = solve_fingertip_ik(ik, [0.95, 0.0, TIP_Z], 0.0, Q_NOMINAL)
    assert not ok and "out of reach" in reason and "0.950" in reason
    assert q == pytest.approx(Q_NOMINAL)
    # within the planar radius but right next to the base column: no solution
    ok, q, err, reason = solve_fingertip_ik(ik, [0.05, 0.0, TIP_Z], 0.0, Q_NOMINAL)
    assert not ok and "no solution" in reason
    ok, _, _, reason = solve_fingertip_ik(ik, [np.nan, 0.0, TIP_Z], 0.0, Q_NOMINAL)
    assert not ok and "finite" in reason


# ------------------------------------------------- re-configuring moves
# pads facing -x over (0.465, -0.195); the next cell is 3 cm on along +y
P_FROM, P_TO = np.array([0.465, -0.195, TIP_Z]), np.array([0.465, -0.165, TIP_Z])


class _RefusesTurns(FingertipIk):
    """IK whose Cartesian chains refuse any change of yaw below ``max_turn_z``
    (the wrist at its limit, as a test can force it)."""

    max_turn_z = math.inf

    def solve_chain(self, q_start, poses, max_joint_step=0.35):
        yaw_now = self.pad_yaw(q_start)
        if any(abs(wrap_angle(y - yaw_now)) > 0.02 and p[2] < self.max_turn_z for p, y in poses):
            return False, [], "turning refused by the test"
        return super().solve_chain(q_start, poses, max_joint_step)


def _refusing_ik(scenario, max_turn_z):
    ik = _RefusesTurns.on_plant(make_arm_plant(scenario), M.FINGERTIP_FRAME, M.IIWA_JOINTS, M.IIWA_BASE_FRAME,
                                q_nominal=scenario.robot.iiwa_q0)
    ik.max_turn_z = max_turn_z
    res = ik.solve(P_FROM, math.pi, Q_NOMINAL)
    assert res.ok, res.reason
    return ik, res.q


def _tips(ik, qs):
    return np.array([ik.fingertip_pose(q).translation() for q in qs])


def _assert_slides_in_at_sweep_height(ik, phases, yaw):
    """The last phase is the measurement sweep from P_FROM to P_TO: on the line
    at the sweep height, pads facing the motion."""
    tips = _tips(ik, phases[-1][0])
    assert np.max(np.abs(tips[:, 2] - TIP_Z)) < 1e-3
    assert np.max(np.abs(tips[:, 0] - P_FROM[0])) < 1e-3  # on the line x = 0.465
    assert np.linalg.norm(tips[0] - P_FROM) < 1e-3 and np.linalg.norm(tips[-1] - P_TO) < 1e-3
    assert np.all(np.diff(tips[:, 1]) > 0)  # monotone along +y
    for q in phases[-1][0]:
        assert abs(wrap_angle(ik.pad_yaw(q) - yaw)) < math.radians(1.0)


def test_the_first_move_crosses_above_the_objects_and_comes_straight_down(ik):
    q0 = Q_NOMINAL
    p0 = ik.fingertip_pose(q0).translation()
    target, z_top = np.array([0.62, 0.10, TIP_Z]), TABLE_Z + 0.20
    assert p0[2] > TIP_Z + 0.05 and np.hypot(*(p0[:2] - target[:2])) > 0.1
    ok, phases, reason = ik.plan_move(q0, target, 0.3, approach_z=z_top)
    assert ok, reason
    rise, across, down = (_tips(ik, qs) for qs, _ in phases)
    assert np.max(np.abs(rise[:, :2] - p0[:2])) < 1e-3 and rise[-1][2] == pytest.approx(z_top, abs=1e-3)
    assert np.max(np.abs(across[:, 2] - z_top)) < 1e-3
    assert np.max(np.abs(down[:, :2] - target[:2])) < 1e-3 and np.linalg.norm(down[-1] - target) < 1e-3
    # without approach_z, the same move goes down where the tip is and slides across at the sweep height
    ok, phases, _ = ik.plan_move(q0, target, 0.3)
    assert ok and np.max(np.abs(_tips(ik, phases[-1][0])[:, 2] - TIP_Z)) < 1e-3


def test_a_blocked_turn_is_made_lifted_over_the_start_never_lowered_onto_the_target(scenario):
    ik, q0 = _refusing_ik(scenario, max_turn_z=TIP_Z + 0.05)
    ok, phases, reason = ik.plan_move(q0, P_TO, math.pi / 2, lift_height=0.15)
    assert ok, reason
    # rise, turn 15 cm up, lower back onto the start, slide
    assert len(phases) == 4
    rise, turn, lower = (_tips(ik, qs) for qs, _ in phases[:3])
    assert np.max(np.abs(rise[:, :2] - P_FROM[:2])) < 1e-3 and rise[-1][2] == pytest.approx(TIP_Z + 0.15, abs=1e-3)
    assert np.max(np.abs(turn - (P_FROM + [0, 0, 0.15]))) < 1e-3  # turns in place, up there
    assert np.max(np.abs(lower[:, :2] - P_FROM[:2])) < 1e-3 and np.linalg.norm(lower[-1] - P_FROM) < 1e-3
    _assert_slides_in_at_sweep_height(ik, phases, math.pi / 2)


def test_a_lifted_turn_cruises_within_the_arms_acceleration_limits_and_the_sweep_keeps_its_time(scenario):
    ik, q0 = _refusing_ik(scenario, max_turn_z=TIP_Z + 0.05)
    # drake's measured limits (MODEL_FACTS), read from models/iiwa14.sdf
    assert ik.a_limits == pytest.approx([8.57, 8.57, 8.74, 11.36, 12.23, 15.72, 15.72])
    assert FingertipController(ik).transit_a_max is None  # a controller times every phase by minimum jerk by default
    ok, phases, reason = ik.plan_move(q0, P_TO, math.pi / 2, lift_height=0.15)
    assert ok, reason
    slow, fast = (reference_from_phases(q0, 0.0, phases, ik.v_max, 0.5, 0.15, 0.9, 0.3, a_max)
                  for a_max in (None, ik.a_limits))
    T_sweep, _ = phase_timing(phases[-1][0], ik.v_max, 0.5, phases[-1][1], 0.15)
    # rise, turn and lower take at least a quarter less time
    assert fast.end_time - T_sweep < 0.75 * (slow.end_time - T_sweep)
    # the sweep (the measurement) is the same motion, shifted in time
    for u in np.linspace(0.0, 1.0, 21):
        np.testing.assert_allclose(fast.sample(fast.end_time - u * T_sweep)[1],
                                   slow.sample(slow.end_time - u * T_sweep)[1], atol=1e-9)
    peak_v, peak_a = [], []
    for ref in (slow, fast):
        ts = np.linspace(0.0, ref.end_time, 4001)
        peak_v.append(np.abs([ref.sample(t)[1] for t in ts]).max(axis=0))
        peak_a.append(np.abs([ref.sample(t)[2] for t in ts]).max(axis=0))
    assert np.all(peak_v[1] <= 1.05 * 0.9 * ik.v_max)
    # the ramps bound the speeding up; neither timing bounds the path's curvature (the rise turns
    # joint 3 at about 2.4x its limit under minimum jerk already): the cruise adds at most a quarter
    assert np.all(peak_a[1] <= np.maximum(ik.a_limits, 1.25 * peak_a[0]))
    assert peak_a[0][2] > 2.0 * ik.a_limits[2]


def test_the_last_resort_joint_move_is_made_lifted_then_the_finger_slides_in(scenario):
    ik, q0 = _refusing_ik(scenario, max_turn_z=math.inf)
    ok, phases, reason = ik.plan_move(q0, P_TO, math.pi / 2, lift_height=0.15)
    assert ok, reason
    assert len(phases) == 4
    q_joint, tips_joint = phases[1]
    q_a, q_b = q_joint[0], q_joint[-1]
    # the joint-space move starts and ends 15 cm over the start, the pads turned;
    # its tip points are the tip's real path (the timing keeps it under tip_speed)
    for q in (q_a, q_b):
        assert np.linalg.norm(ik.fingertip_pose(q).translation() - (P_FROM + [0, 0, 0.15])) < 1e-3
    assert abs(wrap_angle(ik.pad_yaw(q_b) - math.pi / 2)) < math.radians(1.0)
    assert len(q_joint) >= 3 and np.allclose(_tips(ik, q_joint), tips_joint)
    lower = _tips(ik, phases[2][0])
    assert np.max(np.abs(lower[:, :2] - P_FROM[:2])) < 1e-3 and lower[-1][2] == pytest.approx(TIP_Z, abs=1e-3)
    _assert_slides_in_at_sweep_height(ik, phases, math.pi / 2)
    # a target no IK reaches still fails with a reason
    ok, _, reason = ik.plan_move(q0, [0.05, 0.0, TIP_Z], math.pi / 2)
    assert not ok and "no solution" in reason


# ------------------------------------------------------ the system, simulated
def _station_with_controller(scenario):
    builder = DiagramBuilder()
    station = build_station(scenario, arm_command="state_and_acceleration")
    builder.AddSystem(station.diagram)
    ctrl = builder.AddSystem(FingertipController(fingertip_ik(make_arm_plant(scenario), scenario), tip_speed=0.2))
    builder.Connect(ctrl.GetOutputPort("iiwa_state_desired"), station.diagram.GetInputPort("iiwa_state_desired"))
    builder.Connect(ctrl.GetOutputPort("iiwa_acceleration_desired"),
                    station.diagram.GetInputPort("iiwa_acceleration_desired"))
    builder.Connect(station.diagram.GetOutputPort("iiwa_state"), ctrl.GetInputPort("iiwa_state"))
    builder.ExportInput(ctrl.GetInputPort("fingertip_target"), "fingertip_target")
    builder.ExportInput(station.diagram.GetInputPort("head_position"), "head_position")
    return builder.Build(), station, ctrl


def _is(ctrl, ctx, status) -> bool:
    """The controller reports ``status`` about the target on its input now."""
    report = ctrl.GetOutputPort("status").Eval(ctx)
    return report.about(ctrl.GetInputPort("fingertip_target").Eval(ctx)) and report.status == status


def test_controller_on_the_station_reaches_targets_and_flags_failures(scenario):
    diagram, station, ctrl = _station_with_controller(scenario)
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    diagram.GetInputPort("head_position").FixValue(root, scenario.head.pan_tilt(scenario.head.fixations[0]))
    plant, plant_ctx = station.plant, station.plant.GetMyContextFromRoot(root)
    tip = plant.GetFrameByName(M.FINGERTIP_FRAME, station.hand)
    ctrl_ctx = ctrl.GetMyContextFromRoot(root)
    def at_target():
        return _is(ctrl, ctrl_ctx, MotionStatus.AT_TARGET)

    def ik_failed():
        return _is(ctrl, ctrl_ctx, MotionStatus.IK_FAILED)

    def command(p, yaw):
        diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget(tuple(p), yaw))

    target = np.array([0.55, 0.2, TIP_Z])
    # pads to face -y: from q0 (pads +x, joint 7 at -2.03 rad) a +pi/2 turn would
    # need joint 7 past its -3.05 limit and take the long way round
    command(target, -math.pi / 2)
    sim.Initialize()
    assert not at_target()
    sim.AdvanceTo(0.02)
    end = ctrl.reference(ctrl_ctx).end_time
    assert 2.0 < end < 8.0  # a 90 deg turn, then 0.27 m at a 0.2 m/s peak
    sim.AdvanceTo(end - 0.2)
    assert not at_target()
    sim.AdvanceTo(end + 0.3)
    X = tip.CalcPoseInWorld(plant_ctx)
    assert np.linalg.norm(X.translation() - target) < 5e-3
    assert math.degrees(pointing_error(X.rotation())) < 1.0
    assert at_target() and not ik_failed()
    q_cmd = ctrl.GetOutputPort("iiwa_position").Eval(ctrl_ctx)
    assert np.all(q_cmd >= ctrl.ik.q_lower) and np.all(q_cmd <= ctrl.ik.q_upper)

    # an unreachable target: flagged, no exception, the arm holds its pose
    command([1.2, 0.0, TIP_Z], -math.pi / 2)
    t = root.get_time()
    sim.AdvanceTo(t + 0.2)
    assert ik_failed() and not at_target()
    assert "out of reach" in ctrl.GetOutputPort("status").Eval(ctrl_ctx).reason
    assert np.linalg.norm(tip.CalcPoseInWorld(plant_ctx).translation() - target) < 5e-3

    # the next cell, 3 cm on along +x: the flag clears at once; the pads turn
    # to face +x in place, then the tip slides on the line at the sweep height
    target2 = target + [0.03, 0.0, 0.0]
    command(target2, 0.0)
    assert not ik_failed()
    sim.AdvanceTo(root.get_time() + 0.02)
    end = ctrl.reference(ctrl_ctx).end_time
    p = []
    while root.get_time() < end + 0.3:
        sim.AdvanceTo(root.get_time() + 0.05)
        p.append(tip.CalcPoseInWorld(plant_ctx).translation())
    p = np.array(p)
    assert np.max(np.abs(p[:, 2] - TIP_Z)) < 2e-3  # height over the table
    assert np.max(np.abs(p[:, 1] - 0.2)) < 2e-3  # off the line between the cells
    assert np.all((p[:, 0] > 0.55 - 3e-3) & (p[:, 0] < 0.58 + 3e-3))  # overshoot at a 0.2 m/s peak: ~2 mm
    X = tip.CalcPoseInWorld(plant_ctx)
    assert np.linalg.norm(X.translation() - target2) < 5e-3
    pad = X.rotation().matrix()[:, 0]
    assert abs(math.degrees(math.atan2(pad[1], pad[0]))) < 1.0
    assert at_target()


class _BlockRig:
    """The station and controller with a 40 kg block (x = 0.57 face) 6 mm ahead
    of the pads, the fingertip at rest at (0.55, 0.20), pads facing +x."""

    def __init__(self):
        block = ObjectConfig(name="block", shape="box", size=[0.06, 0.06, 0.06], position=[0.60, 0.20], mass=40.0)
        scenario = Scenario(objects=[block])
        self.diagram, self.station, self.ctrl = _station_with_controller(scenario)
        self.sim = Simulator(self.diagram)
        self.root = self.sim.get_mutable_context()
        self.diagram.GetInputPort("head_position").FixValue(
            self.root, scenario.head.pan_tilt(scenario.head.fixations[0]))
        self.ctrl_ctx = self.ctrl.GetMyContextFromRoot(self.root)
        self.st_ctx = self.station.diagram.GetMyContextFromRoot(self.root)
        self.plant_ctx = self.station.plant.GetMyContextFromRoot(self.root)
        self.command([0.55, 0.20, TIP_Z])
        self.sim.Initialize()
        self.sim.AdvanceTo(0.02)
        self.finish_move()

    def out(self, name):
        return self.ctrl.GetOutputPort(name).Eval(self.ctrl_ctx)

    def is_(self, status) -> bool:
        return _is(self.ctrl, self.ctrl_ctx, status)

    def reason(self) -> str:
        return self.out("status").reason

    def command(self, p_WF):
        self.diagram.GetInputPort("fingertip_target").FixValue(self.root, FingertipTarget(tuple(p_WF), 0.0))

    def advance(self, dt):
        self.sim.AdvanceTo(self.root.get_time() + dt)

    def finish_move(self):
        self.sim.AdvanceTo(self.ctrl.reference(self.ctrl_ctx).end_time + 0.3)

    def q_meas(self):
        return self.station.diagram.GetOutputPort("iiwa_state").Eval(self.st_ctx)[:7].copy()

    def tip_of(self, q):
        return self.ctrl.ik.fingertip_pose(q).translation()

    def lag(self):
        """Measured fingertip's distance from the commanded one (m)."""
        return float(np.linalg.norm(self.tip_of(self.q_meas()) - self.tip_of(self.out("iiwa_position"))))

    def block_xyz(self):
        return self.station.object_body("block").EvalPoseInWorld(self.plant_ctx).translation()


def test_an_arm_blocked_off_its_pads_stops_and_says_so():
    # the finger cannot push the 40 kg block, so the fingertip falls behind the
    # commanded one, and at 1 cm the arm holds
    rig = _BlockRig()
    out = rig.out
    assert rig.is_(MotionStatus.AT_TARGET)  # free motion never counts as blocked
    p_block0 = rig.block_xyz()
    rig.command([0.65, 0.20, TIP_Z])  # far past the face: the lag must pass 1 cm before the move ends
    t0 = rig.root.get_time()
    lags = []
    while not rig.is_(MotionStatus.BLOCKED) and rig.root.get_time() < t0 + 2.0:
        rig.advance(0.01)
        lags.append(rig.lag())
    assert rig.is_(MotionStatus.BLOCKED)
    # flagged as the lag passed 1 cm: the samples (10 ms apart, not in step with the
    # controller's ticks) saw it under 1 cm before, and close to it at the end
    assert max(lags[:-2]) <= 0.01 and 0.008 < max(lags) < 0.013
    assert "blocked" in rig.reason()
    q_hold = out("iiwa_position").copy()
    rig.advance(0.5)
    np.testing.assert_allclose(out("iiwa_position"), q_hold)  # holds, does not push on
    p = rig.tip_of(rig.q_meas())
    assert 0.555 < p[0] < 0.575  # stopped at the block's face (x = 0.57), well short of 0.65
    assert np.linalg.norm((rig.block_xyz() - p_block0)[:2]) < 2e-3
    # back to the free cell
    rig.command([0.55, 0.20, TIP_Z])
    rig.advance(0.02)
    assert rig.is_(MotionStatus.MOVING)
    rig.finish_move()
    assert rig.is_(MotionStatus.AT_TARGET)


def test_a_deflected_arm_plans_its_next_move_from_where_it_is_and_a_stop_short_is_blocked():
    rig = _BlockRig()
    out, tip_of = rig.out, rig.tip_of
    # press into the block until the tip lags 5-10 mm (a contact the pads felt would
    # send the finger back now), then command the way back
    rig.command([0.62, 0.20, TIP_Z])
    while rig.lag() < 0.005:
        rig.advance(0.01)
    assert not rig.is_(MotionStatus.BLOCKED)
    rig.command([0.55, 0.20, TIP_Z])
    q_cmd_before = out("iiwa_position").copy()
    rig.advance(0.01)
    first = rig.ctrl.reference(rig.ctrl_ctx).q_start
    # the new move starts within a tick's motion of the measured arm, not at the commanded one, 5 mm on
    assert np.linalg.norm(tip_of(first) - tip_of(rig.q_meas())) < 2e-3
    assert np.linalg.norm(tip_of(first) - tip_of(q_cmd_before)) > 3e-3
    rig.finish_move()
    assert rig.is_(MotionStatus.AT_TARGET)
    # a target 4 mm inside the block: the lag never reaches 1 cm, but the tip
    # stops short of the target, and settle_time after the move that is blocked too
    rig.command([0.57 - 0.014 + 0.004, 0.20, TIP_Z])
    rig.advance(0.02)
    end = rig.ctrl.reference(rig.ctrl_ctx).end_time
    rig.sim.AdvanceTo(end + 0.4)
    assert rig.is_(MotionStatus.MOVING)
    rig.sim.AdvanceTo(end + 0.6)
    assert rig.is_(MotionStatus.BLOCKED) and "blocked" in rig.reason()


def test_no_move_before_the_contact_sensors_are_calibrated(scenario):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from ticks import Ticker

    from scenex_drake.systems.messages import HapticReading

    ctrl = FingertipController(fingertip_ik(make_arm_plant(scenario), scenario))
    ctx = ctrl.CreateDefaultContext()
    ctrl.GetInputPort("iiwa_state").FixValue(ctx, np.concatenate([Q_NOMINAL, np.zeros(7)]))
    ctrl.GetInputPort("fingertip_target").FixValue(ctx, FingertipTarget((0.55, 0.0, TIP_Z), 0.0))
    ctrl.GetInputPort("haptic").FixValue(ctx, HapticReading(calibrated=False))
    ticker = Ticker(ctrl, ctx, 0.005)
    ticker.tick(4)
    assert ctrl.GetOutputPort("status").Eval(ctx).status == MotionStatus.IDLE
    np.testing.assert_allclose(ctrl.GetOutputPort("iiwa_position").Eval(ctx), Q_NOMINAL)
    ctrl.GetInputPort("haptic").FixValue(ctx, HapticReading(calibrated=True))
    ticker.tick(1)
    assert ctrl.GetOutputPort("status").Eval(ctx).status == MotionStatus.MOVING


@pytest.mark.parametrize("n_WC, dy", [((0.0, 1.0, 0.0), -0.008),  # placed behind the way it went: away from it
                                      ((0.0, -1.0, 0.0), 0.008),  # placed ahead: back the way it came
                                      ((math.nan,) * 3, 0.008)])  # not placed: the way it came
def test_a_torque_stop_backs_off_away_from_where_the_torques_placed_it(ik, n_WC, dy):
    # mid-way through a slide along -y (pads facing +x); a tall object rocking back after the
    # finger that left it hits it from behind (+y): the way it came leads into it
    ctrl = FingertipController(ik, tip_speed=0.15)
    res0, res1 = ik.solve(np.array([0.55, 0.20, TIP_Z]), 0.0, Q_NOMINAL), ik.solve(np.array([0.55, 0.17, TIP_Z]), 0.0,
                                                                                   Q_NOMINAL)
    assert res0.ok and res1.ok
    ok, qs, _ = ik.solve_chain(res0.q, cartesian_waypoints([0.55, 0.20, TIP_Z], 0.0, [0.55, 0.17, TIP_Z], 0.0))
    assert ok
    ref = reference_from_phases(res0.q, 0.0, [(np.vstack([res0.q, *qs]), None)], ik.v_max, 0.5)
    t = 0.5 * ref.end_time
    q = ref.value(t)
    p_stop = ik.fingertip_pose(q).translation()
    back = ctrl._retreat(ref, q, t, t + 0.03, pads=False, n_WC=n_WC)
    assert back.value(t + 0.02) == pytest.approx(q, abs=1e-9)  # it holds first
    p_end = ik.fingertip_pose(back.value(back.end_time)).translation()
    assert p_end - p_stop == pytest.approx([0.0, dy, 0.0], abs=1e-3)


def test_a_gentle_target_is_swept_into_at_its_share_of_the_tip_speed(scenario):
    ends = {}
    for scale in (1.0, 0.5):
        diagram, station, ctrl = _station_with_controller(scenario)   # tip_speed 0.2 m/s
        sim = Simulator(diagram)
        root = sim.get_mutable_context()
        diagram.GetInputPort("head_position").FixValue(root, scenario.head.pan_tilt(scenario.head.fixations[0]))
        tip = station.plant.GetFrameByName(M.FINGERTIP_FRAME, station.hand)
        p0 = tip.CalcPoseInWorld(station.plant.GetMyContextFromRoot(root)).translation()
        # 6 cm straight ahead of the pads (+x at q0), at the start's height: one sweep, no turn
        target = FingertipTarget((float(p0[0] + 0.06), float(p0[1]), float(p0[2])), 0.0, speed_scale=scale)
        diagram.GetInputPort("fingertip_target").FixValue(root, target)
        sim.Initialize()
        sim.AdvanceTo(0.02)
        ctx = ctrl.GetMyContextFromRoot(root)
        assert _is(ctrl, ctx, MotionStatus.MOVING)
        ref = ctrl.reference(ctx)
        ts = np.linspace(ref.t_start, ref.end_time, 801)
        qs = [ref.sample(t)[0] for t in ts]
        speeds = np.linalg.norm(np.diff([ctrl.ik.fingertip_pose(q).translation() for q in qs], axis=0), axis=1)
        ends[scale] = (ref.end_time - ref.t_start, float(speeds.max() / (ts[1] - ts[0])))
    # minimum jerk peaks at 1.875x its mean: 6 cm at a 0.2 m/s peak takes 0.5625 s, at 0.1 m/s twice that
    # (the reference also holds ~50 ms before the sweep either way)
    assert ends[0.5][0] - ends[1.0][0] == pytest.approx(0.5625, rel=0.03)
    assert 0.5625 < ends[1.0][0] < 0.5625 + 0.08
    assert ends[1.0][1] == pytest.approx(0.2, rel=0.05) and ends[0.5][1] == pytest.approx(0.1, rel=0.05)
