"""GridGP (core/gp/) against a naive dense implementation of Eqs. 4-7."""

import numpy as np
import pytest

from scenex_drake.core.gp import (
    GpConfig,
    GridGP,
    learn_hyperparameters,
    log_marginal_likelihood,
    probit,
    targets_from_probabilities,
)
from scenex_drake.errors import ScenexError


def cells(shape):
    r, c = np.divmod(np.arange(shape[0] * shape[1]), shape[1])
    return np.column_stack([r, c]).astype(float)


def se_formula(pa, pb, ell, s2):
    d2 = ((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1)
    return s2 * np.exp(-d2 / (2 * ell * ell))


def nn_formula(pa, pb, shape, b, w, s2):
    """Rasmussen & Williams Eq. 4.29 with x~ = (1, row - row0, col - col0), S = diag(b^2, w^2, w^2)."""
    centre = (np.array(shape, dtype=float) - 1) / 2
    xa = np.column_stack([np.ones(len(pa)), pa - centre])
    xb = np.column_stack([np.ones(len(pb)), pb - centre])
    s = np.diag([b * b, w * w, w * w])
    num = 2 * xa @ s @ xb.T
    qa = 1 + 2 * np.einsum("ij,jk,ik->i", xa, s, xa)
    qb = 1 + 2 * np.einsum("ij,jk,ik->i", xb, s, xb)
    return s2 * 2 / np.pi * np.arcsin(num / np.sqrt(np.outer(qa, qb)))


def dense_posterior(shape, config, idx, y):
    """Eqs. 4-5 written out with numpy.linalg.solve: latent mean and variance of every cell."""
    p = cells(shape)
    if config.kernel == "se":
        k = lambda a, b: se_formula(a, b, config.length_scale, config.signal_var)  # noqa: E731
    else:
        k = lambda a, b: nn_formula(a, b, shape, config.nn_bias_std, config.nn_weight_std,  # noqa: E731
                                    config.signal_var)
    x = p[idx]
    a = k(x, x) + (config.noise_var + config.jitter) * np.eye(len(idx))
    ks = k(p, x)
    mean = ks @ np.linalg.solve(a, y)
    var = np.array([k(p[i:i + 1], p[i:i + 1])[0, 0] for i in range(len(p))]) - \
        np.einsum("ij,ji->i", ks, np.linalg.solve(a, ks.T))
    return mean.reshape(shape), var.reshape(shape)


def blob_map(shape, seed=0):
    """Bool map with three discs, for targets with spatial structure."""
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[: shape[0], : shape[1]]
    occ = np.zeros(shape, dtype=bool)
    for _ in range(3):
        cr, cc, rad = rng.uniform(0, shape[0]), rng.uniform(0, shape[1]), rng.uniform(1.5, 3.5)
        occ |= (r - cr) ** 2 + (c - cc) ** 2 <= rad ** 2
    return occ


@pytest.mark.parametrize("kernel", ["se", "nn"])
def test_fit_matches_dense_eqs_4_5(kernel):
    shape = (9, 11)
    rng = np.random.default_rng(1)
    config = GpConfig(kernel=kernel, length_scale=2.0, signal_var=1.3, noise_var=0.05)
    idx = rng.choice(99, 40, replace=False)
    y = rng.normal(size=40)
    gp = GridGP(shape, config)
    gp.fit(idx, y)
    mean, var = gp.predict()
    ref_mean, ref_var = dense_posterior(shape, config, idx, y)
    assert gp.n_train == 40
    np.testing.assert_allclose(mean, ref_mean, atol=1e-9, rtol=0)
    np.testing.assert_allclose(var, ref_var, atol=1e-9, rtol=0)
    # far from all data the SE prediction would be the prior; here every cell is near data
    assert var.max() < config.signal_var


def test_kronecker_full_grid_matches_dense():
    shape = (8, 10)
    rng = np.random.default_rng(2)
    config = GpConfig(length_scale=1.7, signal_var=0.8, noise_var=0.2)
    y = np.where(blob_map(shape).ravel(), 1.0, -1.0) + 0.1 * rng.normal(size=80)
    perm = rng.permutation(80)                 # cell order must not matter
    gp = GridGP(shape, config)
    gp.fit(perm, y[perm])
    assert gp._kron is not None                # the Kronecker path was taken
    mean, var = gp.predict()
    ref_mean, ref_var = dense_posterior(shape, config, np.arange(80), y)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-9, rtol=0)
    np.testing.assert_allclose(var, ref_var, atol=1e-9, rtol=0)
    # a new target for a cell of the full grid: only the mean moves, exactly as a refit
    gp.add_measurement(17, 3.0)
    y[17] = 3.0
    ref_mean, ref_var = dense_posterior(shape, config, np.arange(80), y)
    mean, var = gp.predict()
    np.testing.assert_allclose(mean, ref_mean, atol=1e-9, rtol=0)
    np.testing.assert_allclose(var, ref_var, atol=1e-9, rtol=0)


