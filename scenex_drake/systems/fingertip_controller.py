"""FingertipController: moves the exploring fingertip to the planner's targets.

A thin LeafSystem over ``planning.fingertip_ik`` (IK and the three plans of a
move) and ``planning.trajectory`` (the joint reference): a new target is
planned once, when it arrives; the reference is sampled as desired state and
acceleration for the station's inverse-dynamics controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from scenex_drake.core.motion import cartesian_waypoints, wrap_angle
from scenex_drake.errors import ScenexError
from scenex_drake.planning import clearance
from scenex_drake.planning.clearance import FeltObstacles, column_points, with_stop
from scenex_drake.planning.fingertip_ik import AT_TARGET_DISTANCE, FingertipIk
from scenex_drake.planning.reflex import NO_CONTACT, began_since, contact_counts, new_to_move, rebased
from scenex_drake.planning.torque_contact import locate_from_torques
from scenex_drake.planning.trajectory import JointReference, reference_from_phases
from scenex_drake.systems.messages import (
    ControllerStatus,
    FingertipTarget,
    HapticReading,
    MotionStatus,
    Shared,
    abstract_port_model,
)

#: a move from above crosses at least this high (m) over the tallest column the head saw
APPROACH_CLEARANCE = 0.03

#: after a reflex stop the fingertip backs off this far (m) the way it came ...
RETREAT_DISTANCE = 0.008
#: ... the way being where the reference had the tip this long (s) before the stop
RETREAT_LOOKBACK = 0.02

#: a move that would turn the hand nearer than this (m, horizontal) to the last contact point
#: first slides straight away from that point to this distance: a turn in place swings the
#: finger's corners about 19 mm from the tip's axis, and a contact the joint torques placed
#: sits torque_contact.LOCATE_DISTANCE out, a few mm beyond the surface they felt
LEAVE_RADIUS = 0.03
#: turns smaller than this (rad) swing the corners less than 2 mm: no need to leave first
LEAVE_TURN = math.radians(5.0)
#: how far in front of the tip's axis (m) the pad face is: where a live pad contact is
PAD_REACH = 0.012


@dataclass(frozen=True)
class _State:
    """The controller's state: the target it planned for, what became of it,
    and the joint reference (in a Shared box: it is never changed in place)."""

    initialised: bool = False
    report: ControllerStatus = ControllerStatus()
    reference: Shared = Shared(None)
    contacts_at_plan: tuple = NO_CONTACT  # (pad count, pad live, arm count, arm live) when planned
    stopped_at: float = 0.0
    located: float = 0.0  # the horizontal tip force (N) of the torque sample that placed report.p_WC
    before_stop: Shared = Shared(None)  # the reference a reflex stop cut, until the back-off is planned
    touched: tuple = (math.nan, math.nan, math.nan)  # the last contact point (W, m) the sensors placed
    felt: tuple = ()  # ((x, y, z), ...): where reflex stops above the sweep height were (W, m)

    def __deepcopy__(self, memo):
        # never changed in place (a change is a new _State), so the copies Drake makes of
        # the abstract state at every unrestricted update (two per tick) can share it
        return self


class FingertipController(LeafSystem):
    """Drives the arm so that the fingertip reaches the commanded target.

    Input ports:
        fingertip_target: FingertipTarget, the fingertip position in world (m)
            and the direction of travel (rad about world +z) the pads face.
        iiwa_state: BasicVector(2 * n_arm): measured arm [q (rad), v (rad/s)].
        haptic: HapticReading of the pads (optional).
        collision: HapticReading of the arm's collision detector on the
            external joint torques (optional).
        torque_external: BasicVector(n_arm), the external joint torques (N m;
            optional), to tell where a contact the pads missed was.
        object_heights: BasicVector(N_fine) (only with ``height_grid``;
            optional): the head's height map of what stands on the table (m,
            GridProjection's). Every move is planned with the links clear of
            it (``ik.clearance``, planning.clearance), and the crossing
            height of a move from above stays over its tallest column.

    The arm does not move before every connected contact sensor is
    calibrated. The reflex: a contact that starts during a move (a new confirmed pad
    contact, or a new collision on the joint torques; one already on when the move was
    planned is not new until it lets go: ``planning.reflex``) stops the arm where it
    is at the next tick (``period``): STOPPED. A stop with no pad contact
    within ``grace`` s is located by the external torques: by the strongest
    sample of the stop and of its ``retreat_delay`` hold while the collision
    lasts (a light object can bounce off for one sample). When
    a force at the fingertip explains them (``tau = J^T f``), the obstacle is
    beside the fingertip, where the force came from (a contact on the
    finger's side or the pad's rim, outside the taxels): TORQUE_CONTACT;
    anything else (the arm, the hand) is BLOCKED. Every stop's report carries
    that location, which the planner uses to charge the right cell. A stop the
    pads felt backs off straight from the pad face; one they did not, placed by
    the torques behind the way the tip was going or met in a turn in place,
    backs off straight away from that point; any other, the way it came. The
    controller keeps the last contact point either sensor placed (the taxels'
    centroid, else the torques' location); a move that would turn the hand
    within ``LEAVE_RADIUS`` of it, or that starts with the pads on an object,
    first slides straight away from it to that distance, yaw kept. A stop above the
    sweep height is kept as a felt obstacle: no later move comes down on it.

    Output ports:
        iiwa_state_desired: BasicVector(2 * n_arm): reference [q (rad), v (rad/s)].
        iiwa_acceleration_desired: BasicVector(n_arm): reference acceleration (rad/s^2).
        iiwa_position: BasicVector(n_arm): the reference q alone (rad).
        status: ControllerStatus about the last target received: MOVING,
            AT_TARGET (the move is over and the measured tip is within
            ``tolerance``), IK_FAILED (no plan reaches it: out of reach or no
            IK solution, with the reason), or BLOCKED (the measured tip fell
            more than ``block_distance`` behind the reference, or is still
            more than ``tolerance`` from the target ``settle_time`` after the
            move: something the pads do not face is in the way; the arm then
            holds where it is, so as not to push it on).

    State: abstract (target, status, reason, reference), updated every
    ``period`` s. A move starts from the reference, or from the measured
    position when the two are apart (the arm was stopped or deflected).
    """

    def __init__(self, ik: FingertipIk, period: float = 0.005, speed_fraction: float = 0.5,
                 tolerance: float = 0.003, tip_speed: float = math.inf, lift_height: float = 0.15,
                 block_distance: float = 0.01, settle_time: float = 0.5, grace: float = 0.05,
                 transit_speed_fraction: float = 0.9, transit_tip_factor: float = 2.0,
                 approach_z: float | None = None, retreat_delay: float = 0.03, height_grid=None, transit_a_max=None):
        """
        Args:
            ik: the IK problem (plant, fingertip frame, limits).
            period: seconds between target checks.
            speed_fraction: share of each joint's velocity limit the sweep into
                a target (the haptic measurement) may use.
            tolerance: fingertip distance (m) under which the tip is at its target.
            tip_speed: peak fingertip speed (m/s) of that sweep, times the target's ``speed_scale``;
                inf = joint limits only.
            transit_speed_fraction: share of the joint velocity limits for the phases before the
                sweep (turns in place, lifts: nothing is measured there; they dominated the run time).
            transit_tip_factor: their peak fingertip speed, in multiples of ``tip_speed``.
            lift_height: how far the finger rises (m) to re-configure the wrist.
            block_distance: fingertip tracking error (m) that counts as blocked; 0 = never.
            settle_time: seconds after a move's end by which the tip must be
                within ``tolerance`` of the target, else it is blocked.
            grace: seconds a reflex stop waits for a pad contact before it
                counts as blocked.
            approach_z: world height (m) above every object at which a target
                marked ``approach`` is crossed to from above; None = slide
                to it at the sweep height like any other.
            retreat_delay: seconds a reflex stop holds before backing off, so that the pads (slower to confirm
                than the joint torques) get the frames they need to feel it; 0 = back off at once.
            height_grid: (fine GridSpec in the table frame, X_WT (4x4)) of the
                ``object_heights`` input, declared only then; needs
                ``ik.clearance``.
            transit_a_max: joint acceleration limits (rad/s^2) by which those phases cruise
                when faster (``core.motion.cruise_timing``), e.g. ``ik.a_limits``; None = minimum jerk.
        """
        super().__init__()
        if not 0 < speed_fraction <= 1:
            raise ScenexError(f"ik speed_fraction must be in (0, 1], got {speed_fraction}")
        if not period > 0:
            raise ScenexError(f"ik period must be > 0 s, got {period}")
        if not tip_speed > 0:
            raise ScenexError(f"ik tip_speed must be > 0 m/s, got {tip_speed}")
        if not (block_distance == 0 or block_distance > tolerance):
            raise ScenexError(f"ik block_distance must be 0 (off) or > tolerance = {tolerance} m, got {block_distance}")
        if not settle_time > 0:
            raise ScenexError(f"ik settle_time must be > 0 s, got {settle_time}")
        if not 0 < transit_speed_fraction <= 1:
            raise ScenexError(f"ik transit_speed_fraction must be in (0, 1], got {transit_speed_fraction}")
        if not transit_tip_factor >= 1:
            raise ScenexError(f"ik transit_tip_factor must be >= 1, got {transit_tip_factor}")
        if not 0 <= retreat_delay < grace:
            raise ScenexError(f"ik retreat_delay must be in [0, grace = {grace}) s, got {retreat_delay}")
        self.set_name("fingertip_controller")
        self.ik = ik
        self._speed, self._tol, self._tip_speed = float(speed_fraction), float(tolerance), float(tip_speed)
        self._lift, self._block, self._settle = float(lift_height), float(block_distance), float(settle_time)
        self._grace, self._retreat_delay = float(grace), float(retreat_delay)
        self._approach_z = None if approach_z is None else float(approach_z)
        self._transit = max(float(transit_speed_fraction), self._speed)
        self._transit_tip = float(transit_tip_factor) * self._tip_speed
        self.transit_a_max = None if transit_a_max is None else np.asarray(transit_a_max, dtype=float).copy()
        n = self._n = len(ik.arm_joints)
        self._target_in = self.DeclareAbstractInputPort("fingertip_target", abstract_port_model(FingertipTarget()))
        self._state_in = self.DeclareVectorInputPort("iiwa_state", 2 * n)
        self._haptic_in = self.DeclareAbstractInputPort("haptic", abstract_port_model(HapticReading()))
        self._collision_in = self.DeclareAbstractInputPort("collision", abstract_port_model(HapticReading()))
        self._tau_in = self.DeclareVectorInputPort("torque_external", n)
        self._heights_in, self._height_grid = None, height_grid
        if height_grid is not None:
            if ik.clearance is None:
                raise ScenexError("fingertip controller: height_grid needs an IK with a clearance check")
            self._heights_in = self.DeclareVectorInputPort("object_heights", height_grid[0].size)
        self._state = self.DeclareAbstractState(abstract_port_model(_State()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        deps = {self.abstract_state_ticket(self._state), self.time_ticket()}
        self.DeclareVectorOutputPort("iiwa_state_desired", 2 * n, self._calc_desired_state, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("iiwa_acceleration_desired", n, self._calc_acceleration,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("iiwa_position", n, self._calc_position, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("status", lambda: abstract_port_model(ControllerStatus()), self._calc_status,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._state)})

    # -- read-out
    def _x(self, context) -> _State:
        return context.get_abstract_state(self._state).get_value()

    def reference(self, context) -> JointReference:
        """The joint reference held in ``context``."""
        ref = self._x(context).reference.value
        if ref is None:  # before initialisation: hold the measured posture
            return JointReference.hold(np.asarray(self._state_in.Eval(context))[: self._n], 0.0)
        return ref

    def _set(self, state, x: _State):
        state.get_mutable_abstract_state(self._state).set_value(x)
        return EventStatus.Succeeded()

    # -- events
    def _initialise(self, context, state):
        q = np.asarray(self._state_in.Eval(context))[: self._n]
        return self._set(state, _State(True, ControllerStatus(), Shared(JointReference.hold(q, context.get_time()))))

    def _update(self, context, state):
        x = self._x(context)
        if not x.initialised:
            return self._initialise(context, state)
        target: FingertipTarget = self._target_in.Eval(context)
        readings = self._readings(context) if target.is_set() else ()
        if not readings or not all(h.calibrated for h in readings if h is not None):
            return EventStatus.DidNothing()  # no move before the contact sensing can stop it
        report = x.report
        same = report.about(target)
        if same and report.status in (MotionStatus.IK_FAILED, MotionStatus.BLOCKED, MotionStatus.TORQUE_CONTACT):
            return EventStatus.DidNothing()
        t = context.get_time()
        contacts = contact_counts(readings)
        q_raw = np.asarray(self._state_in.Eval(context))[: self._n]
        if same and report.status == MotionStatus.STOPPED:
            pads_felt = (contacts[0] > x.contacts_at_plan[0] or contacts[1]) and not target.approach
            if t - x.stopped_at < self._retreat_delay - 1e-9:
                if pads_felt or not contacts[3] or not self._tau_in.HasValue(context):
                    return EventStatus.DidNothing()
                # the strongest torque sample of the hold places it (one may catch a bounce)
                placed = locate_from_torques(self.ik, q_raw, tuple(self._tau_in.Eval(context)))
                if placed.force_h <= x.located:
                    return EventStatus.DidNothing()
                return self._set(state, replace(x, located=placed.force_h, report=replace(
                    report, p_WC=placed.p_WC, n_WC=placed.n_WC)))
            if x.before_stop.value is not None:  # the hold is over: back off, knowing what it felt
                return self._set(state, self._backed_off(x, t, contacts, target))
            if pads_felt:
                return EventStatus.DidNothing()  # the pads felt it: a haptic measurement, the planner's
            if t - x.stopped_at <= self._grace:
                return EventStatus.DidNothing()
            where = np.round(target.p_WF, 3).tolist()
            if all(math.isfinite(v) for v in report.p_WC):
                felt = ControllerStatus(MotionStatus.TORQUE_CONTACT, target,
                                        f"contact beside the taxels, placed by the joint torques at "
                                        f"{np.round(report.p_WC, 3).tolist()}, on the way to {where}", report.p_WC,
                                        report.n_WC)
            else:
                felt = ControllerStatus(MotionStatus.BLOCKED, target, "blocked: contact off the pads "
                                        f"(external joint torques), on the way to {where}")
            return self._set(state, replace(x, report=felt))
        at_plan = rebased(x.contacts_at_plan, contacts) if same else x.contacts_at_plan
        let_go = at_plan != x.contacts_at_plan
        if let_go:
            x = replace(x, contacts_at_plan=at_plan)
        if same and new_to_move(at_plan, contacts):
            # the reflex: stop where the arm is, now, and hold (retreat_delay) before backing off
            tau = tuple(self._tau_in.Eval(context)) if self._tau_in.HasValue(context) else ()
            placed = locate_from_torques(self.ik, q_raw, tau)
            x = replace(x, report=ControllerStatus(MotionStatus.STOPPED, target, "contact", placed.p_WC,
                                                   placed.n_WC), reference=Shared(JointReference.hold(q_raw, t)),
                        before_stop=x.reference, stopped_at=t, located=placed.force_h,
                        felt=self._felt_after_stop(x.felt, q_raw, placed.p_WC, target))
            return self._set(state, self._backed_off(x, t, contacts, target) if self._retreat_delay <= 0 else x)
        ref = x.reference.value
        q_cmd = ref.value(t)
        q_meas = np.clip(q_raw, self.ik.q_lower_ik, self.ik.q_upper_ik)
        p_meas = self.ik.fingertip_pose(q_meas).translation()
        lag = float(np.linalg.norm(p_meas - self.ik.fingertip_pose(q_cmd).translation()))
        if same:
            miss = float(np.linalg.norm(p_meas - np.asarray(target.p_WF)))
            # the move is over but the tip never got there: held off by something
            short = miss if t > ref.end_time + self._settle else 0.0
            if self._block > 0 and (lag > self._block or short > self._tol):
                reason = (f"blocked: the fingertip is {max(lag, short) * 1e3:.0f} mm from where it is "
                          f"commanded, on the way to {np.round(target.p_WF, 3).tolist()}")
                return self._set(state, replace(x, report=ControllerStatus(MotionStatus.BLOCKED, target, reason),
                                                reference=Shared(JointReference.hold(q_meas, t)),
                                                felt=self._felt_after_stop(x.felt, q_meas, (math.nan,) * 3, target)))
            status = MotionStatus.AT_TARGET if (t >= ref.end_time and miss <= self._tol) else MotionStatus.MOVING
            if status == report.status:  # (keeping the counts of a contact that let go)
                return self._set(state, x) if let_go else EventStatus.DidNothing()
            return self._set(state, replace(x, report=ControllerStatus(status, target)))
        # a stopped or deflected arm starts its next move from where it is
        q_now = q_meas if lag > self._tol else q_cmd
        try:
            touched = self._touched(context, x, contacts, q_meas)
        except Exception:  # nothing may escape into the simulator; keep the point already known
            touched = x.touched
        approach_z = self._approach_z
        if self._heights_in is not None and self._heights_in.HasValue(context):
            approach_z = self._obstacles(np.asarray(self._heights_in.Eval(context)), approach_z)
        felt = FeltObstacles(np.asarray(x.felt, dtype=float).reshape(-1, 3), clearance.FELT_RADIUS, APPROACH_CLEARANCE,
                             float(target.p_WF[2]) + 0.5 * clearance.FELT_MIN_RISE) if x.felt else None
        self.ik.set_felt(felt)
        from_above = target.approach
        if felt is not None and approach_z is not None:
            # cross over what was felt; from up beside it every move goes over (not down where it is)
            approach_z = max(approach_z, float(felt.points[:, 2].max()) + APPROACH_CLEARANCE)
            from_above = from_above or felt.over(p_meas)
        try:
            def plan(q_from):
                return self.ik.plan_move(q_from, np.asarray(target.p_WF), target.yaw, self._lift,
                                         approach_z=approach_z if from_above else None)

            # near the last contact, leave it before anything turns the hand (a move from
            # above rises first anyway)
            lead = [] if from_above else self._leave(q_now, touched, target, contacts[1])
            ok = False
            if lead:
                ok, phases, reason = plan(lead[-1][0][-1])
                phases = lead + phases  # no phases: the back-off ended at the target
            if not ok:  # no lead, or no move goes on from its end
                ok, phases, reason = plan(q_now)
        except Exception as exc:  # nothing may escape into the simulator
            ok, phases, reason = False, [], f"IK planning error: {exc}"
        if ok and not phases:  # already there
            new_ref = JointReference.hold(q_now, t)
            report = ControllerStatus(MotionStatus.MOVING, target)
        elif ok:
            new_ref = reference_from_phases(q_now, t, phases, self.ik.v_max, self._speed, self._tip_speed
                                            * target.speed_scale, self._transit, self._transit_tip, self.transit_a_max)
            report = ControllerStatus(MotionStatus.MOVING, target)
        else:  # hold still where we are; the planner moves on
            new_ref = JointReference.hold(q_now, t)
            report = ControllerStatus(MotionStatus.IK_FAILED, target, reason)
        return self._set(state, _State(True, report, Shared(new_ref), contacts, touched=touched, felt=x.felt))

    def _felt_after_stop(self, felt: tuple, q, p_WC, target: FingertipTarget) -> tuple:
        """``felt`` with the stop with the arm at ``q`` (planning.clearance.with_stop)."""
        p_tip = self.ik.fingertip_pose(np.clip(q, self.ik.q_lower_ik, self.ik.q_upper_ik)).translation()
        return with_stop(felt, p_tip, p_WC, float(target.p_WF[2]))

    def _backed_off(self, x: _State, t: float, contacts: tuple, target: FingertipTarget) -> _State:
        """``x`` after a stop's hold: backing off from ``t`` on (``_retreat``; from the pad face
        if the pads felt it by now), the felt obstacles with where the hold placed the contact."""
        pads = began_since(x.contacts_at_plan[:2] + (0, False), contacts[:2] + (0, False))
        q_stop = x.reference.value.q_start
        back = self._retreat(x.before_stop.value, q_stop, x.stopped_at, t, pads, x.report.n_WC)
        return replace(x, before_stop=Shared(None), reference=Shared(back),
                       felt=self._felt_after_stop(x.felt, q_stop, x.report.p_WC, target))

    def _obstacles(self, heights: np.ndarray, approach_z: float | None) -> float | None:
        """Hands the height map to the IK's clearance check (rebuilt only when it changed); the
        crossing height of a move from above, raised over the tallest column seen."""
        spec, X_WT = self._height_grid
        h = heights.reshape(spec.shape)
        self.ik.clearance.set_points(column_points(h, spec.origin, spec.resolution, X_WT), key=h.tobytes())
        if approach_z is None or not h.size:
            return approach_z
        top = float(np.asarray(X_WT)[2, 3]) + float(h.max())
        return max(approach_z, top + APPROACH_CLEARANCE)

    def _pad_normal(self, q) -> np.ndarray:
        """The horizontal direction the pads face at ``q`` (unit, world)."""
        yaw = self.ik.pad_yaw(q)
        return np.array([math.cos(yaw), math.sin(yaw), 0.0])

    def _touched(self, context, x: _State, contacts: tuple, q) -> tuple:
        """The last contact point (W, m), at a new plan with the arm at ``q``: in front of the
        pad face while the pads feel something; else the pads' latest, when they confirmed one
        since the last plan; else where the last move's reflex stop was placed; else where the
        joint torques place a collision that began since the last plan or goes on now (a stop
        by lag or settle: the arm rests against it); else the one kept."""
        if contacts[1]:
            q = np.clip(np.asarray(q, dtype=float), self.ik.q_lower_ik, self.ik.q_upper_ik)
            return tuple(float(v) for v in self.ik.fingertip_pose(q).translation() + PAD_REACH * self._pad_normal(q))
        if self._haptic_in.HasValue(context) and contacts[0] > x.contacts_at_plan[0]:
            p = self._haptic_in.Eval(context).last_touch.p_WC
            if all(math.isfinite(v) for v in p):
                return tuple(p)
        if x.report.status in (MotionStatus.STOPPED, MotionStatus.TORQUE_CONTACT) and all(
                math.isfinite(v) for v in x.report.p_WC):
            return tuple(x.report.p_WC)
        if (contacts[2] > x.contacts_at_plan[2] or contacts[3]) and self._tau_in.HasValue(context):
            placed = locate_from_torques(self.ik, q, tuple(self._tau_in.Eval(context)))
            if placed.placed():
                return placed.p_WC
        return x.touched

    def _leave(self, q_now, p_WC, target: FingertipTarget, pads_on: bool) -> list:
        """The phase sliding the tip straight away from the contact point ``p_WC`` until it is
        ``LEAVE_RADIUS`` from it, yaw kept, in 1 cm steps, as [(qs, tips)]. [] when the tip is
        at ``target`` already (no move), or, with the pads free (``pads_on`` False), when the
        tip is that far already or the move turns the hand less than ``LEAVE_TURN``; [] too
        when the IK or the clearance check has no such slide."""
        if not all(math.isfinite(v) for v in p_WC):
            return []
        q = np.clip(np.asarray(q_now, dtype=float), self.ik.q_lower_ik, self.ik.q_upper_ik)
        p_now = self.ik.fingertip_pose(q).translation()
        if float(np.linalg.norm(np.asarray(target.p_WF) - p_now)) <= AT_TARGET_DISTANCE:
            return []
        yaw_now = self.ik.pad_yaw(q)
        away = p_now - np.asarray(p_WC, dtype=float)
        away[2] = 0.0
        d = float(np.linalg.norm(away))
        if not pads_on and (d >= LEAVE_RADIUS - 0.002 or abs(wrap_angle(target.yaw - yaw_now)) < LEAVE_TURN):
            return []
        away = away / d if d > 1e-3 else -self._pad_normal(q)
        poses = cartesian_waypoints(p_now, yaw_now, p_now + max(LEAVE_RADIUS - d, 0.0) * away, yaw_now)
        ok, qs, _ = self.ik.solve_chain(q, poses)
        lead = [(np.vstack([q, *qs]), np.vstack([p_now, *[p for p, _ in poses]]))] if ok else []
        return lead if lead and not self.ik.collision(lead) else []

    def _retreat(self, ref: JointReference, q_raw, t: float, t_back: float, pads: bool = False,
                 n_WC=(math.nan,) * 3) -> JointReference:
        """The reference after a reflex stop at ``q_raw`` at time ``t``: hold until
        ``t_back``, then back ``RETREAT_DISTANCE``, at the transit speeds: straight back
        from the pad face when the pads felt it (``pads``: the object is in front of
        them, whichever way the tip was going, e.g. while it turned or left the last
        contact), else against the direction the fingertip was commanded along (the way
        it came, which was free). Holding where it stopped would keep the arm pressing
        on the object, harder as the arm controller's integral term winds up, and a
        light object slides away. On a way mostly down or up, always the way it came. Not pads,
        and the joint torques placed the contact (``n_WC``, the direction from the fingertip to
        it) behind the way the tip was going, or the hand was turning in place: straight away
        from it. Turning in place with no such place, or no IK for the point: hold."""
        q_now = np.clip(np.asarray(q_raw, dtype=float), self.ik.q_lower_ik, self.ik.q_upper_ik)
        if ref is None:
            return JointReference.hold(q_raw, t)
        p_now = self.ik.fingertip_pose(q_now).translation()
        p_a = self.ik.fingertip_pose(np.clip(ref.value(t - RETREAT_LOOKBACK), self.ik.q_lower_ik,
                                             self.ik.q_upper_ik)).translation()
        p_b = self.ik.fingertip_pose(np.clip(ref.value(t), self.ik.q_lower_ik, self.ik.q_upper_ik)).translation()
        away = p_b - p_a
        level, moving = abs(away[2]) <= np.linalg.norm(away[:2]), np.linalg.norm(away) >= 1e-4
        if pads and level:
            away = self._pad_normal(q_now)  # level or turning: from the pad face (a way down or up: back up)
        elif all(math.isfinite(v) for v in n_WC) and (
                (level and float(np.dot(away[:2], n_WC[:2])) < 0.0) if moving else self._turning(ref, t)):
            # the torques place it behind the way the tip was going (something that followed the
            # finger as it left, e.g. a tall object rocking back), or a corner met it in a turn:
            # away from it, not the way it came
            away = np.asarray(n_WC, dtype=float)
        elif not moving:
            return JointReference.hold(q_raw, t)
        p_back = p_now - RETREAT_DISTANCE * away / np.linalg.norm(away)
        ok, qs, _ = self.ik.solve_chain(q_now, [(p_back, self.ik.pad_yaw(q_now))])
        if not ok:
            return JointReference.hold(q_raw, t)
        return reference_from_phases(q_raw, t_back, [(np.vstack([q_raw, qs[-1]]), np.vstack([p_now, p_back]))],
                                     self.ik.v_max, self._transit, self._transit_tip)

    def _turning(self, ref: JointReference, t: float) -> bool:
        """Was the reference turning the hand over the last ``RETREAT_LOOKBACK`` s (more than 0.2 deg)?"""
        yaws = [self.ik.pad_yaw(np.clip(ref.value(tt), self.ik.q_lower_ik, self.ik.q_upper_ik))
                for tt in (t - RETREAT_LOOKBACK, t)]
        return abs(wrap_angle(yaws[1] - yaws[0])) > math.radians(0.2)

    def _readings(self, context) -> tuple:
        """The HapticReadings of the pads and of the joint torques; None where not connected."""
        return tuple(p.Eval(context) if p.HasValue(context) else None for p in (self._haptic_in, self._collision_in))

    # -- outputs (evaluated several times per plant step: one sample serves them all)
    def _calc_desired_state(self, context, output):
        q, v, _ = self.reference(context).sample(context.get_time())
        out = output.get_mutable_value()
        out[: self._n] = q
        out[self._n:] = v

    def _calc_acceleration(self, context, output):
        output.SetFromVector(self.reference(context).sample(context.get_time())[2])

    def _calc_position(self, context, output):
        output.SetFromVector(self.reference(context).sample(context.get_time())[0])

    def _calc_status(self, context, output):
        output.set_value(self._x(context).report)
