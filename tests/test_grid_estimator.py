import numpy as np
import pytest

from scenex_drake.core.grid import GridSpec, expit, logit
from scenex_drake.errors import ScenexError
from scenex_drake.systems.grid_estimator import GridEstimator
from scenex_drake.systems.messages import HapticMeasurement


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
    lo = np.zeros(est.fine_spec.shape)
    known = np.zeros(est.fine_spec.shape, bool)
    known[:, :2] = True                       # fine columns 0-1 = coarse column 0 seen
    lo[:, :2] = logit(0.2)
    lo[0, 0] = logit(0.9)                     # an object in coarse cell (0, 0)
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement())
    est.GetInputPort("vision_grid").FixValue(ctx, _vision_vector(est, lo, known, ready=0.0))
    _step(est, ctx)
    assert est.GetOutputPort("coarse_grid").Eval(ctx).version == -1
    est.GetInputPort("vision_grid").FixValue(ctx, _vision_vector(est, lo, known))
    _step(est, ctx)
    coarse = est.GetOutputPort("coarse_grid").Eval(ctx)
    assert coarse.version == 0 and coarse.ready
    p, k = coarse.prob, coarse.known
    np.testing.assert_array_equal(k, [[1, 0, 0], [1, 0, 0]])
    # the default rule averages the block's evidence (one fine cell at 0.9, three at 0.2)
    assert p[0, 0] == pytest.approx(expit((logit(0.9) + 3 * logit(0.2)) / 4))
    assert p[1, 0] == pytest.approx(0.2) and p[0, 1] == 0.5
    fine = est.GetOutputPort("fine_grid").Eval(ctx)
    assert fine.prob[0, 0] == pytest.approx(0.9) and fine.known.sum() == 8


def test_each_measurement_applied_once_to_coarse_cell_and_fine_block(system):
    est = system
    ctx = est.CreateDefaultContext()
    nf = est.fine_spec.size
    est.GetInputPort("vision_grid").FixValue(ctx, _vision_vector(est, np.zeros(nf), np.zeros(nf)))
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement())
    _step(est, ctx)
    # seq 1: contact in coarse cell (1, 2) with P(z|occ)=0.9, P(z|emp)=0.2
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(1, (1, 2), True, np.log(0.9), np.log(0.2)))
    _step(est, ctx)
    _step(est, ctx)                           # same seq again: no double counting
    coarse = est.GetOutputPort("coarse_grid").Eval(ctx)
    assert coarse.prob[1, 2] == pytest.approx(0.9 / 1.1)
    assert coarse.known.sum() == 1 and coarse.version == 1
    fine = est.GetOutputPort("fine_grid").Eval(ctx)
    np.testing.assert_allclose(fine.prob[2:4, 4:6], 0.9 / 1.1)
    assert fine.known.sum() == 4 and fine.known[2:4, 4:6].all()
    # a no-contact measurement lowers the cell: a dropped no-contact update would fail here
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(2, (1, 2), False, np.log(0.1), np.log(0.8)))
    _step(est, ctx)
    coarse = est.GetOutputPort("coarse_grid").Eval(ctx)
    assert coarse.prob[1, 2] == pytest.approx(0.9 * 0.1 / (0.9 * 0.1 + 0.2 * 0.8))
    # a hard press with both likelihoods underflowed in linear space is still a finite update
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(3, (0, 0), True, -1e-3, -2000.0))
    _step(est, ctx)
    assert est.GetOutputPort("coarse_grid").Eval(ctx).prob[0, 0] >= 0.998  # capped at L_MAX
    g = est.grids_from_context(ctx)
    assert g.coarse.prob()[1, 2] == pytest.approx(0.36)


def test_a_hard_contact_counts_log_one_over_p_misplaced_and_a_no_contact_is_untouched():
    est = GridEstimator(GridSpec((2, 3), 0.03, (0.1, 0.2)), factor=2, p_misplaced=0.2)
    ctx = est.CreateDefaultContext()
    nf = est.fine_spec.size
    est.GetInputPort("vision_grid").FixValue(ctx, _vision_vector(est, np.zeros(nf), np.zeros(nf)))
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement())
    _step(est, ctx)
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(1, (0, 0), True, -3.3, -625.0))
    _step(est, ctx)
    # odds 1 : 0.2 -> 5/6, in the coarse cell and its fine block
    assert est.GetOutputPort("coarse_grid").Eval(ctx).prob[0, 0] == pytest.approx(5 / 6)
    np.testing.assert_allclose(est.GetOutputPort("fine_grid").Eval(ctx).prob[0:2, 0:2], 5 / 6)
    # a second contact in the same cell: odds 25 -> 25/26
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(2, (0, 0), True, -3.3, -40.0))
    _step(est, ctx)
    assert est.GetOutputPort("coarse_grid").Eval(ctx).prob[0, 0] == pytest.approx(25 / 26, rel=1e-9)
    # a no-contact keeps the detector's ratio: P(z|occ) = 0.1, P(z|emp) = 0.8
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(3, (1, 2), False, np.log(0.1), np.log(0.8)))
    _step(est, ctx)
    assert est.GetOutputPort("coarse_grid").Eval(ctx).prob[1, 2] == pytest.approx(0.1 / 0.9)
    with pytest.raises(ScenexError, match="misplaced contact"):
        GridEstimator(GridSpec((2, 3), 0.03, (0.1, 0.2)), factor=2, p_misplaced=1.0)


def test_an_underflowed_likelihood_is_the_strongest_evidence_not_none(system):
    est = system                                      # p_misplaced 0: the detector's ratio as it is
    ctx = est.CreateDefaultContext()
    nf = est.fine_spec.size
    est.GetInputPort("vision_grid").FixValue(ctx, _vision_vector(est, np.zeros(nf), np.zeros(nf)))
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement())
    _step(est, ctx)
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(1, (0, 0), True, -3.3, -np.inf))
    _step(est, ctx)
    assert est.GetOutputPort("coarse_grid").Eval(ctx).prob[0, 0] == pytest.approx(expit(6.9), abs=1e-4)
    est.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(2, (1, 1), False, -np.inf, -np.inf))
    _step(est, ctx)
    coarse = est.GetOutputPort("coarse_grid").Eval(ctx)
    assert coarse.prob[1, 1] == 0.5 and coarse.known[1, 1]   # both underflowed: measured, no evidence
