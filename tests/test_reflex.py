"""The reflex and collision sensing: contact anywhere on the arm or hand stops it.

The fingertip rests at (0.55, 0.20), pads facing +x; a light box stands beside
the finger on +y. The finger then moves along +y with its pads still facing
+x, so the rigid phalanx's side meets the box, which no pad can feel. The
external joint torques must stop the arm within 20 ms of the first contact,
push the box at most 5 mm, and report the move blocked.
"""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from scenex_drake.sim.params import fingertip_ik
from scenex_drake.sim.scenario import ObjectConfig, Scenario
from scenex_drake.sim.station import build_station, make_arm_plant
from scenex_drake.sim.touch import add_collision_sensing, add_touch
from scenex_drake.systems.fingertip_controller import FingertipController
from scenex_drake.systems.messages import FingertipTarget, MotionStatus

TIP_Z = 0.77


def _rig(mass: float, height: float = 0.06, approach_z=None, retreat_delay: float = 0.03):
    # the box starts out of the way; the test puts it in place once the finger is at rest
    box = ObjectConfig(name="box", shape="box", size=[0.06, 0.06, height], position=[0.75, -0.30], mass=mass)
    scenario = Scenario(objects=[box])
    builder = DiagramBuilder()
    station = build_station(scenario, arm_command="state_and_acceleration")
    builder.AddSystem(station.diagram)
    ctrl = builder.AddSystem(FingertipController(fingertip_ik(make_arm_plant(scenario), scenario),
                                                 tip_speed=0.15, approach_z=approach_z, retreat_delay=retreat_delay))
    builder.Connect(ctrl.GetOutputPort("iiwa_state_desired"), station.diagram.GetInputPort("iiwa_state_desired"))
    builder.Connect(ctrl.GetOutputPort("iiwa_acceleration_desired"),
                    station.diagram.GetInputPort("iiwa_acceleration_desired"))
    builder.Connect(station.diagram.GetOutputPort("iiwa_state"), ctrl.GetInputPort("iiwa_state"))
    _, pads = add_touch(builder, station, scenario.touch)
    builder.Connect(pads.GetOutputPort("haptic"), ctrl.GetInputPort("haptic"))
    torque, collision = add_collision_sensing(builder, station, scenario.touch)
    builder.Connect(collision.GetOutputPort("haptic"), ctrl.GetInputPort("collision"))
    builder.Connect(torque.GetOutputPort("torque_external"), ctrl.GetInputPort("torque_external"))
    builder.ExportInput(ctrl.GetInputPort("fingertip_target"), "fingertip_target")
    builder.ExportInput(station.diagram.GetInputPort("head_position"), "head_position")
    diagram = builder.Build()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    diagram.GetInputPort("head_position").FixValue(root, scenario.head.pan_tilt(scenario.head.fixations[0]))
    return diagram, station, ctrl, sim, root


def _box_contact_with_hand(station, root) -> bool:
    """Does the box touch anything but the table (the test's ground truth, not the robot's)?"""
    cr = station.diagram.GetOutputPort("contact_results").Eval(station.diagram.GetMyContextFromRoot(root))
    inspector = station.scene_graph.model_inspector()
    for k in range(cr.num_hydroelastic_contacts()):
        s = cr.hydroelastic_contact_info(k).contact_surface()
        names = {inspector.GetName(s.id_M()), inspector.GetName(s.id_N())}
        if any("box" in n for n in names) and not any("table" in n for n in names):
            return True
    for k in range(cr.num_point_pair_contacts()):
        info = cr.point_pair_contact_info(k)
        names = {station.plant.get_body(info.bodyA_index()).name(), station.plant.get_body(info.bodyB_index()).name()}
        if any("box" in n for n in names) and not any("table" in n for n in names):
            return True
    return False


def _tip(ctrl, station, plant_ctx):
    """The measured fingertip position (W, m)."""
    return ctrl.ik.fingertip_pose(station.plant.GetPositions(plant_ctx, station.iiwa)).translation()


