import numpy as np
import pytest

from scenex_drake.core.grid import GridSpec, expit, logit
from scenex_drake.systems.grid_estimator import GridEstimator


@pytest.fixture
def system():
    return GridEstimator(GridSpec((2, 3), 0.03, (0.1, 0.2)), factor=2)


def _vision_vector(est, logodds, known, ready=1.0):
    return np.concatenate([np.ravel(logodds), np.ravel(known).astype(float), [ready]])


def _step(est, ctx):
    ctx.SetDiscreteState(est.EvalUniquePeriodicDiscreteUpdate(ctx))


def test_waits_for_vision_then_initialises_both_grids(system):
    est = system
    ctx = est.CreateDefaultContext()
    nf = est.fine_spec.size
    lo = np.zeros(est.fine_spec.shape)
    known = np.zeros(est.fine_spec.shape, bool)
    known[:, :2] = True                       # fine columns 0-1 = coarse column 0 seen
    lo[:, :2] = logit(0.2)
    lo[0, 0] = logit(0.9)                     # an object in coarse cell (0, 0)
    est.get_input_port(1).FixValue(ctx, np.zeros(6))
    est.get_input_port(0).FixValue(ctx, _vision_vector(est, lo, known, ready=0.0))
    _step(est, ctx)
    assert est.GetOutputPort("grid_version").Eval(ctx)[0] == -1
    est.get_input_port(0).FixValue(ctx, _vision_vector(est, lo, known))
    _step(est, ctx)
    assert est.GetOutputPort("grid_version").Eval(ctx)[0] == 0
    coarse = est.GetOutputPort("coarse_grid").Eval(ctx)
    p, k = coarse[:6].reshape(2, 3), coarse[6:].reshape(2, 3)
    np.testing.assert_array_equal(k, [[1, 0, 0], [1, 0, 0]])
    # the default rule averages the block's evidence (one fine cell at 0.9, three at 0.2)
    assert p[0, 0] == pytest.approx(expit((logit(0.9) + 3 * logit(0.2)) / 4))
    assert p[1, 0] == pytest.approx(0.2) and p[0, 1] == 0.5
    fine = est.GetOutputPort("fine_grid").Eval(ctx)
    assert fine[:nf].reshape(est.fine_spec.shape)[0, 0] == pytest.approx(0.9)


def test_each_measurement_applied_once_to_coarse_cell_and_fine_block(system):
    est = system
    ctx = est.CreateDefaultContext()
    nf = est.fine_spec.size
    est.get_input_port(0).FixValue(ctx, _vision_vector(est, np.zeros(nf), np.zeros(nf)))
    est.get_input_port(1).FixValue(ctx, np.zeros(6))
    _step(est, ctx)
    # seq 1: contact in coarse cell (1, 2) with P(z|occ)=0.9, P(z|emp)=0.2
    est.get_input_port(1).FixValue(ctx, np.array([1, 1, 2, 1, 0.9, 0.2]))
    _step(est, ctx)
    _step(est, ctx)                           # same seq again: no double counting
    coarse = est.GetOutputPort("coarse_grid").Eval(ctx)
    assert coarse[5] == pytest.approx(0.9 / 1.1)
    assert coarse[6:].sum() == 1
    fine = est.GetOutputPort("fine_grid").Eval(ctx)
    pf, kf = fine[:nf].reshape(4, 6), fine[nf:].reshape(4, 6)
    np.testing.assert_allclose(pf[2:4, 4:6], 0.9 / 1.1)
    assert kf.sum() == 4 and kf[2:4, 4:6].all()
    assert est.GetOutputPort("grid_version").Eval(ctx)[0] == 1
    g = est.grids_from_context(ctx)
    assert g.coarse.prob()[1, 2] == pytest.approx(0.9 / 1.1)
