"""Log marginal likelihood of the grid GP and ML-II learning of its hyperparameters (L-BFGS-B)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.linalg
import scipy.optimize
from scipy.linalg import lapack

from scenex_drake.core.gp.config import LEARNT, GpConfig, blas_limit
from scenex_drake.core.gp.kernels import make_kernel
from scenex_drake.errors import ScenexError


def cholesky(a):
    """Lower Cholesky factor in place (LAPACK potrf); ScenexError if not positive definite."""
    if a.flags.c_contiguous:
        a = a.T    # symmetric: the transpose is the same matrix in Fortran order (no copy)
    c, info = lapack.dpotrf(a, lower=1, clean=1, overwrite_a=1)
    if info != 0:
        raise ScenexError("GP kernel matrix is not positive definite; raise GpConfig.jitter or GpConfig.noise_var")
    return c


def inverse_from_cholesky(c):
    """Full symmetric A^-1 from A's lower Cholesky factor (LAPACK potri)."""
    inv, info = lapack.dpotri(c, lower=1, overwrite_c=1)
    if info != 0:
        raise ScenexError("GP kernel matrix is singular; raise GpConfig.jitter or GpConfig.noise_var")
    # potri fills the lower triangle; the upper one is zero (potrf clean=1)
    full = np.add(inv, inv.T, out=np.empty(inv.shape))
    full[np.diag_indices_from(full)] *= 0.5
    return full


def log_marginal_likelihood(shape, train_idx, y, config: GpConfig, return_grad: bool = False):
    """log p(y | X, theta) = -y'A^-1y/2 - log|A|/2 - M/2 log 2 pi, A = K + (noise_var + jitter) I.

    Args:
        shape: grid (rows, cols).
        train_idx: flat cell indices of the M training cells.
        y: their targets.
        config: hyperparameters (kernel, length_scale, signal_var, noise_var, NN stds).
        return_grad: also return the gradient with respect to the logarithms of
            ``LEARNT[config.kernel]`` (SE only; NN raises ScenexError).

    Returns:
        The log marginal likelihood (float), or (value, gradient array).
    """
    with blas_limit(config):
        return _lml(shape, train_idx, y, config, return_grad)


def _lml(shape, train_idx, y, config, return_grad):
    x = np.asarray(train_idx, dtype=np.int64).ravel()
    y = np.asarray(y, dtype=float).ravel()
    kern = make_kernel(shape, config)
    k = kern.cross(x, x)
    a = k.copy()
    a[np.diag_indices_from(a)] += config.diag_var
    c = cholesky(a)
    alpha = scipy.linalg.cho_solve((c, True), y, check_finite=False)
    value = -0.5 * y @ alpha - np.log(np.diag(c)).sum() - 0.5 * x.size * np.log(2 * np.pi)
    if not return_grad:
        return float(value)
    if config.kernel != "se":
        raise ScenexError("analytic LML gradient is only implemented for GpConfig.kernel='se'")
    w = np.outer(alpha, alpha) - inverse_from_cholesky(c)
    r, col = kern.rc(x)
    d2 = (r[:, None] - r[None, :]) ** 2 + (col[:, None] - col[None, :]) ** 2
    wk = w * k
    grad = np.array([
        0.5 * np.sum(wk * d2) / config.length_scale ** 2,  # d/d log l
        0.5 * np.sum(wk),                                  # d/d log s2
        0.5 * np.trace(w) * config.noise_var,              # d/d log noise_var
    ])
    return float(value), grad


def learn_hyperparameters(shape, train_idx, y, config: GpConfig) -> GpConfig:
    """Maximise the log marginal likelihood within ``config.bounds`` (L-BFGS-B on log values).

    Starts from the values in ``config`` (clipped into the bounds) and uses at
    most ``config.learn_max`` of the training cells (seeded subsample).
    Returns a copy of ``config`` with the learnt values and ``learn=False``.
    """
    with blas_limit(config):
        return _learn(shape, train_idx, y, config)


def _learn(shape, train_idx, y, config):
    x = np.asarray(train_idx, dtype=np.int64).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.size > config.learn_max:
        pick = np.sort(np.random.default_rng([config.seed, 2]).choice(x.size, config.learn_max, replace=False))
        x, y = x[pick], y[pick]
    names = LEARNT[config.kernel]
    lo = np.log([config.bound(n)[0] for n in names])
    hi = np.log([config.bound(n)[1] for n in names])
    t0 = np.clip(np.log([max(getattr(config, n), 1e-300) for n in names]), lo, hi)

    def with_theta(t):
        return replace(config, learn=False, **{n: float(np.exp(v)) for n, v in zip(names, t)})

    if config.kernel == "se":
        def objective(t):
            try:
                v, g = log_marginal_likelihood(shape, x, y, with_theta(t), return_grad=True)
            except ScenexError:
                return 1e25, np.zeros_like(t)
            return -v, -g
        res = scipy.optimize.minimize(objective, t0, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)))
    else:
        def objective(t):
            try:
                return -log_marginal_likelihood(shape, x, y, with_theta(t))
            except ScenexError:
                return 1e25
        res = scipy.optimize.minimize(objective, t0, method="L-BFGS-B", bounds=list(zip(lo, hi)))
    return with_theta(np.clip(res.x, lo, hi))