def _resting_beside_box(mass: float, p_box, height: float = 0.06, approach_z=None, retreat_delay: float = 0.03):
    """The rig with the fingertip at rest at (0.55, 0.20), pads facing +x, and the box then
    put at ``p_box`` (its centre, W) and settled on the table.

    Returns (diagram, station, ctrl, sim, root, plant_ctx, status, box); ``status()`` is the
    controller's current MotionStatus."""
    diagram, station, ctrl, sim, root = _rig(mass=mass, height=height, approach_z=approach_z,
                                             retreat_delay=retreat_delay)
    ctx = ctrl.GetMyContextFromRoot(root)
    plant_ctx = station.plant.GetMyContextFromRoot(root)

    def status():
        return ctrl.GetOutputPort("status").Eval(ctx).status

    diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget((0.55, 0.20, TIP_Z), 0.0))
    sim.Initialize()
    sim.AdvanceTo(0.02)
    # the arm waits for both detectors' calibration, then moves to the start: wait until it is there
    while status() != MotionStatus.AT_TARGET and root.get_time() < 8.0:
        sim.AdvanceTo(root.get_time() + 0.05)
    assert status() == MotionStatus.AT_TARGET
    box = station.object_body("box")
    station.plant.SetFreeBodyPose(plant_ctx, box, RigidTransform(p_box))
    station.plant.SetFreeBodySpatialVelocity(plant_ctx, box, SpatialVelocity(np.zeros(6)))
    sim.AdvanceTo(root.get_time() + 0.2)  # settled on the table
    return diagram, station, ctrl, sim, root, plant_ctx, status, box


@pytest.mark.slow
def test_a_side_hit_on_the_phalanx_stops_the_arm_within_20_ms():
    # the phalanx is 30 mm wide across the pads: its side is 15 mm from the fingertip's
    # axis; the box's near face 12 mm beyond that
    diagram, station, ctrl, sim, root, plant_ctx, status, box = _resting_beside_box(
        0.3, [0.55, 0.20 + 0.015 + 0.012 + 0.03, 0.75 + 0.03])
    ctx = ctrl.GetMyContextFromRoot(root)
    assert not _box_contact_with_hand(station, root) and status() == MotionStatus.AT_TARGET
    p_box0 = station.object_body("box").EvalPoseInWorld(plant_ctx).translation().copy()
    # sideways along +y, pads still facing +x: the phalanx's side leads
    diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget((0.55, 0.26, TIP_Z), 0.0))
    t_contact = None
    t_give_up = root.get_time() + 2.0
    while root.get_time() < t_give_up and status() not in (MotionStatus.STOPPED, MotionStatus.BLOCKED,
                                                            MotionStatus.TORQUE_CONTACT):
        sim.AdvanceTo(root.get_time() + 0.001)
        if t_contact is None and _box_contact_with_hand(station, root):
            t_contact = root.get_time()
    t_stop = root.get_time()
    assert t_contact is not None, f"the finger never met the box ({status()} at {t_stop:.3f} s)"
    assert t_stop - t_contact <= 0.020 + 1e-9, f"stopped {1e3 * (t_stop - t_contact):.0f} ms after the contact"
    def tip_y():
        return _tip(ctrl, station, plant_ctx)[1]

    y_stop = tip_y()
    sim.AdvanceTo(root.get_time() + 0.02)
    # it holds first (retreat_delay, 30 ms): the pads, slower to confirm than the torques, may feel it
    assert abs(tip_y() - y_stop) < 0.0015, (y_stop, tip_y())
    sim.AdvanceTo(root.get_time() + 0.28)
    y_after = tip_y()
    # it backed off the way it came (-y) instead of pressing on
    assert y_stop - y_after == pytest.approx(0.008, abs=0.003), (y_stop, y_after)
    assert not _box_contact_with_hand(station, root)
    report = ctrl.GetOutputPort("status").Eval(ctx)
    # no pad felt it; the joint torques place it beside the finger, on the box's side (+y), not ahead
    assert report.status == MotionStatus.TORQUE_CONTACT, report.reason
    assert report.p_WC[1] > 0.20 + 0.015 and abs(report.p_WC[0] - 0.55) < 0.01
    assert report.n_WC[1] > 0.9  # the direction from the fingertip to the box: +y
    moved = np.linalg.norm((station.object_body("box").EvalPoseInWorld(plant_ctx).translation() - p_box0)[:2])
    assert moved <= 0.005, f"the box was pushed {1e3 * moved:.1f} mm"


