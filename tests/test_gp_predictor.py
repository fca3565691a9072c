import numpy as np

from scenex_drake.core.gp import GpConfig, GridGP
from scenex_drake.systems.gp_predictor import GpPredictor

SHAPE = (6, 7)
CFG = GpConfig(length_scale=2.0, signal_var=1.0, noise_var=0.05)


def _grid(prob, known):
    return np.concatenate([prob.ravel(), known.ravel().astype(float)])


def _step(sys_, ctx):
    ctx.SetDiscreteState(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))


def _reference(prob, known):
    gp = GridGP(SHAPE, CFG)
    gp.fit_grid(prob, known, rng=np.random.default_rng(CFG.seed))
    mean, var = gp.predict()
    return np.ravel(mean), np.ravel(var), np.ravel(gp.prob())


def test_prediction_matches_the_core_gp_and_updates_incrementally():
    gp = GpPredictor(SHAPE, CFG)
    ctx = gp.CreateDefaultContext()
    prob = np.full(SHAPE, 0.5)
    known = np.zeros(SHAPE, bool)
    known[:, :3] = True
    prob[:, :3] = 0.1
    prob[2:4, 1:3] = 0.9
    gp.GetInputPort("coarse_grid").FixValue(ctx, _grid(prob, known))
    gp.GetInputPort("grid_version").FixValue(ctx, [0.0])
    _step(gp, ctx)
    mean, var, p = _reference(prob, known)
    np.testing.assert_allclose(gp.GetOutputPort("gp_mean").Eval(ctx), mean, atol=1e-9)
    np.testing.assert_allclose(gp.GetOutputPort("gp_variance").Eval(ctx), var, atol=1e-9)
    np.testing.assert_allclose(gp.GetOutputPort("gp_probability").Eval(ctx), p, atol=1e-9)
    assert gp.GetOutputPort("gp_version").Eval(ctx)[0] == 0
    # same version again: nothing recomputed
    _step(gp, ctx)
    assert gp.n_fits == 1 and gp.n_incremental == 0
    # one new measured cell (occupied) -> one rank-one update, equal to a refit
    prob[3, 5], known[3, 5] = 0.9, True
    gp.GetInputPort("coarse_grid").FixValue(ctx, _grid(prob, known))
    gp.GetInputPort("grid_version").FixValue(ctx, [1.0])
    _step(gp, ctx)
    assert gp.n_fits == 1 and gp.n_incremental == 1
    mean, var, p = _reference(prob, known)
    np.testing.assert_allclose(gp.GetOutputPort("gp_mean").Eval(ctx), mean, atol=1e-8)
    np.testing.assert_allclose(gp.GetOutputPort("gp_variance").Eval(ctx), var, atol=1e-8)
    assert gp.GetOutputPort("gp_probability").Eval(ctx)[3 * 7 + 5] > 0.5
    assert np.all(gp.GetOutputPort("gp_variance").Eval(ctx) >= 0)


def test_waits_for_a_grid():
    gp = GpPredictor(SHAPE, CFG)
    ctx = gp.CreateDefaultContext()
    gp.GetInputPort("coarse_grid").FixValue(ctx, _grid(np.full(SHAPE, 0.5), np.zeros(SHAPE, bool)))
    gp.GetInputPort("grid_version").FixValue(ctx, [-1.0])
    _step(gp, ctx)
    assert gp.GetOutputPort("gp_version").Eval(ctx)[0] == -1
    np.testing.assert_allclose(gp.GetOutputPort("gp_probability").Eval(ctx), 0.5)
