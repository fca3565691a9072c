"""GridEstimator: the coarse planning grid and the fine stereo grid as discrete state."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from scenex_drake.core.grid import CoarseFromFine, GridSpec, TwoLevelGrid, expit

#: layout of the ``measurement`` input: [seq, row, col, contact, P(z|occ), P(z|emp)]
MEASUREMENT_SIZE = 6


class GridEstimator(LeafSystem):
    """Holds both grids and applies Eq. 2 for every haptic measurement.

    The fine grid is initialised once from the vision projection; the coarse
    planning grid is then derived from it (``TwoLevelGrid.coarse_from_fine``).
    Every measurement updates one coarse cell and the block of fine cells it
    covers.

    Input ports:
        vision_grid: BasicVector(2 * N_fine + 1): fine-grid log-odds, fine-grid
            known mask (0/1), and a ready flag (1 once vision is complete).
        measurement: BasicVector(6): [seq, row, col, contact, P(z|occ),
            P(z|emp)] of the latest haptic measurement; a measurement is
            applied once, when its seq is newer than the last applied one.

    Output ports:
        coarse_grid: BasicVector(2 * N_coarse): P(occ) then known mask (0/1).
        fine_grid: BasicVector(2 * N_fine): P(occ) then known mask (0/1).
        grid_version: BasicVector(1): -1 before vision, then the seq of the
            last applied measurement (0 right after vision).
    """

    def __init__(self, coarse_spec: GridSpec, factor: int, update_period: float = 0.01,
                 rule: CoarseFromFine = CoarseFromFine()):
        super().__init__()
        self.set_name("grid_estimator")
        self._grids = TwoLevelGrid(coarse_spec, factor)
        self._rule = rule
        self._nc = coarse_spec.size
        self._nf = self._grids.fine.spec.size
        nc, nf = self._nc, self._nf
        # state: [version | coarse log-odds | coarse known | fine log-odds | fine known]
        init = np.concatenate([[-1.0], np.zeros(2 * nc + 2 * nf)])
        self._state = self.DeclareDiscreteState(init)
        self._vision = self.DeclareVectorInputPort("vision_grid", 2 * nf + 1)
        self._meas = self.DeclareVectorInputPort("measurement", MEASUREMENT_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(update_period, 0.0, self._update)
        deps = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("coarse_grid", 2 * nc, self._calc_coarse, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("fine_grid", 2 * nf, self._calc_fine, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("grid_version", 1, self._calc_version, prerequisites_of_calc=deps)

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
            return
        m = self._meas.Eval(context)
        if m[0] <= version:
            return
        g = self._unpack(x)
        g.update_cell(int(m[1]), int(m[2]), float(m[4]), float(m[5]))
        discrete_state.set_value(self._state, self._pack(float(m[0]), g))

    # -- outputs --------------------------------------------------------------------
    def _calc_coarse(self, context, output: BasicVector):
        x = context.get_discrete_state(self._state).get_value()
        nc = self._nc
        output.SetFromVector(np.concatenate([expit(x[1:1 + nc]), x[1 + nc:1 + 2 * nc]]))

    def _calc_fine(self, context, output: BasicVector):
        x = context.get_discrete_state(self._state).get_value()
        nc, nf = self._nc, self._nf
        output.SetFromVector(np.concatenate([expit(x[1 + 2 * nc:1 + 2 * nc + nf]), x[1 + 2 * nc + nf:]]))

    def _calc_version(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._state).get_value()[0])
