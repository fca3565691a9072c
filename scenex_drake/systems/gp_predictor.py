"""GpPredictor: the GP prediction of the planning grid (Eqs. 4-7), recomputed on change."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from scenex_drake.core.gp import GpConfig, GridGP, targets_from_probabilities


class GpPredictor(LeafSystem):
    """GP mean, occupancy probability and variance of the planning grid.

    The prediction is recomputed only when ``grid_version`` advances, never on
    an unchanged grid. After the first fit, newly measured cells are added to
    the GP one at a time (rank-one updates, ``GridGP.add_measurement``) instead
    of refitting; the GP's factorisation is a cache derived from the grid, and
    is rebuilt by a full fit whenever the cache does not match the context
    (a new simulation, or a jump in versions it did not see).

    Input ports:
        coarse_grid: BasicVector(2N): P(occ) of each planning cell, then its
            known mask (0/1), row-major.
        grid_version: BasicVector(1): version of that grid (-1: not ready).

    Output ports:
        gp_mean: BasicVector(N): latent GP mean f (Eq. 4).
        gp_variance: BasicVector(N): latent predictive variance (Eq. 5), >= 0.
        gp_probability: BasicVector(N): P(occ) = Phi(f) (Eq. 7).
        gp_version: BasicVector(1): the grid version the outputs reflect.
    """

    def __init__(self, shape: tuple[int, int], config: GpConfig = GpConfig(), update_period: float = 0.01):
        super().__init__()
        self.set_name("gp_predictor")
        self._shape = (int(shape[0]), int(shape[1]))
        self._config = config
        n = self._n = self._shape[0] * self._shape[1]
        self._state = self.DeclareDiscreteState(np.concatenate([[-1.0], np.zeros(n), np.ones(n), 0.5 * np.ones(n)]))
        self._grid = self.DeclareVectorInputPort("coarse_grid", 2 * n)
        self._version = self.DeclareVectorInputPort("grid_version", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(update_period, 0.0, self._update)
        deps = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("gp_mean", n, lambda c, o: self._slice(c, o, 1), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("gp_variance", n, lambda c, o: self._slice(c, o, 1 + n),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("gp_probability", n, lambda c, o: self._slice(c, o, 1 + 2 * n),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("gp_version", 1, lambda c, o: o.SetAtIndex(0, self._x(c)[0]),
                                     prerequisites_of_calc=deps)
        self._gp: GridGP | None = None
        self._cache_version = None
        self._cache_known = None
        self._cache_targets = None
        self.n_fits = 0
        self.n_incremental = 0

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _slice(self, context, output: BasicVector, start: int):
        output.SetFromVector(self._x(context)[start:start + self._n])

    def _update(self, context, discrete_state):
        version = float(self._version.Eval(context)[0])
        used = float(self._x(context)[0])
        if version < 0 or version <= used:
            return
        grid = self._grid.Eval(context)
        prob, known = grid[: self._n].reshape(self._shape), grid[self._n:].reshape(self._shape) > 0.5
        targets = targets_from_probabilities(prob, self._config)
        if self._gp is None or self._cache_version != used or not known.any():
            self._refit(prob, known, targets)
        else:
            changed = known & (~self._cache_known | (targets != self._cache_targets))
            for idx in np.flatnonzero(changed):
                self._gp.add_measurement(int(idx), float(targets.flat[idx]))
                self.n_incremental += 1
        self._cache_version, self._cache_known, self._cache_targets = version, known, targets
        if known.any():
            mean, var = self._gp.predict()
            p = self._gp.prob()
        else:
            mean, var, p = np.zeros(self._n), np.full(self._n, self._config.signal_var), np.full(self._n, 0.5)
        discrete_state.set_value(self._state, np.concatenate([[version], np.ravel(mean), np.ravel(var), np.ravel(p)]))

    def _refit(self, prob, known, targets):
        self._gp = GridGP(self._shape, self._config)
        if known.any():
            self._gp.fit_grid(prob, known, rng=np.random.default_rng(self._config.seed))
        self.n_fits += 1
