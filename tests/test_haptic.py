"""Haptic sensor model: noise profile, Eq. 1, threshold, Eq. 3 likelihoods."""

import numpy as np
import pytest

from scenex_drake.core.grid import GridSpec, OccupancyGrid
from scenex_drake.core.haptic import (
    HapticConfig,
    NoiseProfile,
    charged_contact_logodds,
    detect,
    likelihoods,
    log_likelihoods,
    mahalanobis,
    mahalanobis_cholesky,
    mahalanobis_one,
    profile_threshold,
    threshold,
)
from scenex_drake.errors import ScenexError


def test_few_frames_give_diagonal_sample_variance():
    rng = np.random.default_rng(1)
    frames = rng.normal(3.0, 2.0, size=(50, 84))
    prof = NoiseProfile.fit(frames)
    assert prof.shrinkage == 1.0 and prof.diagonal
    np.testing.assert_allclose(prof.mean, frames.mean(axis=0))
    np.testing.assert_allclose(np.diag(prof.cov), frames.var(axis=0, ddof=1))
    assert np.count_nonzero(prof.cov - np.diag(np.diag(prof.cov))) == 0


def test_many_correlated_frames_keep_correlation_with_small_shrinkage():
    rng = np.random.default_rng(2)
    cov = np.array([[4.0, 0.8 * 2 * 3, 0.0], [0.8 * 2 * 3, 9.0, 0.0], [0.0, 0.0, 1.0]])
    frames = rng.multivariate_normal([1.0, 2.0, 3.0], cov, size=3000)
    prof = NoiseProfile.fit(frames)
    assert prof.shrinkage < 0.05
    corr = prof.cov[0, 1] / np.sqrt(prof.cov[0, 0] * prof.cov[1, 1])
    assert corr == pytest.approx(0.8, abs=0.02)
    np.testing.assert_allclose(prof.chol @ prof.chol.T, prof.cov, atol=1e-12)
    # a fixed intensity scales the sample correlation by exactly 1 - lambda
    half = NoiseProfile.fit(frames, HapticConfig(shrinkage=0.5))
    raw = np.corrcoef(frames.T)[0, 1]
    got = half.cov[0, 1] / np.sqrt(half.cov[0, 0] * half.cov[1, 1])
    assert got == pytest.approx(0.5 * raw, rel=1e-9)


def test_constant_taxel_is_floored_not_singular():
    rng = np.random.default_rng(3)
    frames = rng.normal(0.0, 1.0, size=(40, 5))
    frames[:, 2] = 7.0
    prof = NoiseProfile.fit(frames)
    assert np.all(np.isfinite(prof.chol))
    assert prof.cov[2, 2] > 0
    # any change of the noise-free taxel is a huge outlier
    h = prof.mean.copy()
    h[2] += 1.0
    assert mahalanobis(h, prof) > 500.0


def test_mahalanobis_known_values_and_vectorised():
    diag = NoiseProfile.from_cholesky([0.0, 0.0], np.diag([2.0, 3.0]), n_frames=100)
    assert mahalanobis([2.0, 3.0], diag) == pytest.approx(np.sqrt(2.0))
    full = NoiseProfile.from_cholesky([1.0, -1.0], np.linalg.cholesky([[2.0, 1.0], [1.0, 2.0]]), 100, 0.0)
    # (h - mu) = (1, 1); Sigma^-1 = [[2, -1], [-1, 2]] / 3 -> d^2 = 2/3
    assert mahalanobis([2.0, 0.0], full) == pytest.approx(np.sqrt(2.0 / 3.0))
    rng = np.random.default_rng(4)
    hs = rng.normal(size=(7, 2))
    batch = mahalanobis(hs, full)
    one_by_one = [np.sqrt((h - full.mean) @ np.linalg.solve(full.cov, h - full.mean)) for h in hs]
    np.testing.assert_allclose(batch, one_by_one, rtol=1e-12)
    with pytest.raises(ScenexError, match="taxels"):
        mahalanobis(np.zeros(3), full)


def test_threshold_is_the_chi_square_quantile():
    # MODEL_FACTS sec. 4 table: chi2_0.999(84) = 129.80, chi2_0.999(1) = 10.83
    assert threshold(84) ** 2 == pytest.approx(129.80, abs=0.01)
    assert threshold(1) == pytest.approx(3.291, abs=1e-3)
    assert threshold(78, 0.99) ** 2 == pytest.approx(109.96, abs=0.01)
    # estimated profiles need a wider threshold, converging to chi2 as N grows
    assert threshold(84, n_frames=50) > threshold(84, n_frames=200) > threshold(84)
    assert threshold(84, n_frames=10**6) == pytest.approx(threshold(84), rel=1e-4)
    assert threshold(6, n_frames=10**6, diagonal=False) == pytest.approx(threshold(6), rel=1e-3)


def test_false_alarm_rate_of_a_calibrated_pad():
    rng = np.random.default_rng(5)
    k, n_cal = 84, 50
    prof = NoiseProfile.fit(rng.normal(10.0, 3.0, size=(n_cal, k)))
    d = mahalanobis(rng.normal(10.0, 3.0, size=(20000, k)), prof)
    phi = profile_threshold(prof)
    corrected = detect(d, phi).mean()
    naive = detect(d, threshold(k)).mean()
    assert corrected <= 0.003
    assert naive > corrected
    # an 8-sigma bump on 3 taxels is detected
    h = rng.normal(10.0, 3.0, size=(200, k))
    h[:, 40:43] += 24.0
    assert detect(mahalanobis(h, prof), phi).mean() >= 0.99


