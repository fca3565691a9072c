"""ExplorationPlanner: Algorithm 1's plan / observe / re-plan loop as a LeafSystem."""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from scenex_drake.core.grid import GridSpec
from scenex_drake.core.session import ExplorationSession
from scenex_drake.errors import ScenexError
from scenex_drake.systems.messages import (
    ControllerStatus,
    FingertipTarget,
    GpPrediction,
    GridBelief,
    HapticMeasurement,
    HapticReading,
    MotionStatus,
    PlannedPath,
    PlannerStatus,
    abstract_port_model,
)

#: simulated seconds the planner holds the arm for a re-look whose view has not reached the grid
RELOOK_TIMEOUT = 5.0
#: simulated seconds without a measurement after which the exploration ends (a guard: some
#: sequence of hops, probes, blocks and re-looks can keep the arm busy without measuring)
STALL_TIMEOUT = 60.0
#: a contact direction whose horizontal part is at least this long points into the object
#: (cos 60 deg); a fingertip pad facing down does not, and the direction of travel is used
SIDEWAYS = 0.5
#: the same no-plan reason for this many own cells in a row ends the exploration (the arm is stuck)
STUCK_REPEATS = 3

log = logging.getLogger("scenex_drake.exploration")


def beside_believed_object(prob: np.ndarray, known: np.ndarray, cell) -> bool:
    """Is a known cell believed occupied (P > 0.5) among the 8 neighbours of ``cell`` (row, col)?"""
    r, c = int(cell[0]), int(cell[1])
    rows, cols = slice(max(r - 1, 0), r + 2), slice(max(c - 1, 0), c + 2)
    near = np.asarray(known, bool)[rows, cols] & (np.asarray(prob, float)[rows, cols] > 0.5)
    near[r - rows.start, c - cols.start] = False
    return bool(near.any())


def reachable_cells(spec: GridSpec, p_WB_xy, reach_radius: float, min_radius: float = 0.0) -> np.ndarray:
    """Cells whose centre lies within the arm's planar reach (Sec. VIII-B: 780 mm)."""
    centres = spec.cell_centers()
    d = np.hypot(centres[:, 0] - p_WB_xy[0], centres[:, 1] - p_WB_xy[1])
    return ((d <= reach_radius) & (d >= min_radius)).reshape(spec.shape)


@dataclass(frozen=True)
class _State:
    """The planner's state: the session book-keeping (Algorithm 1), the cell
    the finger is sent to with its yaw, ticks since that target was set, the
    last measurement taken, whether the first cell has been chosen (after
    vision) and whether the finger has been put down in it."""

    session: ExplorationSession
    target_cell: tuple
    yaw: float = 0.0
    age: int = 0
    last: HapticMeasurement = HapticMeasurement()
    touches_seen: int = 0
    started: bool = False
    placed: bool = False
    relooks: int = 0              # re-looks requested so far
    relook_point: tuple = (float("nan"),) * 3
    relook_due: bool = False      # one is to be requested once the arm is at rest
    since_relook: int = 0         # measurements since the last re-look
    relook_wait: int = 0          # ticks the current re-look has been waited for
    relooks_lost: int = 0         # re-looks given up on (their view never reached the grid)
    held: bool = False            # the target was held back for a re-look mid-path
    progress_at: float = 0.0      # simulated time of the last measurement (or of the first target)
    no_plan_repeats: tuple = ("", 0)  # the last no-plan-to-its-own-cell reason, and how often in a row
    gentle: bool = False          # the target cell is beside a believed object: sweep into it gently

    def __deepcopy__(self, memo):
        # never changed in place (``_update`` copies the session before changing it and
        # builds a new _State), so Drake's copies at every tick can share it
        return self


