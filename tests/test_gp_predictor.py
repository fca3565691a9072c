import numpy as np
from ticks import Ticker

from scenex_drake.core.gp import GpConfig, GridGP
from scenex_drake.systems.gp_predictor import GpPredictor
from scenex_drake.systems.messages import GridBelief

SHAPE = (6, 7)
CFG = GpConfig(length_scale=2.0, signal_var=1.0, noise_var=0.05)


def _reference(prob, known):
    gp = GridGP(SHAPE, CFG)
    gp.fit_grid(prob, known, rng=np.random.default_rng(CFG.seed))
    mean, var = gp.predict()
    return mean, var, gp.prob()


def test_prediction_matches_the_core_gp_and_updates_incrementally():
    gp = GpPredictor(SHAPE, CFG)
    ctx = gp.CreateDefaultContext()
    ticker = Ticker(gp, ctx, 0.01)
    prob = np.full(SHAPE, 0.5)
    known = np.zeros(SHAPE, bool)
    known[:, :3] = True
    prob[:, :3] = 0.1
    prob[2:4, 1:3] = 0.9
    gp.GetInputPort("coarse_grid").FixValue(ctx, GridBelief(prob.copy(), known.copy(), 0))
    ticker.tick()
    mean, var, p = _reference(prob, known)
    out = gp.GetOutputPort("prediction").Eval(ctx)
    np.testing.assert_allclose(out.mean, mean, atol=1e-9)
    np.testing.assert_allclose(out.variance, var, atol=1e-9)
    np.testing.assert_allclose(out.probability, p, atol=1e-9)
    assert out.version == 0
    # same version again: nothing recomputed
    ticker.tick()
    assert (gp.fit(ctx).n_fits, gp.fit(ctx).n_incremental) == (1, 0)
    # a clone taken now shares the fitted GP; updating the original must not change the clone
    clone = ctx.Clone()
    # one new measured cell (occupied) -> one rank-one update, equal to a refit
    prob[3, 5], known[3, 5] = 0.9, True
    gp.GetInputPort("coarse_grid").FixValue(ctx, GridBelief(prob.copy(), known.copy(), 1))
    ticker.tick()
    assert (gp.fit(ctx).n_fits, gp.fit(ctx).n_incremental) == (1, 1)
    mean, var, p = _reference(prob, known)
    out = gp.GetOutputPort("prediction").Eval(ctx)
    np.testing.assert_allclose(out.mean, mean, atol=1e-8)
    np.testing.assert_allclose(out.variance, var, atol=1e-8)
    assert out.probability[3, 5] > 0.5 and np.all(out.variance >= 0)
    assert gp.fit(clone).n_incremental == 0 and gp.fit(clone).version == 0
    assert gp.GetOutputPort("prediction").Eval(clone).version == 0
    assert gp.fit(clone).gp is not gp.fit(ctx).gp


def test_waits_for_a_grid():
    gp = GpPredictor(SHAPE, CFG)
    ctx = gp.CreateDefaultContext()
    gp.GetInputPort("coarse_grid").FixValue(ctx, GridBelief(np.full(SHAPE, 0.5), np.zeros(SHAPE, bool), -1))
    Ticker(gp, ctx, 0.01).tick(2)
    out = gp.GetOutputPort("prediction").Eval(ctx)
    assert out.version == -1 and gp.fit(ctx).n_fits == 0
    np.testing.assert_allclose(out.probability, 0.5)
    np.testing.assert_allclose(out.variance, CFG.signal_var)
