"""ExplorationPlanner: Algorithm 1's plan / observe / re-plan loop as a LeafSystem."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from scenex_drake.core.grid import GridSpec
from scenex_drake.core.session import ExplorationSession
from scenex_drake.systems.grid_estimator import MEASUREMENT_SIZE

#: layout of the ``status`` output
STATUS_FIELDS = ("done", "n_measurements", "n_contacts", "n_replans", "n_unreachable", "seq", "n_blocked")


def reachable_cells(spec: GridSpec, p_WB_xy, reach_radius: float, min_radius: float = 0.0) -> np.ndarray:
    """Cells whose centre lies within the arm's planar reach (Sec. VIII-B: 780 mm)."""
    centres = spec.cell_centers()
    d = np.hypot(centres[:, 0] - p_WB_xy[0], centres[:, 1] - p_WB_xy[1])
    return ((d <= reach_radius) & (d >= min_radius)).reshape(spec.shape)


class ExplorationPlanner(LeafSystem):
    """Chooses the next measurement path and walks the fingertip along it.

    Every ``period`` seconds: waits for the vision grid; plans (STC, U1-U3 or
    random) when a path is needed and the grid (and, for the utilities, the
    GP) reflects every measurement made so far; otherwise follows the path.
    A measurement is taken when the fingertip reaches the target cell (no
    contact) or when the detector fires on the way into it (contact); after a
    contact the finger falls back to its cell and the planner re-plans once the
    pads are quiet again (or after ``contact_timeout`` seconds, when a pushed
    object keeps pressing on them). A target the IK cannot reach, or that the
    arm is blocked on the way to (by an object touching the finger anywhere
    but its pads: no tactile measurement), is marked unreachable.
    The grid lives in the world's xy plane (table axis-aligned).

    Input ports:
        coarse_grid: BasicVector(2N): P(occ) then known mask of the planning grid.
        grid_version: BasicVector(1): seq of the last measurement in the grid.
        gp_variance: BasicVector(N): GP predictive variance (Eq. 5).
        gp_version: BasicVector(1): grid version the GP reflects.
        haptic: BasicVector(4): [contact (0/1), P(h|occ), P(h|emp), calibrated
            (0/1)]; nothing is measured before the detector is calibrated.
        at_target: BasicVector(1): 1 when the fingertip is at the commanded target.
        ik_failed: BasicVector(1): 1 when the IK cannot reach the commanded target.
        blocked: BasicVector(1): 1 when the arm was stopped on its way to the target.

    Output ports:
        p_WF_desired: BasicVector(3): fingertip target in world (m).
        motion_yaw: BasicVector(1): yaw (rad, about world z) of the direction of travel.
        measurement: BasicVector(6): [seq, row, col, contact, P(z|occ), P(z|emp)].
        path: BasicVector(1 + 2K): [length, r0, c0, r1, c1, ...] of the remaining path.
        status: BasicVector(7): see STATUS_FIELDS.
    """

    def __init__(self, spec: GridSpec, planner, start_cell, reachable, fingertip_z: float,
                 budget=None, period: float = 0.02, seed: int = 0, settle_ticks: int = 3,
                 max_path_output: int = 512, contact_timeout: float = 1.0):
        super().__init__()
        self.set_name("exploration_planner")
        self._spec, self._planner, self._seed = spec, planner, int(seed)
        self._z = float(fingertip_z)
        self._settle = int(settle_ticks)
        self._timeout = max(self._settle, int(round(contact_timeout / period)))
        self._kout = int(max_path_output)
        n = spec.size
        self._session = ExplorationSession(spec.shape, start_cell, reachable, budget)
        # state: [session..., yaw, target_age, target_row, target_col, last_measurement(6)]
        self._ns = self._session.vector_size()
        init = np.concatenate([self._session.to_vector(), [0.0, 0.0, start_cell[0], start_cell[1]],
                               np.zeros(MEASUREMENT_SIZE)])
        self._state = self.DeclareDiscreteState(init)
        self._grid = self.DeclareVectorInputPort("coarse_grid", 2 * n)
        self._grid_version = self.DeclareVectorInputPort("grid_version", 1)
        self._variance = self.DeclareVectorInputPort("gp_variance", n)
        self._gp_version = self.DeclareVectorInputPort("gp_version", 1)
        self._haptic = self.DeclareVectorInputPort("haptic", 4)
        self._at_target = self.DeclareVectorInputPort("at_target", 1)
        self._ik_failed = self.DeclareVectorInputPort("ik_failed", 1)
        self._blocked = self.DeclareVectorInputPort("blocked", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        deps = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("p_WF_desired", 3, self._calc_target, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("motion_yaw", 1, self._calc_yaw, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("measurement", MEASUREMENT_SIZE, self._calc_measurement,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("path", 1 + 2 * self._kout, self._calc_path, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("status", len(STATUS_FIELDS), self._calc_status, prerequisites_of_calc=deps)

    # -- state helpers ------------------------------------------------------------
    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def session(self, context) -> ExplorationSession:
        """The session held in ``context`` (a fresh object; changing it changes nothing)."""
        s = ExplorationSession(self._spec.shape, (0, 0), self._session.reachable, self._session.budget,
                               self._session.max_path)
        return s.from_vector(self._x(context)[: self._ns])

    # -- the loop -------------------------------------------------------------------
    def _update(self, context, discrete_state):
        x = self._x(context).copy()
        s = self.session(context)
        yaw, age, tr, tc = x[self._ns:self._ns + 4]
        last = x[self._ns + 4:]
        if s.done or self._grid_version.Eval(context)[0] < 0:
            return
        contact, p_occ, p_emp, calibrated = self._haptic.Eval(context)
        settled = age >= self._settle and calibrated > 0.5
        if s.needs_plan and settled and self._ik_failed.Eval(context)[0] > 0.5:
            s.on_unreachable()  # the arm cannot even reach its own cell
        elif s.needs_plan:
            ready = self._grid_version.Eval(context)[0] >= s.seq
            if self._planner.needs_variance:
                ready = ready and self._gp_version.Eval(context)[0] >= s.seq
            # a pushed object may keep pressing on the pads: re-plan anyway after a while;
            # an arm blocked on its way back re-plans from where it stopped
            back = self._at_target.Eval(context)[0] > 0.5 or self._blocked.Eval(context)[0] > 0.5
            quiet = (contact < 0.5 or age >= self._timeout) and settled and back
            if ready and quiet:
                grid = self._grid.Eval(context)
                n = self._spec.size
                var = self._variance.Eval(context) if self._planner.needs_variance else None
                rng = np.random.default_rng([self._seed, s.n_replans])
                s.plan(self._planner, grid[:n], grid[n:] > 0.5, var, rng)
        elif s.moving() and settled:
            if contact > 0.5:
                m = s.on_measured(True, p_occ, p_emp)
                last = np.array([m.seq, m.row, m.col, 1.0, m.p_z_given_occ, m.p_z_given_emp])
            elif self._ik_failed.Eval(context)[0] > 0.5:
                s.on_unreachable()
            elif self._blocked.Eval(context)[0] > 0.5:
                s.on_blocked()
            elif self._at_target.Eval(context)[0] > 0.5:
                m = s.on_measured(False, p_occ, p_emp)
                last = np.array([m.seq, m.row, m.col, 0.0, m.p_z_given_occ, m.p_z_given_emp])
        r, c = s.target_cell()
        if (r, c) != (int(tr), int(tc)):
            if (r, c) != (s.row, s.col):
                yaw = np.arctan2(r - s.row, c - s.col)  # rows along +y, cols along +x
            age, tr, tc = 0.0, r, c
        else:
            age += 1.0
        discrete_state.set_value(self._state, np.concatenate([s.to_vector(), [yaw, age, tr, tc], last]))

    # -- outputs --------------------------------------------------------------------
    def _calc_target(self, context, output: BasicVector):
        x = self._x(context)
        tr, tc = x[self._ns + 2], x[self._ns + 3]
        px, py = self._spec.cell_center(tr, tc)
        output.SetFromVector([float(px), float(py), self._z])

    def _calc_yaw(self, context, output: BasicVector):
        output.SetAtIndex(0, self._x(context)[self._ns])

    def _calc_measurement(self, context, output: BasicVector):
        output.SetFromVector(self._x(context)[self._ns + 4:])

    def _calc_path(self, context, output: BasicVector):
        path = self.session(context).current_path()[: self._kout]
        v = np.full(1 + 2 * self._kout, -1.0)
        v[0] = len(path)
        v[1:1 + 2 * len(path)] = path.ravel()
        output.SetFromVector(v)

    def _calc_status(self, context, output: BasicVector):
        s = self.session(context)
        output.SetFromVector([getattr(s, k) for k in STATUS_FIELDS])
