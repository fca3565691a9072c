"""FingertipIkController: pure timing/orientation logic, global IK on the arm +
hand plant, and the LeafSystem driving a simulated arm to a table target."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlant
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from scenex_drake.sim import models as M
from scenex_drake.systems.ik_controller import (FingertipIk, FingertipIkController, finger_down_rotation,
                                                interpolate, min_jerk, move_duration, pointing_error,
                                                solve_fingertip_ik, within_reach, wrap_angle,
                                                yaw_from_direction)

# arm base mounted level with the table top (world z = 0); fingertip 3 cm over it.
# With this mount every yaw is reachable from 0.45 to 0.75 m from the base.
TABLE_Z = 0.0
TIP_Z = TABLE_Z + 0.03
Q_NOMINAL = np.array([0.0, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0])


# ------------------------------------------------------------------ pure logic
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


def test_move_duration_respects_velocity_limits():
    v_max = np.array([1.0, 2.0])
    # joint 0: 0.4 rad at 0.5 rad/s mean -> 0.8 s; quintic peak 1.875x -> 1.5 s
    assert move_duration([0, 0], [0.4, 0.4], v_max, 0.5) == pytest.approx(1.5)
    assert move_duration([0, 0], [0, 0], v_max, 0.5, min_duration=0.05) == 0.05
    assert min_jerk(np.array([-1.0, 0.0, 0.5, 1.0, 2.0])).tolist() == pytest.approx([0, 0, 0.5, 1, 1])
    T = move_duration([0, 0], [0.4, -1.0], v_max, 0.5)
    ts = np.linspace(0, T, 2001)
    q = np.array([interpolate([0, 0], [0.4, -1.0], 0.0, T, t) for t in ts])
    v = np.abs(np.diff(q, axis=0)) / np.diff(ts)[:, None]
    assert np.all(v.max(axis=0) <= 0.5 * v_max * 1.001)
    assert q[-1] == pytest.approx([0.4, -1.0])


# ----------------------------------------------------------------- plant rigs
def _add_arm_and_hand(plant):
    parser = M.make_parser(plant)
    arm = parser.AddModelsFromUrl(M.IIWA_URL)[0]
    hand = parser.AddModelsFromUrl(M.HAND_URL)[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(M.IIWA_BASE_FRAME, arm))
    plant.WeldFrames(plant.GetFrameByName(M.FLANGE_FRAME, arm), plant.GetFrameByName(M.PALM_FRAME, hand))
    return arm, hand


def _make_ik(plant, arm, hand):
    joints = [plant.GetJointByName(n, arm) for n in M.IIWA_JOINTS]
    return FingertipIk(plant, plant.GetFrameByName(M.FINGERTIP_FRAME, hand), joints, q_nominal=Q_NOMINAL,
                       base_frame=plant.GetFrameByName(M.IIWA_BASE_FRAME, arm))


@pytest.fixture(scope="module")
def ik():
    plant = MultibodyPlant(0.0)
    arm, hand = _add_arm_and_hand(plant)
    plant.Finalize()
    return _make_ik(plant, arm, hand)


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
    ok, q, err, reason = solve_fingertip_ik(ik, [0.05, 0.0, 0.2], 0.0, Q_NOMINAL)
    assert not ok and "no solution" in reason
    ok, _, _, reason = solve_fingertip_ik(ik, [np.nan, 0.0, TIP_Z], 0.0, Q_NOMINAL)
    assert not ok and "finite" in reason


# ------------------------------------------------------ the system, simulated
def _build_rig(period=0.01, kp=1000.0, kd=60.0):
    """Arm + hand on a 1 kHz plant (a stand-in for the station until its
    controller plant helper lands); the arm follows the controller through
    plant-side PD (gravity off, so PD alone tracks), the hand holds q = 0."""
    builder = DiagramBuilder()
    # no SceneGraph: no contact (the 1 g pads make SAP ill-conditioned in
    # self-contact); plant-side PD needs a SAP-family solver
    plant = builder.AddSystem(MultibodyPlant(1e-3))
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
    arm, hand = _add_arm_and_hand(plant)
    for i in range(plant.num_actuators()):  # the SDF's effort limits made the arm's actuators
        act = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        if act.model_instance() == arm:
            # stiffer gains (p=4000) made SAP diverge with the light hand links
            act.set_controller_gains(PdControllerGains(p=kp, d=kd))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    ik_plant = MultibodyPlant(0.0)
    ik_arm, ik_hand = _add_arm_and_hand(ik_plant)
    ik_plant.Finalize()
    ctrl = builder.AddSystem(FingertipIkController(_make_ik(ik_plant, ik_arm, ik_hand), period=period))
    n_hand = plant.num_actuated_dofs(hand)
    hand_desired = builder.AddSystem(ConstantVectorSource(np.zeros(2 * n_hand)))
    builder.Connect(hand_desired.get_output_port(), plant.get_desired_state_input_port(hand))
    mux = builder.AddSystem(Multiplexer([7, 7]))
    zero_v = builder.AddSystem(ConstantVectorSource(np.zeros(7)))
    builder.Connect(ctrl.GetOutputPort("iiwa_position"), mux.get_input_port(0))
    builder.Connect(zero_v.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), plant.get_desired_state_input_port(arm))
    builder.Connect(plant.get_state_output_port(arm), ctrl.GetInputPort("iiwa_state"))
    builder.ExportInput(ctrl.GetInputPort("p_WF_desired"), "p_WF_desired")
    builder.ExportInput(ctrl.GetInputPort("motion_yaw"), "motion_yaw")
    diagram = builder.Build()
    return diagram, plant, arm, hand, ctrl


def test_controller_moves_fingertip_to_target_and_flags_failures():
    diagram, plant, arm, hand, ctrl = _build_rig()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    plant_ctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(plant_ctx, arm, Q_NOMINAL)
    target = np.array([0.55, 0.2, TIP_Z])
    diagram.GetInputPort("p_WF_desired").FixValue(root, target)
    diagram.GetInputPort("motion_yaw").FixValue(root, [math.pi / 2])
    ctrl_ctx = ctrl.GetMyContextFromRoot(root)
    tip = plant.GetFrameByName(M.FINGERTIP_FRAME, hand)
    sim.Initialize()
    assert ctrl.GetOutputPort("at_target").Eval(ctrl_ctx)[0] == 0.0
    sim.AdvanceTo(3.0)
    X = tip.CalcPoseInWorld(plant_ctx)
    assert np.linalg.norm(X.translation() - target) < 5e-3
    assert math.degrees(pointing_error(X.rotation())) < 1.0
    assert ctrl.GetOutputPort("at_target").Eval(ctrl_ctx)[0] == 1.0
    assert ctrl.GetOutputPort("ik_failed").Eval(ctrl_ctx)[0] == 0.0
    q_cmd = ctrl.GetOutputPort("iiwa_position").Eval(ctrl_ctx)
    ik = ctrl._ik
    assert np.all(q_cmd >= ik.q_lower) and np.all(q_cmd <= ik.q_upper)

    # an unreachable target: flagged, no exception, the arm holds its pose
    diagram.GetInputPort("p_WF_desired").FixValue(root, [1.2, 0.0, TIP_Z])
    sim.AdvanceTo(3.2)
    assert ctrl.GetOutputPort("ik_failed").Eval(ctrl_ctx)[0] == 1.0
    assert ctrl.GetOutputPort("at_target").Eval(ctrl_ctx)[0] == 0.0
    assert "out of reach" in ctrl.last_reason
    assert np.linalg.norm(tip.CalcPoseInWorld(plant_ctx).translation() - target) < 5e-3

    # the next, reachable cell (4 cm on) clears the flag and is reached
    target2 = target + [0.04, 0.0, 0.0]
    diagram.GetInputPort("p_WF_desired").FixValue(root, target2)
    diagram.GetInputPort("motion_yaw").FixValue(root, [0.0])
    assert ctrl.GetOutputPort("ik_failed").Eval(ctrl_ctx)[0] == 0.0
    sim.AdvanceTo(6.5)  # a 90 deg yaw turn: joint 7 needs ~2.5 s at half its speed limit
    X = tip.CalcPoseInWorld(plant_ctx)
    assert np.linalg.norm(X.translation() - target2) < 5e-3
    pad = X.rotation().matrix()[:, 0]
    assert abs(math.degrees(math.atan2(pad[1], pad[0]))) < 1.0
    assert ctrl.GetOutputPort("at_target").Eval(ctrl_ctx)[0] == 1.0