@pytest.mark.slow
def test_with_no_hold_the_side_hit_backs_off_without_waiting():
    # retreat_delay 0: the back-off is planned at the stop itself, the way the finger came (-y)
    diagram, station, ctrl, sim, root, plant_ctx, status, box = _resting_beside_box(
        0.3, [0.55, 0.20 + 0.015 + 0.012 + 0.03, 0.75 + 0.03], retreat_delay=0.0)
    diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget((0.55, 0.26, TIP_Z), 0.0))
    t_give_up = root.get_time() + 2.0
    while root.get_time() < t_give_up and status() != MotionStatus.STOPPED:
        sim.AdvanceTo(root.get_time() + 0.001)
    assert status() == MotionStatus.STOPPED
    y_stop = _tip(ctrl, station, plant_ctx)[1]
    sim.AdvanceTo(root.get_time() + 0.03)
    # already on its way back where the default would still hold (< 1.5 mm)
    back = y_stop - _tip(ctrl, station, plant_ctx)[1]
    print(f"backed {1e3 * back:.2f} mm 30 ms after the stop")
    assert back > 0.002
    sim.AdvanceTo(root.get_time() + 0.27)
    assert y_stop - _tip(ctrl, station, plant_ctx)[1] == pytest.approx(0.008, abs=0.003)
    assert not _box_contact_with_hand(station, root)


@pytest.mark.slow
def test_after_a_pad_contact_the_finger_leaves_the_object_before_it_turns_around():
    # pads facing +x onto the box's near face; then the planner's next target is behind,
    # facing -x: a half turn. Made in place at the contact, it swings the finger's corners
    # (about 19 mm from the tip's axis) through the box.
    # the box's near face 20 mm ahead of the tip's axis (the pad face is about 12 mm ahead of it)
    diagram, station, ctrl, sim, root, plant_ctx, status, box = _resting_beside_box(
        0.2, [0.55 + 0.020 + 0.03, 0.20, 0.75 + 0.03])

    p_box0 = box.EvalPoseInWorld(plant_ctx).translation().copy()
    diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget((0.58, 0.20, TIP_Z), 0.0))
    t_give_up = root.get_time() + 2.0
    while root.get_time() < t_give_up and status() != MotionStatus.STOPPED:
        sim.AdvanceTo(root.get_time() + 0.005)
    assert status() == MotionStatus.STOPPED, status()
    x_stop = _tip(ctrl, station, plant_ctx)[0]
    # the planner's answer 10 ms later: back to the cell it came from, travelling -x
    sim.AdvanceTo(root.get_time() + 0.01)
    diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget((0.52, 0.20, TIP_Z), np.pi))
    xs, yaws = [], []
    while root.get_time() < t_give_up + 4.0 and status() != MotionStatus.AT_TARGET:
        sim.AdvanceTo(root.get_time() + 0.01)
        q = station.plant.GetPositions(plant_ctx, station.iiwa)
        xs.append(_tip(ctrl, station, plant_ctx)[0])
        yaws.append(ctrl.ik.pad_yaw(q))
    assert status() == MotionStatus.AT_TARGET, status()
    # the hand had left by 15 mm before its yaw moved 10 degrees
    k = next(i for i, y in enumerate(yaws) if abs(y) > np.radians(10))
    assert x_stop - xs[k] >= 0.013, (x_stop, xs[k])
    moved = np.linalg.norm((box.EvalPoseInWorld(plant_ctx).translation() - p_box0)[:2])
    assert moved <= 0.003, f"the box was pushed {1e3 * moved:.1f} mm"