@pytest.mark.parametrize("kernel", ["se", "nn"])
def test_incremental_sequence_equals_refit(kernel):
    shape = (12, 13)
    n = shape[0] * shape[1]
    rng = np.random.default_rng(3)
    config = GpConfig(kernel=kernel, length_scale=2.5, noise_var=0.1)
    idx = rng.choice(n, 60, replace=False)
    y = rng.choice([-1.0, 1.0], 60)
    gp = GridGP(shape, config)
    gp.fit(idx, y)
    new = rng.choice(np.setdiff1d(np.arange(n), idx), 30, replace=False)
    new_y = rng.choice([-1.0, 1.0], 30)
    for i, yi in zip(new, new_y):
        gp.add_measurement(i, yi)
    gp.add_measurement(idx[5], -y[5])          # new target for a camera cell
    gp.add_measurement(new[2], -new_y[2])      # and for a measured cell
    all_idx = np.concatenate([idx, new])
    all_y = np.concatenate([y, new_y])
    all_y[5], all_y[60 + 2] = -y[5], -new_y[2]
    assert gp.n_train == 90
    ref = GridGP(shape, config)
    ref.fit(all_idx, all_y)
    for a, b in zip(gp.predict(), ref.predict()):
        np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)
    ref_mean, ref_var = dense_posterior(shape, config, all_idx, all_y)
    np.testing.assert_allclose(gp.predict()[0], ref_mean, atol=1e-9, rtol=0)
    np.testing.assert_allclose(gp.predict()[1], ref_var, atol=1e-9, rtol=0)


@pytest.mark.parametrize("kernel", ["se", "nn"])
def test_cap_replaces_a_camera_sample_and_stays_exact(kernel):
    shape = (10, 10)
    config = GpConfig(kernel=kernel, n_train=25, length_scale=2.0)
    prob = np.where(blob_map(shape, 1), 0.9, 0.2)
    known = np.zeros(shape, dtype=bool)
    known[:, :6] = True                          # 60 known cells, 25 drawn
    gp = GridGP(shape, config)
    drawn = gp.fit_grid(prob, known)
    assert drawn.size == 25 and gp.n_train == 25
    measured = np.flatnonzero(~known.ravel())[:10]
    for i in measured:
        gp.add_measurement(i, 1.0)
    assert gp.n_train == 25                       # the cap holds
    assert set(measured) <= set(gp.train_idx)     # measured cells are never dropped
    assert len(set(drawn) & set(gp.train_idx)) == 15
    ref_mean, ref_var = dense_posterior(shape, config, gp.train_idx, gp.train_y)
    mean, var = gp.predict()
    np.testing.assert_allclose(mean, ref_mean, atol=1e-9, rtol=0)
    np.testing.assert_allclose(var, ref_var, atol=1e-9, rtol=0)
    gp.refit()                                    # same cells, from scratch: same posterior
    assert gp.n_train == 25
    np.testing.assert_allclose(gp.predict()[0], ref_mean, atol=1e-9, rtol=0)
    np.testing.assert_allclose(gp.predict()[1], ref_var, atol=1e-9, rtol=0)


def test_matches_scikit_learn():
    sk = pytest.importorskip("sklearn.gaussian_process")
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel
    shape = (15, 15)
    rng = np.random.default_rng(5)
    config = GpConfig(length_scale=2.5, signal_var=1.0, noise_var=0.1)
    idx = rng.choice(225, 120, replace=False)
    y = np.where(blob_map(shape, 2).ravel()[idx], 1.0, -1.0)
    gp = GridGP(shape, config)
    gp.fit(idx, y)
    mean, var = gp.predict()
    gpr = sk.GaussianProcessRegressor(ConstantKernel(1.0, "fixed") * RBF(2.5, "fixed"), alpha=config.diag_var,
                                      optimizer=None, normalize_y=False).fit(cells(shape)[idx], y)
    m2, s2 = gpr.predict(cells(shape), return_std=True)
    np.testing.assert_allclose(mean.ravel(), m2, atol=1e-9, rtol=0)
    np.testing.assert_allclose(var.ravel(), s2 ** 2, atol=1e-9, rtol=0)