class ExplorationPlanner(LeafSystem):
    """Chooses the next measurement path and walks the fingertip along it.

    Every ``period`` seconds: waits for the vision grid; plans (any strategy
    of ``core.planners``) when a path is needed and the grid (and, for the
    strategies that need it, the GP) reflects every measurement made so far;
    otherwise follows the path. A measurement is taken when the fingertip
    reaches the target cell (no contact) or when the detector fires on the way
    into it (contact); after a contact the finger falls back to its cell and
    the planner re-plans once the pads are quiet again (or after
    ``contact_timeout`` seconds, when a pushed object keeps pressing on them).
    A target the IK cannot reach, or that the arm is blocked on the way to (by
    an object touching the finger anywhere but its pads: no tactile
    measurement), is marked unreachable. The grid lives in the world's xy
    plane (table axis-aligned).

    Re-looks (``relook_every`` measurements, and after each contact or block
    with ``relook_after_contact``): the planner asks the head to look at the
    touched cell (``relook_request``) when the arm is at rest at a cell it
    reached (before the re-plan after a contact, once back at its cell; after
    a block, or after the K-th measurement on a path, at the next cell
    reached) and holds the arm still, neither planning nor moving on, until the
    grid (and the GP, for the strategies that need it) reflects the view.

    Input ports:
        coarse_grid: GridBelief of the planning grid.
        gp_prediction: GpPrediction of the planning grid: the variance for the
            strategies that need it, also P(occ) for those that take it (ig).
        haptic: HapticReading of the current tactile frame; nothing is
            measured before the detector is calibrated.
        controller_status: ControllerStatus of the fingertip controller.
        collision: HapticReading of the collision detector on the joint
            torques: the sensor model of a contact the controller placed ahead.

    Output ports:
        fingertip_target: FingertipTarget, the target cell's centre at the
            sweep height and the direction of travel; ``speed_scale`` is
            ``speed_near_objects`` for a cell beside a believed object, else 1.
        measurement: HapticMeasurement, the last one taken.
        path: PlannedPath, the cells still to sweep.
        status: PlannerStatus.
        relook_request: BasicVector(4) [re-looks requested, p_WFix (m, W)].
    """

    def __init__(self, spec: GridSpec, planner, start_cell, reachable, fingertip_z: float,
                 budget=None, period: float = 0.02, seed: int = 0, settle_ticks: int = 3,
                 contact_timeout: float = 1.0, relook_every: int = 0, relook_after_contact: bool = False,
                 relook_z: float | None = None, stall_timeout: float = STALL_TIMEOUT,
                 speed_near_objects: float = 1.0):
        super().__init__()
        self.set_name("exploration_planner")
        if not 0.0 < speed_near_objects <= 1.0:
            raise ScenexError(f"speed_near_objects must be in (0, 1] (a fraction of the sweep speed), "
                              f"got {speed_near_objects!r}")
        self._gentle_scale = float(speed_near_objects)
        self._spec, self._planner, self._seed = spec, planner, int(seed)
        self._z = float(fingertip_z)
        self._settle = int(settle_ticks)
        self._relook_every, self._relook_contact = int(relook_every), bool(relook_after_contact)
        self._relook_z = self._z if relook_z is None else float(relook_z)
        self._timeout = max(self._settle, int(round(contact_timeout / period)))
        self._period = float(period)
        self._relook_timeout = int(round(RELOOK_TIMEOUT / period))
        self._stall = float(stall_timeout)
        start = (int(start_cell[0]), int(start_cell[1]))
        self._state = self.DeclareAbstractState(abstract_port_model(
            _State(ExplorationSession(spec.shape, start, reachable, budget), start)))
        self._grid = self.DeclareAbstractInputPort("coarse_grid", abstract_port_model(GridBelief()))
        self._gp = self.DeclareAbstractInputPort("gp_prediction", abstract_port_model(GpPrediction()))
        self._haptic = self.DeclareAbstractInputPort("haptic", abstract_port_model(HapticReading()))
        self._ctrl = self.DeclareAbstractInputPort("controller_status", abstract_port_model(ControllerStatus()))
        self._collision = self.DeclareAbstractInputPort("collision", abstract_port_model(HapticReading()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("fingertip_target", lambda: abstract_port_model(FingertipTarget()),
                                       self._calc_target, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("measurement", lambda: abstract_port_model(HapticMeasurement()),
                                       lambda c, o: o.set_value(self._x(c).last), prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("path", lambda: abstract_port_model(PlannedPath()),
                                       lambda c, o: o.set_value(PlannedPath(self._x(c).session.current_path())),
                                       prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("status", lambda: abstract_port_model(PlannerStatus()),
                                       self._calc_status, prerequisites_of_calc=deps | {self._grid.ticket()})
        self.DeclareVectorOutputPort("relook_request", 4, lambda c, o: o.SetFromVector(
            np.r_[self._x(c).relooks, self._x(c).relook_point]), prerequisites_of_calc=deps)

    def _x(self, context) -> _State:
        return context.get_abstract_state(self._state).get_value()

    def session(self, context) -> ExplorationSession:
        """A copy of the session held in ``context``."""
        return copy.deepcopy(self._x(context).session)

    @property
    def speed_near_objects(self) -> float:
        """The share of the sweep speed for a cell beside a believed object (1 = off)."""
        return self._gentle_scale

    def _target(self, x: _State) -> FingertipTarget:
        if not x.started:
            return FingertipTarget()  # the arm waits for vision to say where it can be put down
        px, py = self._spec.cell_center(*x.target_cell)
        return FingertipTarget((float(px), float(py), self._z), float(x.yaw), approach=not x.placed,
                               speed_scale=self._gentle_scale if x.gentle else 1.0)

    # -- the loop -------------------------------------------------------------------
    def _update(self, context, state):
        x = self._x(context)
        grid: GridBelief = self._grid.Eval(context)
        s = x.session
        if not grid.ready:
            return EventStatus.DidNothing()
        seen = min(grid.relooks, self._gp.Eval(context).relooks) if self._planner.needs_variance else grid.relooks
        if x.relooks - x.relooks_lost > seen:
            # a re-look is under way: the arm holds still, but not for ever
            if x.relook_wait < self._relook_timeout:
                state.get_mutable_abstract_state(self._state).set_value(replace(x, relook_wait=x.relook_wait + 1))
                return EventStatus.Succeeded()
            log.warning("exploration: re-look %d did not reach the grid within %.1f s; going on without it",
                        x.relooks, self._relook_timeout * self._period)
            x = replace(x, relooks_lost=x.relooks - seen, relook_wait=0)
            state.get_mutable_abstract_state(self._state).set_value(x)
            return EventStatus.Succeeded()
        if x.relook_wait:
            x = replace(x, relook_wait=0)
        if s.done:
            if x.relook_due:  # the exploration ended on a contact or a block: one last look at it
                state.get_mutable_abstract_state(self._state).set_value(self._last_relook(context, x))
                return EventStatus.Succeeded()
            return EventStatus.DidNothing()
        if x.started and context.get_time() - x.progress_at > self._stall:
            ctrl_now: ControllerStatus = self._ctrl.Eval(context)
            log.warning("exploration: no measurement for %.0f s simulated; ending it (arm cell %s, probing %d, "
                        "needs_plan %d, placed %s, hops %d, blocked %d, re-looks %d, controller %s: %s)",
                        self._stall, (s.row, s.col), s.probing, s.needs_plan, x.placed, s.n_hops, s.n_blocked,
                        x.relooks, ctrl_now.status.name, ctrl_now.reason)
            s = copy.deepcopy(s)
            s.done = 1
            state.get_mutable_abstract_state(self._state).set_value(replace(x, session=s, relook_due=False))
            return EventStatus.Succeeded()
        if x.held:  # the re-look made mid-path is in the grid: on to the next cell
            state.get_mutable_abstract_state(self._state).set_value(self._retarget(replace(x, held=False), s, grid))
            return EventStatus.Succeeded()

        def mutable() -> ExplorationSession:
            # copy on first write: most ticks only wait for the arm and change nothing
            nonlocal s
            if s is x.session:
                s = copy.deepcopy(s)
            return s

        if not x.started:
            s = copy.deepcopy(s)
            cell = s.choose_start(grid.prob, grid.known)
            state.get_mutable_abstract_state(self._state).set_value(replace(
                x, session=s, target_cell=cell, age=0, started=True, progress_at=context.get_time()))
            return EventStatus.Succeeded()
        last = x.last
        placed = x.placed
        h: HapticReading = self._haptic.Eval(context)
        touch = h.last_touch
        new_touch = touch.count > x.touches_seen  # latched: none is lost between two of our ticks
        ctrl: ControllerStatus = self._ctrl.Eval(context)
        about = ctrl.about(self._target(x))
        at_target = about and ctrl.status == MotionStatus.AT_TARGET
        ik_failed = about and ctrl.status == MotionStatus.IK_FAILED
        blocked = about and ctrl.status == MotionStatus.BLOCKED
        felt = about and ctrl.status == MotionStatus.TORQUE_CONTACT
        # stopped by a contact on the way to a cell it does not measure (back to its own cell
        # after a contact): nobody takes that as a measurement, so it ends the move after a while.
        # Not while the finger is being put down (a probe, a hop): that stop becomes BLOCKED or
        # TORQUE_CONTACT within the controller's grace, and the age, counted from the target,
        # can pass the timeout during the descent alone (re-planned mid-stop, two probes
        # hopped to each other for ever)
        stuck = about and ctrl.status == MotionStatus.STOPPED and x.placed and x.age >= self._timeout
        # where the contact was: the joint torques' estimate, else the fired taxels' centroid
        located = self._charged_cell(ctrl.p_WC, x.yaw, ctrl.n_WC) if about else None
        settled = x.age >= self._settle and h.calibrated
        moving_before = s.moving()
        if not placed and at_target and (settled or not s.probing):
            placed = True
            if s.probing:  # lowered into an unknown cell and nothing in the way: it is free
                last = self._measurement(mutable().on_probe(False, 1.0, 1.0), h, context)
        repeats = x.no_plan_repeats
        if s.needs_plan and settled and ik_failed:
            log.debug("no plan to its own cell %s at %.3f s: %s", s.target_cell(), context.get_time(), ctrl.reason)
            # the same reason, word for word, naming the same place (a link's gap with the fingertip
            # at one point), for the cells one after the other: the arm's pose is what no plan can
            # leave, not the cells. An IK failure names no place; the same words prove nothing.
            names_place = " at [" in ctrl.reason
            repeats = (ctrl.reason, repeats[1] + 1 if names_place and ctrl.reason == repeats[0] else 1)
            if repeats[1] >= STUCK_REPEATS:
                log.warning("exploration: the arm cannot leave its pose (%s, %d cells in a row); ending it",
                            ctrl.reason, repeats[1])
                mutable().done = 1
            else:
                mutable().on_unreachable()  # the arm cannot even reach its own cell
        elif s.needs_plan and not placed and (blocked or felt) and s.probing:
            # lowered into an unknown cell and stopped on the way down: something is there
            # the detector that fired: the one whose latest confirmed contact says more for occupied
            src = max((touch, self._collision_reading(context).last_touch), key=lambda e: e.log_p_occ - e.log_p_emp)
            m = mutable().on_probe(True, 1.0, 1.0)
            log.debug("probe from above into %s: contact", (m.row, m.col))
            last = HapticMeasurement(m.seq, (m.row, m.col), True, src.log_p_occ, src.log_p_emp, context.get_time())
        elif s.needs_plan and not placed and (blocked or felt):
            log.debug("blocked on the way down into %s at %.3f s: %s", s.target_cell(), context.get_time(),
                      ctrl.reason)
            mutable().on_blocked()  # stopped on the way down into its first cell: another one
        elif s.needs_plan:
            ready = grid.version >= s.seq
            if self._planner.needs_variance:
                ready = ready and self._gp.Eval(context).version >= s.seq
            # a pushed object may keep pressing on the pads: re-plan anyway after a while;
            # an arm blocked on its way back re-plans from where it stopped
            quiet = (not h.contact or x.age >= self._timeout) and settled and (at_target or blocked or felt or stuck)
            if ready and quiet and x.relook_due and at_target:
                # at rest at its cell before the re-plan: look again first, plan on the grid that view
                # left. Not while blocked: the arm stopped against something and would keep pressing
                # on it through the look; the look waits for the next cell reached.
                state.get_mutable_abstract_state(self._state).set_value(replace(
                    x, session=s, relooks=x.relooks + 1, relook_due=False, since_relook=0, age=x.age + 1))
                return EventStatus.Succeeded()
            if ready and quiet:
                gp: GpPrediction | None = self._gp.Eval(context) if self._planner.needs_variance else None
                rng = np.random.default_rng([self._seed, s.n_replans])
                mutable().plan(self._planner, grid.prob, grid.known, None if gp is None else gp.variance, rng,
                               probability=None if gp is None else gp.probability)
        elif s.moving() and settled:
            if new_touch:
                # the pads measure the point itself; the torques only a direction from the fingertip
                cell = self._charged_cell(touch.p_WC, x.yaw, touch.n_W) or located
                log.debug("pad contact on the way to %s: charged to %s (torques: %s toward %s; taxels: %s, "
                          "pad normal %s)", s.target_cell(), cell, np.round(ctrl.p_WC, 3), np.round(ctrl.n_WC, 2),
                          np.round(touch.p_WC, 3), np.round(touch.n_W, 2))
                m = mutable().on_measured(True, 1.0, 1.0, cell=cell)
                last = HapticMeasurement(m.seq, (m.row, m.col), True, touch.log_p_occ, touch.log_p_emp, touch.time)
            elif h.contact:
                log.debug("pad contact (unlatched) on the way to %s: charged to %s", s.target_cell(), located)
                last = self._measurement(mutable().on_measured(True, 1.0, 1.0, cell=located), h, context)
            elif felt:
                # the joint torques placed it, with the collision detector's sensor model
                log.debug("contact off the pads on the way to %s: charged to %s (torques: %s toward %s, yaw %.2f)",
                          s.target_cell(), located, np.round(ctrl.p_WC, 3), np.round(ctrl.n_WC, 2), x.yaw)
                c = self._collision_reading(context)
                m = mutable().on_measured(True, 1.0, 1.0, cell=located)
                last = HapticMeasurement(m.seq, (m.row, m.col), True, c.last_touch.log_p_occ,
                                         c.last_touch.log_p_emp, context.get_time())
            elif ik_failed:
                log.debug("no plan to %s at %.3f s: %s", s.target_cell(), context.get_time(), ctrl.reason)
                mutable().on_unreachable()
            elif blocked:
                log.debug("blocked on the way to %s at %.3f s: %s", s.target_cell(), context.get_time(), ctrl.reason)
                mutable().on_blocked()
            elif at_target:
                last = self._measurement(mutable().on_measured(False, 1.0, 1.0), h, context)
        # a latched contact stays unread while a move is under way and not yet settled;
        # one that comes while no cell is being measured is no measurement
        seen = touch.count if (last is not x.last or not moving_before) else x.touches_seen
        if s.n_hops != x.session.n_hops:
            placed = False  # the finger is lifted over to another part of the table
        progress_at = context.get_time() if s.n_measurements != x.session.n_measurements else x.progress_at
        if s.n_measurements != x.session.n_measurements or at_target:
            repeats = ("", 0)   # the arm got somewhere
        x2 = replace(x, session=s, last=last, touches_seen=seen, placed=placed, progress_at=progress_at,
                     no_plan_repeats=repeats)
        if self._relook_every > 0 or self._relook_contact:
            x2 = self._schedule_relook(x2, x, located, blocked and s.n_blocked > x.session.n_blocked)
            if x2.relook_due and last is not x.last and not last.contact and not s.needs_plan:
                # the K-th measurement on a path, the finger at its target: look now, hold the next move
                new = replace(x2, relooks=x2.relooks + 1, relook_due=False, since_relook=0, held=True,
                              age=x.age + 1)
                state.get_mutable_abstract_state(self._state).set_value(new)
                return EventStatus.Succeeded()
        state.get_mutable_abstract_state(self._state).set_value(self._retarget(x2, s, grid))
        return EventStatus.Succeeded()

    def _last_relook(self, context, x: _State) -> _State:
        """The re-look due when the exploration ended: the arm first goes back to the last cell
        it reached (it may have stopped pressing on an object), then the head looks."""
        s = x.session
        home = (int(s.row), int(s.col))
        ctrl: ControllerStatus = self._ctrl.Eval(context)
        if tuple(x.target_cell) != home:
            return replace(x, target_cell=home, age=0)
        stopped = ctrl.about(self._target(x)) and ctrl.status in (
            MotionStatus.AT_TARGET, MotionStatus.BLOCKED, MotionStatus.IK_FAILED, MotionStatus.TORQUE_CONTACT)
        # back, or stopped on the way (blocked again), or not back within contact_timeout: look from there
        if (stopped and x.age >= self._settle) or x.age >= self._timeout:
            return replace(x, relooks=x.relooks + 1, relook_due=False, since_relook=0)
        return replace(x, age=x.age + 1)

    def _retarget(self, x: _State, s: ExplorationSession, grid: GridBelief) -> _State:
        """``x`` with the session's target cell (a new target restarts the age), else one tick older.
        A new target beside a cell the grid believes occupied is swept into gently (when enabled)."""
        cell = s.target_cell()
        if cell != tuple(x.target_cell):
            yaw = x.yaw
            if cell != (s.row, s.col):
                yaw = math.atan2(cell[0] - s.row, cell[1] - s.col)  # rows along +y, cols along +x
            gentle = self._gentle_scale < 1.0 and beside_believed_object(grid.prob, grid.known, cell)
            return replace(x, session=s, target_cell=cell, yaw=yaw, age=0, gentle=gentle)
        return replace(x, session=s, age=x.age + 1)

    def _schedule_relook(self, x: _State, before: _State, located, blocked_now: bool) -> _State:
        """Marks a re-look due after a contact or block, or after ``relook_every`` measurements,
        aimed at the touched cell (the located contact, else the measured or target cell)."""
        measured = x.last is not before.last
        since = x.since_relook + int(measured)
        contact = (measured and x.last.contact) or blocked_now
        due = x.relook_due or (self._relook_contact and contact) or (0 < self._relook_every <= since)
        if not due or x.relook_due:
            return replace(x, since_relook=since)
        cell = located or (tuple(x.last.cell) if measured else tuple(before.target_cell))
        px, py = self._spec.cell_center(*cell)
        return replace(x, since_relook=since, relook_due=True, relook_point=(float(px), float(py), self._relook_z))

    def _collision_reading(self, context) -> HapticReading:
        """The collision detector's reading; an empty one when it is not connected."""
        return self._collision.Eval(context) if self._collision.HasValue(context) else HapticReading()

    def _charged_cell(self, p_WC, yaw: float, n_W=(math.nan,) * 3):
        """The planning cell a contact at ``p_WC`` (on the object's surface) is charged to: the
        one holding the point half a cell further on, into the object. A cell counts as
        occupied when the object covers its centre, and a face met at p_WC covers the centre
        of the cell holding that point only if the point lies in the cell's near half;
        charged to the cell of p_WC itself, a contact with a face just inside a cell's far
        half is scored against a free cell. "Into the object" is ``n_W``, the direction from
        the finger to the contact (a pad's outward normal, the torques' contact direction),
        when it is known and mostly horizontal: a side pad brushing an object beside the
        sweep points across it. Else the direction of travel ``yaw``. None if unknown."""
        if not all(math.isfinite(v) for v in p_WC):
            return None
        ux, uy = math.cos(yaw), math.sin(yaw)
        if all(math.isfinite(v) for v in n_W) and math.hypot(n_W[0], n_W[1]) >= SIDEWAYS:
            h = math.hypot(n_W[0], n_W[1])
            ux, uy = n_W[0] / h, n_W[1] / h
        d = 0.5 * self._spec.resolution
        return self._cell_of((p_WC[0] + d * ux, p_WC[1] + d * uy, p_WC[2]))

    def _cell_of(self, p_W):
        """The planning cell holding a world point, or None (unknown or off the grid)."""
        if not all(math.isfinite(v) for v in p_W):
            return None
        r, c, inside = self._spec.cell_of(np.array([[p_W[0], p_W[1]]]))
        return (int(r[0]), int(c[0])) if bool(inside[0]) else None

    @staticmethod
    def _measurement(m, h: HapticReading, context) -> HapticMeasurement:
        return HapticMeasurement(m.seq, (m.row, m.col), m.contact, h.log_p_occ, h.log_p_emp, context.get_time())

    # -- outputs --------------------------------------------------------------------
    def _calc_target(self, context, output):
        output.set_value(self._target(self._x(context)))

    def _calc_status(self, context, output):
        x = self._x(context)
        s = x.session
        # not done while a re-look is due or under way: its view still has to reach the grid
        relooking = x.relook_due or (self._grid.HasValue(context)
                                     and x.relooks - x.relooks_lost > self._grid.Eval(context).relooks)
        output.set_value(PlannerStatus(bool(s.done) and not relooking, s.seq, s.n_measurements, s.n_contacts,
                                       s.n_replans, s.n_unreachable, s.n_blocked))