@pytest.mark.slow
def test_a_turn_back_at_the_start_cell_keeps_the_corners_off_the_object_it_touched():
    # the box's near face 17 mm ahead of the tip's axis: the pads meet it after a few mm.
    # Back at the start (yaw kept, nothing touching), a half turn there would swing the
    # finger's corners (about 19 mm from the axis) into the box: the controller remembers
    # where the contact was and first slides away from it.
    diagram, station, ctrl, sim, root, plant_ctx, status, box = _resting_beside_box(
        0.2, [0.55 + 0.017 + 0.03, 0.20, 0.75 + 0.03])

    def go(target, until, seconds):
        diagram.GetInputPort("fingertip_target").FixValue(root, target)
        seen = []
        t_give_up = root.get_time() + seconds
        sim.AdvanceTo(root.get_time() + 0.01)  # the controller's status is about the new target
        while root.get_time() < t_give_up and status() != until:
            sim.AdvanceTo(root.get_time() + 0.005)
            q = station.plant.GetPositions(plant_ctx, station.iiwa)
            seen.append((status(), _tip(ctrl, station, plant_ctx).copy(), ctrl.ik.pad_yaw(q),
                         _box_contact_with_hand(station, root)))
        assert status() == until, status()
        return seen

    go(FingertipTarget((0.58, 0.20, TIP_Z), 0.0), MotionStatus.STOPPED, 2.0)
    sim.AdvanceTo(root.get_time() + 0.3)  # backed off, the pads free
    go(FingertipTarget((0.55, 0.20, TIP_Z), 0.0), MotionStatus.AT_TARGET, 3.0)
    sim.AdvanceTo(root.get_time() + 0.1)
    assert not _box_contact_with_hand(station, root)
    p_box0 = box.EvalPoseInWorld(plant_ctx).translation().copy()
    seen = go(FingertipTarget((0.52, 0.20, TIP_Z), np.pi), MotionStatus.AT_TARGET, 5.0)
    # no stop on the way, nothing touched the box, and the turn began >= 28 mm from the contact
    assert all(s in (MotionStatus.MOVING, MotionStatus.AT_TARGET) for s, *_ in seen)
    assert not any(touching for *_, touching in seen)
    k = next((i for i, (_, _, yaw, _) in enumerate(seen) if abs(yaw) > np.radians(10)), None)
    assert k is not None, "the hand never turned"
    assert seen[k][1][0] <= 0.55 + 0.017 - 0.028, seen[k][1]
    moved = np.linalg.norm((box.EvalPoseInWorld(plant_ctx).translation() - p_box0)[:2])
    assert moved <= 0.001, f"the box was pushed {1e3 * moved:.1f} mm"


@pytest.mark.slow
def test_a_corner_that_meets_an_object_in_a_turn_backs_away_from_it():
    # nothing touched yet, so nothing is remembered: the half turn is made in place and a
    # corner meets the box 17 mm ahead of the tip's axis. The joint torques stop it and place
    # the contact; the finger then backs away from that point instead of holding against it.
    diagram, station, ctrl, sim, root, plant_ctx, status, box = _resting_beside_box(
        0.2, [0.55 + 0.017 + 0.03, 0.20, 0.75 + 0.03])
    p_box0 = box.EvalPoseInWorld(plant_ctx).translation().copy()
    diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget((0.52, 0.20, TIP_Z), np.pi))
    sim.AdvanceTo(root.get_time() + 0.01)
    t_give_up = root.get_time() + 5.0
    touched = False
    while root.get_time() < t_give_up and status() not in (MotionStatus.STOPPED, MotionStatus.BLOCKED,
                                                            MotionStatus.TORQUE_CONTACT):
        sim.AdvanceTo(root.get_time() + 0.005)
        touched = touched or _box_contact_with_hand(station, root)
    assert touched and status() == MotionStatus.STOPPED, status()

    p_stop = _tip(ctrl, station, plant_ctx)
    sim.AdvanceTo(root.get_time() + 0.3)
    report = ctrl.GetOutputPort("status").Eval(ctrl.GetMyContextFromRoot(root))
    assert report.status == MotionStatus.TORQUE_CONTACT, report.reason
    assert report.n_WC[0] > 0.5  # placed ahead of the finger, where the box is
    # backed off 8 mm straight away from that point, and no longer touches the box
    back = p_stop - _tip(ctrl, station, plant_ctx)
    assert float(np.dot(back, report.n_WC)) == pytest.approx(0.008, abs=0.002), back
    assert not _box_contact_with_hand(station, root)
    moved = np.linalg.norm((box.EvalPoseInWorld(plant_ctx).translation() - p_box0)[:2])
    assert moved <= 0.002, f"the box was pushed {1e3 * moved:.1f} mm"


