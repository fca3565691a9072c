"""GpPredictor: the GP prediction of the planning grid (Eqs. 4-7), recomputed on change."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from scenex_drake.core.gp import GpConfig, GridGP, targets_from_probabilities
from scenex_drake.systems.messages import GpPrediction, GridBelief, Shared, abstract_port_model


@dataclass(frozen=True)
class GpFit:
    """The GP conditioned on a grid version (abstract state, in a :class:`Shared` box).

    Attributes:
        gp: the fitted GridGP (never changed in place once stored), or None.
        version: grid version it reflects (-1: none).
        known, targets: the known mask and GP targets it was conditioned on.
        n_fits, n_incremental: full fits and one-cell updates so far.
    """

    gp: GridGP | None = None
    version: int = -1
    known: np.ndarray | None = None
    targets: np.ndarray | None = None
    n_fits: int = 0
    n_incremental: int = 0
    relooks: int = 0


class GpPredictor(LeafSystem):
    """GP mean, occupancy probability and variance of the planning grid.

    The prediction is recomputed only when the grid's version (or its re-look
    count: a re-look changes cells without a measurement) advances. After
    the first fit, newly measured cells are added to the GP one at a time
    (rank-one updates, ``GridGP.add_measurement``) instead of refitting; the
    fitted GP lives in the Context (abstract state), so contexts can be
    cloned and simulated side by side.

    Input ports:
        coarse_grid: GridBelief of the planning grid.

    Output ports:
        prediction: GpPrediction (mean, variance, P(occ), the version it reflects).

    State: discrete [version | mean (N) | variance (N) | P(occ) (N) | relooks]; abstract
    Shared(GpFit).
    """

    def __init__(self, shape: tuple[int, int], config: GpConfig = GpConfig(), update_period: float = 0.01):
        super().__init__()
        self.set_name("gp_predictor")
        self._shape = (int(shape[0]), int(shape[1]))
        self._config = config
        n = self._n = self._shape[0] * self._shape[1]
        self._state = self.DeclareDiscreteState(
            np.concatenate([[-1.0], np.zeros(n), np.full(n, config.signal_var), 0.5 * np.ones(n), [0.0]]))
        self._fit = self.DeclareAbstractState(abstract_port_model(Shared(GpFit())))
        self._grid = self.DeclareAbstractInputPort("coarse_grid", abstract_port_model(GridBelief()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(update_period, 0.0, self._update)
        self.DeclareAbstractOutputPort("prediction", lambda: abstract_port_model(GpPrediction()),
                                       self._calc_prediction,
                                       prerequisites_of_calc={self.discrete_state_ticket(self._state)})

    def fit(self, context) -> GpFit:
        """The GP state held in ``context`` (counters ``n_fits``, ``n_incremental``)."""
        return context.get_abstract_state(self._fit).get_value().value

    def _update(self, context, state):
        grid: GridBelief = self._grid.Eval(context)
        fit = self.fit(context)
        if grid.version < 0 or (grid.version <= fit.version and grid.relooks <= fit.relooks):
            return EventStatus.DidNothing()
        prob, known = grid.prob, grid.known
        targets = targets_from_probabilities(prob, self._config)
        # a re-look can make known cells unknown again: a rank-one update cannot remove one, refit
        if fit.gp is None or not known.any() or (fit.known is not None and (fit.known & ~known).any()):
            gp = GridGP(self._shape, self._config)
            if known.any():
                gp.fit_grid(prob, known, rng=np.random.default_rng(self._config.seed))
            fit = GpFit(gp, grid.version, known, targets, fit.n_fits + 1, fit.n_incremental, grid.relooks)
        else:
            gp = copy.deepcopy(fit.gp)  # other contexts may share the stored one
            changed = known & (~fit.known | (targets != fit.targets))
            for idx in np.flatnonzero(changed):
                gp.add_measurement(int(idx), float(targets.flat[idx]))
            fit = GpFit(gp, grid.version, known, targets, fit.n_fits, fit.n_incremental + int(changed.sum()),
                        grid.relooks)
        if known.any():
            mean, var = gp.predict()
            p = gp.prob()
        else:
            mean, var, p = np.zeros(self._n), np.full(self._n, self._config.signal_var), np.full(self._n, 0.5)
        state.get_mutable_abstract_state(self._fit).set_value(Shared(fit))
        state.get_mutable_discrete_state(self._state).set_value(
            np.concatenate([[grid.version], np.ravel(mean), np.ravel(var), np.ravel(p), [grid.relooks]]))
        return EventStatus.Succeeded()

    def _calc_prediction(self, context, output):
        x = context.get_discrete_state(self._state).get_value()
        n, shape = self._n, self._shape
        output.set_value(GpPrediction(mean=x[1:1 + n].reshape(shape), variance=x[1 + n:1 + 2 * n].reshape(shape),
                                      probability=x[1 + 2 * n:1 + 3 * n].reshape(shape), version=int(x[0]),
                                      relooks=int(x[-1])))
