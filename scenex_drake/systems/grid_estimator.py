"""GridEstimator: the coarse planning grid and the fine stereo grid as discrete state."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from scenex_drake.core.grid import CoarseFromFine, GridSpec, TwoLevelGrid, expit
from scenex_drake.core.haptic import charged_contact_logodds
from scenex_drake.systems.messages import GridBelief, HapticMeasurement, abstract_port_model
from scenex_drake.vision.projection import ProjectionParams
from scenex_drake.vision.tracking import TrackingParams, apply_relook, refresh_coarse, relook_cells


class GridEstimator(LeafSystem):
    """Holds both grids and applies Eq. 2 for every haptic measurement.

    The fine grid is initialised once from the vision projection; the coarse
    planning grid is then derived from it (``TwoLevelGrid.coarse_from_fine``).
    Every measurement updates one coarse cell and the block of fine cells it
    covers, in log space. A contact's increment allows for a charge to the
    wrong cell with probability ``p_misplaced``
    (``core.haptic.charged_contact_logodds``); a no-contact measures the cell
    the finger swept.

    Input ports:
        vision_grid: BasicVector(2 * N_fine + 1): fine-grid log-odds, fine-grid
            known mask (0/1), and a ready flag (1 once vision is complete).
        measurement: HapticMeasurement, the latest haptic measurement; applied
            once, when its seq is newer than the last applied one.
        view_evidence: BasicVector(2 * N_fine + 1), GridProjection's last view
            (occupied, empty masks, view number); optional. A view projected
            after the vision grid was taken is a re-look: its hypotheses are
            tracked against the map's and the cells a moved object left or
            entered are reset and take the view's evidence, as do the cells
            still unknown (``vision.tracking``); the coarse cells over changed
            fine cells are re-derived from them.

    Output ports:
        coarse_grid: GridBelief of the planning grid (``relooks`` = re-looks applied).
        fine_grid: GridBelief of the fine stereo grid.
        relook_stats: BasicVector(2) [re-looks applied, objects found moved].

    State: discrete [version | coarse log-odds | coarse known | fine log-odds | fine known] and
    [views in the vision grid, last view applied, re-looks, objects moved].
    """

    def __init__(self, coarse_spec: GridSpec, factor: int, update_period: float = 0.01,
                 rule: CoarseFromFine = CoarseFromFine(), tracking: TrackingParams = TrackingParams(),
                 projection: ProjectionParams = ProjectionParams(), p_misplaced: float = 0.0):
        super().__init__()
        self.set_name("grid_estimator")
        charged_contact_logodds(0.0, 0.0, p_misplaced)  # checks it
        self._p_misplaced = float(p_misplaced)
        self._grids = TwoLevelGrid(coarse_spec, factor)
        self._rule, self._tracking, self._projection = rule, tracking, projection
        self._nc = coarse_spec.size
        self._nf = self._grids.fine.spec.size
        nc, nf = self._nc, self._nf
        self._state = self.DeclareDiscreteState(np.concatenate([[-1.0], np.zeros(2 * nc + 2 * nf)]))
        self._vision = self.DeclareVectorInputPort("vision_grid", 2 * nf + 1)
        self._meas = self.DeclareAbstractInputPort("measurement", abstract_port_model(HapticMeasurement()))
        self._evidence = self.DeclareVectorInputPort("view_evidence", 2 * nf + 1)
        self._relook = self.DeclareDiscreteState(np.zeros(4))
        self.DeclarePeriodicDiscreteUpdateEvent(update_period, 0.0, self._update)
        deps = {self.discrete_state_ticket(self._state), self.discrete_state_ticket(self._relook)}
        self.DeclareAbstractOutputPort("coarse_grid", lambda: abstract_port_model(GridBelief()),
                                       self._calc_coarse, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("fine_grid", lambda: abstract_port_model(GridBelief()),
                                       self._calc_fine, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("relook_stats", 2, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._relook).get_value()[2:4]),
            prerequisites_of_calc={self.discrete_state_ticket(self._relook)})

    @property
    def p_misplaced(self) -> float:
        """Probability that a contact is charged to a cell the object does not cover the centre of."""
        return self._p_misplaced

    @property
    def coarse_spec(self) -> GridSpec:
        return self._grids.coarse.spec

    @property
    def fine_spec(self) -> GridSpec:
        return self._grids.fine.spec

    # -- state <-> grids ------------------------------------------------------------
    def _unpack(self, x: np.ndarray) -> TwoLevelGrid:
        nc, nf = self._nc, self._nf
        g = TwoLevelGrid(self.coarse_spec, self._grids.factor)
        g.coarse.logodds = x[1:1 + nc].reshape(self.coarse_spec.shape).copy()
        g.coarse.observed = x[1 + nc:1 + 2 * nc].reshape(self.coarse_spec.shape) > 0.5
        g.fine.logodds = x[1 + 2 * nc:1 + 2 * nc + nf].reshape(self.fine_spec.shape).copy()
        g.fine.observed = x[1 + 2 * nc + nf:].reshape(self.fine_spec.shape) > 0.5
        return g

    @staticmethod
    def _pack(version: float, g: TwoLevelGrid) -> np.ndarray:
        return np.concatenate([[version], g.coarse.logodds.ravel(), g.coarse.observed.ravel(),
                               g.fine.logodds.ravel(), g.fine.observed.ravel()]).astype(float)

    def grids_from_context(self, context) -> TwoLevelGrid:
        """The two grids held in ``context`` (a copy, for read-out and tests)."""
        return self._unpack(context.get_discrete_state(self._state).get_value())

    # -- events -------------------------------------------------------------------
    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        version = x[0]
        if version < 0:
            vision = self._vision.Eval(context) if self._vision.HasValue(context) else None
            if vision is None or vision[-1] < 0.5:
                return
            g = self._unpack(x)
            nf = self._nf
            g.fine.logodds = np.clip(vision[:nf], -g.fine.l_max, g.fine.l_max).reshape(self.fine_spec.shape)
            g.fine.observed = vision[nf:2 * nf].reshape(self.fine_spec.shape) > 0.5
            g.coarse_from_fine(self._rule)
            discrete_state.set_value(self._state, self._pack(0.0, g))
            views = self._evidence.Eval(context)[-1] if self._evidence.HasValue(context) else 0.0
            discrete_state.set_value(self._relook, [views, views, 0.0, 0.0])
            return
        g = None
        m: HapticMeasurement = self._meas.Eval(context)
        if m.seq > version:
            if m.contact:
                delta = float(charged_contact_logodds(m.log_p_occ, m.log_p_emp, self._p_misplaced))
            else:
                delta = m.log_p_occ - m.log_p_emp
            if math.isnan(delta):
                delta = 0.0  # both likelihoods underflowed the same way: no evidence either way
            # one likelihood underflowed to 0 (a press of d ~ 1e308): as strong as the clamp allows
            delta = min(max(delta, -self._grids.coarse.l_max), self._grids.coarse.l_max)
            g = self._unpack(x)
            g.add_cell_logodds(int(m.cell[0]), int(m.cell[1]), delta)
            version = float(m.seq)
        r = context.get_discrete_state(self._relook).get_value().copy()
        if self._evidence.HasValue(context):
            ev = self._evidence.Eval(context)
            if ev[-1] > r[1]:
                g = g if g is not None else self._unpack(x)
                r += [0.0, ev[-1] - r[1], 1.0, self._apply_relook(g, ev)]
                discrete_state.set_value(self._relook, r)
        if g is not None:
            discrete_state.set_value(self._state, self._pack(version, g))

    def _apply_relook(self, g: TwoLevelGrid, evidence: np.ndarray) -> int:
        """One re-look view on ``g`` (in place); returns the objects found moved."""
        nf, shape = self._nf, self.fine_spec.shape
        occupied = evidence[:nf].reshape(shape) > 0.5
        empty = evidence[nf:2 * nf].reshape(shape) > 0.5
        cells = relook_cells(g.fine.logodds, g.fine.observed, occupied, empty, self.fine_spec, self._tracking)
        changed = apply_relook(g.fine, cells, occupied, empty, self._projection.p_occ_object,
                               self._projection.p_occ_surface)
        refresh_coarse(g, changed, self._rule)
        return cells.moved

    # -- outputs --------------------------------------------------------------------
    def _belief(self, context, offset: int, n: int, shape) -> GridBelief:
        x = context.get_discrete_state(self._state).get_value()
        relooks = int(context.get_discrete_state(self._relook).get_value()[2])
        return GridBelief(prob=expit(x[offset:offset + n]).reshape(shape),
                          known=(x[offset + n:offset + 2 * n] > 0.5).reshape(shape), version=int(x[0]),
                          relooks=relooks)

    def _calc_coarse(self, context, output):
        output.set_value(self._belief(context, 1, self._nc, self.coarse_spec.shape))

    def _calc_fine(self, context, output):
        output.set_value(self._belief(context, 1 + 2 * self._nc, self._nf, self.fine_spec.shape))