@pytest.mark.slow
def test_a_descent_stopped_on_an_unseen_top_is_not_made_again_beside_it():
    """Seed 16's knocked object: a move from above into a cell beside a hidden 12 cm box met
    its top; the next target, 1 cm on, was straight below the stopped finger, and the move went
    on down onto the box. Now the stop is a felt obstacle: no plan comes down within 35 mm of it
    (IK_FAILED, "felt: ..."), the box stays put, and a target away from it is still reached."""
    height, approach = 0.12, 0.75 + 0.20
    diagram, station, ctrl, sim, root, plant_ctx, status, box = _resting_beside_box(
        0.2, [0.655, 0.20, 0.75 + height / 2], height=height, approach_z=approach)
    ctx = ctrl.GetMyContextFromRoot(root)
    p_box0 = box.EvalPoseInWorld(plant_ctx).translation().copy()

    def run_until(done, seconds):
        t_end, low = root.get_time() + seconds, np.inf
        while root.get_time() < t_end and not done():
            sim.AdvanceTo(root.get_time() + 0.005)
            low = min(low, _tip(ctrl, station, plant_ctx)[2])
        return low

    # from above into (0.62, 0.20): the pad face, 12 mm ahead of the tip, comes down on the box
    diagram.GetInputPort("fingertip_target").FixValue(
        root, FingertipTarget((0.62, 0.20, TIP_Z), 0.0, approach=True))
    run_until(lambda: status() in (MotionStatus.TORQUE_CONTACT, MotionStatus.BLOCKED), 8.0)
    assert status() in (MotionStatus.TORQUE_CONTACT, MotionStatus.BLOCKED), status()
    z_stop = _tip(ctrl, station, plant_ctx)[2]
    assert z_stop > 0.75 + height - 0.01, f"the descent was not stopped on the top: tip at {z_stop:.3f} m"
    # the planner's next cell, 1 cm on: right below the stopped finger
    diagram.GetInputPort("fingertip_target").FixValue(
        root, FingertipTarget((0.62, 0.19, TIP_Z), 0.0, approach=True))
    low = run_until(lambda: status() != MotionStatus.MOVING and ctrl.GetOutputPort("status").Eval(ctx).about(
        FingertipTarget((0.62, 0.19, TIP_Z), 0.0, approach=True)), 3.0)
    report = ctrl.GetOutputPort("status").Eval(ctx)
    assert report.status == MotionStatus.IK_FAILED and report.reason.startswith("felt: "), report.reason
    assert low > z_stop - 0.01, f"the finger went on down to {low:.3f} m (stopped at {z_stop:.3f} m)"
    # a cell 6 cm off the box is still reached, even as a sweep target (not marked approach):
    # up beside the felt point, the way straight down is refused, so it goes over
    far = FingertipTarget((0.55, 0.10, TIP_Z), 0.0)
    diagram.GetInputPort("fingertip_target").FixValue(root, far)
    run_until(lambda: status() == MotionStatus.AT_TARGET, 8.0)
    assert status() == MotionStatus.AT_TARGET, ctrl.GetOutputPort("status").Eval(ctx).reason
    moved = np.linalg.norm((box.EvalPoseInWorld(plant_ctx).translation() - p_box0)[:2])
    assert moved <= 0.005, f"the box was pushed {1e3 * moved:.1f} mm"


def test_a_contact_on_when_the_move_was_planned_is_not_new_until_it_lets_go():
    from scenex_drake.planning.reflex import began_since, new_to_move, rebased

    planned = (0, True, 0, False)             # planned during the hold: the pads still live, not latched
    assert not new_to_move(planned, (1, True, 0, False))   # the same contact's count latched a tick late
    assert began_since(planned, (1, True, 0, False))       # (the stop's own test still sees it)
    assert rebased(planned, (1, True, 0, False)) == planned  # still on: nothing re-based
    free = rebased(planned, (1, False, 0, False))
    assert free == (1, False, 0, False)
    assert new_to_move(free, (1, True, 0, False)) and new_to_move(free, (2, False, 0, False))
    # a sensor that was free at planning stops the move at once, the other's state aside
    assert new_to_move((3, True, 0, False), (3, True, 0, True))
    assert not new_to_move((3, False, 2, False), (3, False, 2, False))