def test_likelihoods_feed_eq2():
    # P(h|emp) = exp(-d/2): d = 2 -> e^-1; flat P(h|occ) = exp(-phi/2)
    p_occ, p_emp = likelihoods(np.array([2.0, 6.0]), phi=4.0)
    np.testing.assert_allclose(p_emp, [np.exp(-1.0), np.exp(-3.0)])
    np.testing.assert_allclose(p_occ, [np.exp(-2.0), np.exp(-2.0)])
    g = OccupancyGrid(GridSpec((1, 2)))
    g.update((np.array([0, 0]), np.array([0, 1])), p_occ, p_emp)
    # posterior from 0.5 = p_occ / (p_occ + p_emp) = sigmoid((d - phi) / 2)
    np.testing.assert_allclose(g.prob()[0], [1 / (1 + np.e), 1 / (1 + np.exp(-1.0))], rtol=1e-9)
    lo, le = log_likelihoods(5000.0, phi=4.0)
    assert le == -2500.0 and lo == -2.0


def test_alternative_occ_models():
    po, pe = likelihoods(2.0, 4.0, HapticConfig(occ_model="complement"))
    assert po == pytest.approx(1 - np.exp(-1.0)) and pe == pytest.approx(np.exp(-1.0))
    po, _ = likelihoods(0.0, 4.0, HapticConfig(occ_model="complement", floor=0.01))
    assert po == pytest.approx(0.01)
    po, _ = likelihoods(4.0, 4.0, HapticConfig(occ_model="logistic", logistic_scale=0.5))
    assert po == pytest.approx(0.5)
    po, _ = likelihoods(5.0, 4.0, HapticConfig(occ_model="logistic", logistic_scale=0.5))
    assert po == pytest.approx(1 / (1 + np.exp(-2.0)))


@pytest.mark.parametrize(
    "kwargs, field",
    [({"quantile": 1.0}, "quantile"), ({"occ_model": "gauss"}, "occ_model"), ({"phi": -1.0}, "phi"),
     ({"shrinkage": 2.0}, "shrinkage")],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ScenexError, match=field):
        HapticConfig(**kwargs)


def test_bad_frames():
    with pytest.raises(ScenexError, match="frames"):
        NoiseProfile.fit(np.zeros((1, 4)))
    with pytest.raises(ScenexError, match="finite"):
        NoiseProfile.fit(np.full((5, 2), np.nan))


def test_mahalanobis_from_cholesky_one_frame_and_many_match_eq1():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(6, 6))
    sigma = a @ a.T + 6 * np.eye(6)
    mu, chol = rng.normal(size=6), np.linalg.cholesky(sigma)
    frames = rng.normal(size=(5, 6))
    want = np.sqrt(np.einsum("ij,jk,ik->i", frames - mu, np.linalg.inv(sigma), frames - mu))
    np.testing.assert_allclose(mahalanobis_cholesky(frames, mu, chol), want, rtol=1e-12)
    assert mahalanobis_cholesky(frames[2], mu, chol) == pytest.approx(want[2], rel=1e-12)


def test_the_one_frame_path_solves_against_the_lower_factor():
    # L = [[2, 0], [1, 1]]: L y = h - mu with h - mu = (2, 3) gives y = (1, 2), d = sqrt(5)
    chol, mu = np.array([[2.0, 0.0], [1.0, 1.0]]), np.array([1.0, -1.0])
    assert mahalanobis_one(np.array([3.0, 2.0]), mu, chol) == pytest.approx(np.sqrt(5.0), rel=1e-15)
    # a full covariance: Eq. 1 from the inverse, and the many-frame path (solve_triangular)
    rng = np.random.default_rng(7)
    a = rng.normal(size=(9, 9))
    sigma = a @ a.T + 9 * np.eye(9)
    chol, mu, h = np.linalg.cholesky(sigma), rng.normal(size=9), rng.normal(size=9)
    want = np.sqrt((h - mu) @ np.linalg.inv(sigma) @ (h - mu))
    assert mahalanobis_one(h, mu, chol) == pytest.approx(want, rel=1e-12)
    assert mahalanobis_one(h, mu, chol) == pytest.approx(mahalanobis_cholesky(h[None, :], mu, chol)[0], rel=1e-13)


def test_a_misplaced_charge_caps_a_hard_contact_and_keeps_a_faint_one():
    # eps = 0: the detector's ratio, Eq. 2 as it was
    assert charged_contact_logodds(-3.3, -625.0, 0.0) == pytest.approx(621.7)
    # a hard press: P(z|emp) = 0.8 * e^-625 + 0.2 * e^-3.3, so the increment is log(1 / 0.2)
    assert charged_contact_logodds(-3.3, -625.0, 0.2) == pytest.approx(np.log(5.0), abs=1e-12)
    # a faint contact, ratio 0.85: 0.85 - log(0.8 + 0.2 e^0.85) = 0.3556..., less than the ratio
    assert charged_contact_logodds(-3.35, -4.2, 0.2) == pytest.approx(0.85 - np.log(0.8 + 0.2 * np.exp(0.85)))
    assert 0 < charged_contact_logodds(-3.35, -4.2, 0.2) < 0.85
    # vectorised, and a reading for empty stays evidence for empty
    out = charged_contact_logodds(np.array([-1.0, -1.0]), np.array([-2.0, 0.0]), 0.1)
    np.testing.assert_allclose(out, [-np.log(0.9 * np.exp(-1.0) + 0.1), -np.log(0.9 * np.exp(1.0) + 0.1)])
    assert out[1] < 0
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ScenexError, match="misplaced contact"):
            charged_contact_logodds(0.0, 0.0, bad)