def test_nn_prior_variance_is_the_formula():
    shape = (5, 7)
    config = GpConfig(kernel="nn", nn_bias_std=0.5, nn_weight_std=0.4, signal_var=2.0)
    gp = GridGP(shape, config)                   # unfitted: the prior
    _, var = gp.predict()
    # cell (0, 0): x~ = (1, -2, -3); x~'S x~ = 0.25 + 0.16 * 13 = 2.33
    q = 2 * 2.33
    assert var[0, 0] == pytest.approx(2.0 * 2 / np.pi * np.arcsin(q / (1 + q)), abs=1e-12)
    # centre cell (2, 3): x~'S x~ = 0.25
    assert var[2, 3] == pytest.approx(2.0 * 2 / np.pi * np.arcsin(0.5 / 1.5), abs=1e-12)
    np.testing.assert_allclose(gp.prob(), 0.5)


def test_probit_values_and_squash():
    assert probit(0.0) == 0.5
    assert probit(1.0) == pytest.approx(0.8413447460685429, abs=1e-15)
    assert probit(-1.0) == pytest.approx(0.15865525393145707, abs=1e-15)
    assert probit(1.96) == pytest.approx(0.9750021048517795, abs=1e-15)
    shape = (6, 6)
    gp = GridGP(shape, GpConfig())
    gp.fit([0, 7, 35], [1.0, -1.0, 1.0])
    mean, var = gp.predict()
    np.testing.assert_allclose(gp.prob(), probit(mean), atol=0)     # Eq. 7 on the mean only
    mod = GridGP(shape, GpConfig(squash="moderated"))
    mod.fit([0, 7, 35], [1.0, -1.0, 1.0])
    np.testing.assert_allclose(mod.prob(), probit(mean / np.sqrt(1 + var)), atol=1e-15)


def test_targets_from_probabilities():
    p = np.array([0.001, 0.3, 0.5, 0.7, 0.999])
    np.testing.assert_array_equal(targets_from_probabilities(p, GpConfig()), [-1, -1, 0, 1, 1])
    t = targets_from_probabilities(p, GpConfig(target="probit", target_clip=0.01))
    np.testing.assert_allclose(t, [-2.3263478740408408, -0.5244005127080407, 0.0, 0.5244005127080407,
                                   2.3263478740408408], atol=1e-12)


def test_variance_is_never_negative():
    # every cell observed with no noise but the jitter: exact variance is ~1e-8, rounding could go below 0
    shape = (10, 10)
    config = GpConfig(noise_var=0.0, jitter=1e-8, length_scale=1.5)
    y = np.where(blob_map(shape, 3).ravel(), 1.0, -1.0)
    for idx in (np.arange(100), np.arange(0, 100, 2)):
        gp = GridGP(shape, config)
        gp.fit(idx, y[idx])
        _, var = gp.predict()
        assert var.min() >= 0.0
        assert var.ravel()[idx].max() < 2e-8                  # at training cells: at most the diagonal term
    # badly conditioned (diagonal term 1e-10, l = 3): rounding drives some raw variances below zero
    gp = GridGP(shape, GpConfig(noise_var=0.0, jitter=1e-10, length_scale=3.0))
    gp.fit(np.arange(0, 100, 2), y[::2])
    _, var = gp.predict()
    assert var.min() >= 0.0 and var.max() <= 1.0 + 1e-9
    far = GridGP((40, 40), GpConfig(length_scale=1.0, noise_var=0.1))
    far.fit([0], [1.0])
    _, var = far.predict()
    assert var[39, 39] == pytest.approx(1.0, abs=1e-12)       # far from data: the prior variance
    assert var[0, 0] == pytest.approx(1.0 - 1.0 / 1.1, abs=1e-6)  # s2 - s2^2 / (s2 + noise + jitter)


def test_lml_gradient_matches_finite_differences():
    shape = (8, 8)
    rng = np.random.default_rng(6)
    idx = rng.choice(64, 30, replace=False)
    y = np.where(blob_map(shape, 4).ravel()[idx], 1.0, -1.0)
    config = GpConfig(length_scale=2.2, signal_var=0.7, noise_var=0.3)
    _, grad = log_marginal_likelihood(shape, idx, y, config, return_grad=True)
    names = ("length_scale", "signal_var", "noise_var")
    h = 1e-6
    for name, g in zip(names, grad):
        v = getattr(config, name)
        up = log_marginal_likelihood(shape, idx, y, GpConfig(**{**_fields(config), name: v * np.exp(h)}))
        dn = log_marginal_likelihood(shape, idx, y, GpConfig(**{**_fields(config), name: v * np.exp(-h)}))
        assert g == pytest.approx((up - dn) / (2 * h), rel=1e-5, abs=1e-7)


def _fields(config):
    return {k: getattr(config, k) for k in config.__dataclass_fields__}


@pytest.mark.parametrize("kernel", ["se", "nn"])
def test_learning_stays_in_bounds_and_raises_lml(kernel):
    shape = (14, 14)
    occ = blob_map(shape, 5)
    rng = np.random.default_rng(7)
    idx = np.sort(rng.choice(196, 90, replace=False))
    y = np.where(occ.ravel()[idx], 1.0, -1.0)
    bounds = {"length_scale": (0.8, 6.0), "signal_var": (0.2, 5.0), "noise_var": (0.01, 0.5),
              "nn_bias_std": (0.1, 5.0), "nn_weight_std": (0.05, 2.0)}
    start = GpConfig(kernel=kernel, length_scale=5.0, signal_var=3.0, noise_var=0.4, nn_bias_std=3.0,
                     nn_weight_std=1.5, learn=True, bounds=bounds)
    learnt = learn_hyperparameters(shape, idx, y, start)
    for name, (lo, hi) in bounds.items():
        assert lo <= getattr(learnt, name) <= hi, name
    before = log_marginal_likelihood(shape, idx, y, start)
    after = log_marginal_likelihood(shape, idx, y, learnt)
    assert after > before + 1.0
    gp = GridGP(shape, start)                  # learn=True: fit learns first, then conditions
    gp.fit(idx, y)
    assert gp.config.learn is False and gp.config.signal_var == pytest.approx(learnt.signal_var, rel=1e-9)
    ref_mean, _ = dense_posterior(shape, gp.config, idx, y)
    np.testing.assert_allclose(gp.predict()[0], ref_mean, atol=1e-9, rtol=0)


@pytest.mark.parametrize("kwargs, field", [
    ({"length_scale": -1.0}, "length_scale"),
    ({"length_scale": 0.0}, "length_scale"),
    ({"kernel": "matern"}, "kernel"),
    ({"signal_var": float("nan")}, "signal_var"),
    ({"noise_var": -0.1}, "noise_var"),
    ({"n_train": 0}, "n_train"),
    ({"target": "logit"}, "target"),
    ({"bounds": {"length_scale": (5.0, 1.0)}}, "bounds"),
    ({"bounds": {"colour": (1.0, 2.0)}}, "bounds"),
])
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ScenexError, match=field):
        GpConfig(**kwargs)


def test_bad_fit_input():
    gp = GridGP((4, 4), GpConfig())
    with pytest.raises(ScenexError, match="repeated"):
        gp.fit([1, 1], [0.0, 1.0])
    with pytest.raises(ScenexError, match="train_idx"):
        gp.fit([16], [1.0])
    with pytest.raises(ScenexError, match="shape"):
        gp.fit_grid(np.full((3, 3), 0.5), np.ones((3, 3), bool))


def test_fit_grid_sampling_is_seeded():
    shape = (20, 20)
    prob = np.where(blob_map(shape, 6), 0.8, 0.3)
    known = np.zeros(shape, dtype=bool)
    known[:, :12] = True
    config = GpConfig(n_train=50, seed=11)
    a = GridGP(shape, config).fit_grid(prob, known)
    b = GridGP(shape, config).fit_grid(prob, known)
    c = GridGP(shape, GpConfig(n_train=50, seed=12)).fit_grid(prob, known)
    d = GridGP(shape, config).fit_grid(prob, known, rng=np.random.default_rng(5))
    e = GridGP(shape, config).fit_grid(prob, known, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(d, e)
    assert not np.array_equal(a, c) and not np.array_equal(a, d)
    assert a.size == 50 and np.unique(a).size == 50 and known.ravel()[a].all()
    gp = GridGP(shape, GpConfig())                 # no cap: every known cell
    assert gp.fit_grid(prob, known).size == 240 and gp.n_train == 240
    np.testing.assert_array_equal(gp.train_y, np.sign(prob.ravel()[gp.train_idx] - 0.5))
