"""Gaussian-process prediction of an occupancy grid (Sec. VI "Map prediction", Eqs. 4-7).

The GP regresses state labels ``y`` of known cells on their integer cell
coordinates (row, col) and predicts the latent mean (Eq. 4) and variance
(Eq. 5) of every cell of the grid; Eq. 7 squashes the mean through the
cumulative Gaussian. The prior mean is zero, so far from any training cell the
prediction falls back to P(occ) = 0.5.

Kernels (distances in cells):

* ``"se"``, Eq. 6: ``k(u, v) = s2 * exp(-|u - v|^2 / (2 l^2))``. The paper writes
  ``L^-1`` with ``L`` "the identity multiplied with the length scale"; we use
  the usual convention of Rasmussen & Williams, ``L = l^2 I``, so ``l`` is a
  distance in cells (the same as scikit-learn's ``RBF(length_scale=l)``).
* ``"nn"``, Rasmussen & Williams Eq. 4.29: ``k(u, v) = s2 * 2/pi *
  asin(2 u~' S v~ / sqrt((1 + 2 u~' S u~)(1 + 2 v~' S v~)))`` with
  ``u~ = (1, row - row0, col - col0)`` (coordinates relative to the grid
  centre) and ``S = diag(nn_bias_std^2, nn_weight_std^2, nn_weight_std^2)``.

How it is fast (all exact up to rounding; no kernel truncation):

* The SE kernel on the integer grid is separable: ``K[u, v] =
  s2 * Gr[ru, rv] * Gc[cu, cv]`` with two small 1-D tables, so kernel matrices
  are built by lookup and ``K(*, X) w`` for all cells is the 2-D Gaussian
  filtering ``s2 * Gr @ W @ Gc`` of the weights ``w`` placed on the grid
  (O(R C (R + C)) instead of O(N M)).
* Every cell known (``fit`` on all R*C cells, SE kernel): ``K = s2 Gr (x) Gc`` is a
  Kronecker product; eigendecomposing the two 1-D tables gives mean and
  variance of every cell in O(R^3 + C^3).
* Otherwise: Cholesky of ``A = K(X, X) + (noise_var + jitter) I`` and its
  explicit inverse ``B = A^-1`` (LAPACK potrf/potri, M^3 flops in all, where
  scikit-learn's fit + predict costs 2/3 M^3 + M^2 N), ``alpha = B y``, mean =
  ``K(*, X) alpha`` (one grid filtering), variance = ``s2 - diag(K(*, X) B
  K(X, *))`` contracted one grid row at a time through the separable factors
  (O(C M^2), see ``_se_quad_diag``). The NN kernel is not separable: it takes
  the textbook route (``V = L^-1 K(X, *)``, variance ``k(j, j) - |V[:, j]|^2``)
  and keeps ``K(*, X)`` (N x M floats) for the updates.
* ``add_measurement`` conditions the current posterior on one more cell
  (posterior covariance column ``c = K(*, n) - K(*, X) B k(X, n)``; mean +=
  ``c (y - mu_n) / s``, var -= ``c^2 / s``) and grows ``B`` by the block
  inverse formula: O(M^2 + R C (R + C)) per measurement instead of a refit's
  O(M^3). A new target for a cell already in the training set changes only
  the mean, by ``K(*, X) B e_u * dy``.

Training-set cap: ``n_train`` limits how many known cells ``fit_grid`` draws
(uniformly without replacement, seeded). ``add_measurement`` keeps the cap:
when a new cell would make M exceed ``n_train``, one randomly chosen (seeded)
cell of the ``fit_grid`` sample is removed first (exact rank-one downdate), so
measured cells are never dropped while camera-sampled ones remain, and the
cost per measurement stays O(n_train^2). With ``n_train=None`` every new cell
is added and M grows by one per new cell.

Numerics: working with the explicit inverse is accurate when A is well
conditioned, i.e. ``noise_var`` is not tiny against ``signal_var`` (defaults:
max |error| ~1e-13 against scikit-learn on 70x70 maps; after ~850 updates on
a 30x30 grid, 1e-11 against a refit). With a diagonal term near 1e-10 the
rounding error grows (variances are clipped at 0); ``refit()`` clears any
drift accumulated by many updates.
"""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.special
from scipy.linalg import lapack
from threadpoolctl import ThreadpoolController

from scenex_drake.errors import ScenexError

KERNELS = ("se", "nn")
TARGETS = ("sign", "probit")
SQUASH = ("mean", "moderated")
#: hyperparameters each kernel learns (names of GpConfig fields)
LEARNT = {
    "se": ("length_scale", "signal_var", "noise_var"),
    "nn": ("nn_bias_std", "nn_weight_std", "signal_var", "noise_var"),
}


def _default_bounds() -> dict:
    return {
        "length_scale": (0.5, 30.0),
        "signal_var": (0.01, 100.0),
        "noise_var": (1e-4, 10.0),
        "nn_bias_std": (1e-2, 1e2),
        "nn_weight_std": (1e-3, 10.0),
    }


def _positive(name, value, allow_zero=False):
    ok = isinstance(value, (int, float, np.floating, np.integer)) and np.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        what = "a non-negative" if allow_zero else "a positive"
        raise ScenexError(f"GpConfig.{name} must be {what} finite number, got {value!r}")


def _is_int(value):
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and np.isfinite(value) and int(value) == value


@dataclass(frozen=True)
class GpConfig:
    """Every parameter of the GP predictor, with defaults.

    Attributes:
        kernel: ``"se"`` (squared exponential, Eq. 6) or ``"nn"`` (neural network).
        length_scale: SE length scale l, in cells. Default 4: near the ML-II
            estimates on camera grids of the synthetic scenes (seeds 100-103,
            sign targets: l = 3.0 ... 5.9), about the radius of a blob object.
        signal_var: signal variance s2 (sigma_l^2 of Eq. 6; multiplies the NN
            kernel too). Default 1 (ML-II estimates 0.8 ... 1.4 for the SE kernel).
        noise_var: sigma_M^2 of Eqs. 4-5, the noise on the targets. Default
            0.05 (ML-II estimates 0.013 ... 0.059).
        jitter: added to the diagonal with the noise, for numerical safety.
            The effective diagonal term is ``noise_var + jitter``.
        n_train: at most this many training cells are drawn from the known set
            by ``fit_grid``; None = all known cells. Also the cap kept by
            ``add_measurement`` (see the module docstring).
        learn: learn the hyperparameters by maximising the log marginal
            likelihood (L-BFGS-B in log space, within ``bounds``) at each fit.
        bounds: (lo, hi) per learnt hyperparameter (names as the fields).
        learn_max: at most this many training cells (seeded subsample) are used
            for learning; the fit itself then uses all of them.
        seed: seed of every random choice (sampling, cap replacement, learning subsample).
        nn_bias_std: NN kernel bias weight std sigma_0. Default 30 (ML-II on the
            same scenes ran to 40 ... 100).
        nn_weight_std: NN kernel input weight std sigma (per cell). Default 1
            (ML-II: 0.3 ... 3).
        target: how cell probabilities become targets: ``"sign"`` (+1 if
            p > 0.5, -1 if p < 0.5, 0 at exactly 0.5) or ``"probit"``
            (``Phi^-1(clip(p, target_clip, 1 - target_clip))``).
        target_clip: clip of p for the probit targets.
        squash: ``"mean"`` = Eq. 7 on the latent mean only (the paper);
            ``"moderated"`` = ``Phi(mean / sqrt(1 + var))`` (averaged over the latent).
        blas_threads: BLAS/LAPACK threads inside this module's calls
            (threadpoolctl); None leaves the process setting. Default 1: on a
            loaded 2-core machine threaded OpenBLAS potrf/potri slowed down
            10-500x (a 500x500 potri: 4 ms single-threaded, 2.2 s threaded).
    """

    kernel: str = "se"
    length_scale: float = 4.0
    signal_var: float = 1.0
    noise_var: float = 0.05
    jitter: float = 1e-8
    n_train: int | None = None
    learn: bool = False
    bounds: dict = field(default_factory=_default_bounds)
    learn_max: int = 1500
    seed: int = 0
    nn_bias_std: float = 30.0
    nn_weight_std: float = 1.0
    target: str = "sign"
    target_clip: float = 0.01
    squash: str = "mean"
    blas_threads: int | None = 1

    def __post_init__(self):
        if self.kernel not in KERNELS:
            raise ScenexError(f"GpConfig.kernel must be one of {', '.join(KERNELS)}, got {self.kernel!r}")
        for name in ("length_scale", "signal_var", "nn_bias_std", "nn_weight_std"):
            _positive(name, getattr(self, name))
        _positive("noise_var", self.noise_var, allow_zero=True)
        _positive("jitter", self.jitter, allow_zero=True)
        if self.noise_var + self.jitter <= 0:
            raise ScenexError("GpConfig.noise_var + GpConfig.jitter must be > 0 (the diagonal term)")
        if self.n_train is not None:
            if not _is_int(self.n_train) or self.n_train < 1:
                raise ScenexError(f"GpConfig.n_train must be a positive integer or None, got {self.n_train!r}")
            object.__setattr__(self, "n_train", int(self.n_train))
        if not _is_int(self.learn_max) or self.learn_max < 2:
            raise ScenexError(f"GpConfig.learn_max must be an integer >= 2, got {self.learn_max!r}")
        object.__setattr__(self, "learn_max", int(self.learn_max))
        if self.target not in TARGETS:
            raise ScenexError(f"GpConfig.target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        if not (0 < self.target_clip < 0.5):
            raise ScenexError(f"GpConfig.target_clip must lie in (0, 0.5), got {self.target_clip!r}")
        if self.squash not in SQUASH:
            raise ScenexError(f"GpConfig.squash must be one of {', '.join(SQUASH)}, got {self.squash!r}")
        if self.blas_threads is not None:
            if not _is_int(self.blas_threads) or self.blas_threads < 1:
                raise ScenexError(f"GpConfig.blas_threads must be a positive integer or None, got {self.blas_threads!r}")
            object.__setattr__(self, "blas_threads", int(self.blas_threads))
        if not isinstance(self.bounds, dict):
            raise ScenexError(f"GpConfig.bounds must be a dict name -> (lo, hi), got {self.bounds!r}")
        for name, b in self.bounds.items():
            if name not in _default_bounds():
                raise ScenexError(f"GpConfig.bounds has unknown hyperparameter {name!r}; "
                                  f"expected some of {', '.join(_default_bounds())}")
            try:
                lo, hi = (float(v) for v in b)
            except (TypeError, ValueError):
                raise ScenexError(f"GpConfig.bounds[{name!r}] must be a pair (lo, hi), got {b!r}") from None
            if not (0 < lo < hi < np.inf):
                raise ScenexError(f"GpConfig.bounds[{name!r}] must satisfy 0 < lo < hi < inf, got {b!r}")

    @property
    def diag_var(self) -> float:
        """The term added to the kernel diagonal: noise_var + jitter."""
        return float(self.noise_var + self.jitter)

    def bound(self, name: str) -> tuple[float, float]:
        """(lo, hi) used when learning ``name`` (defaults filled in)."""
        b = self.bounds.get(name, _default_bounds()[name])
        return float(b[0]), float(b[1])


@functools.lru_cache(maxsize=1)
def _controller():
    return ThreadpoolController()


def _threads(config: GpConfig):
    """Context limiting BLAS threads to ``config.blas_threads`` (no-op for None)."""
    if config.blas_threads is None:
        return contextlib.nullcontext()
    return _controller().limit(limits=config.blas_threads, user_api="blas")


def _limited(method):
    """Run a GridGP method under its config's BLAS thread limit."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with _threads(self._init_config):
            return method(self, *args, **kwargs)
    return wrapper


def probit(f) -> np.ndarray:
    """Eq. 7: the cumulative standard Gaussian, 1/2 (1 + erf(f / sqrt 2))."""
    return scipy.special.ndtr(np.asarray(f, dtype=float))


def targets_from_probabilities(p: np.ndarray, config: GpConfig = GpConfig()) -> np.ndarray:
    """GP targets y_r ("state labels") from cell occupancy probabilities.

    ``config.target == "sign"``: +1 occupied (p > 0.5), -1 empty (p < 0.5),
    0 at exactly p = 0.5. ``"probit"``: the latent value whose Eq. 7 squash is
    p, ``Phi^-1(clip(p, c, 1 - c))`` with ``c = config.target_clip``.
    """
    p = np.asarray(p, dtype=float)
    if config.target == "sign":
        return np.sign(p - 0.5)
    return scipy.special.ndtri(np.clip(p, config.target_clip, 1.0 - config.target_clip))


# ----------------------------------------------------------------------------- kernels

class _Kernel:
    """Kernel values between flat cell indices of a (rows, cols) grid."""

    def __init__(self, shape, config: GpConfig):
        self.rows, self.cols = shape
        self.n = self.rows * self.cols
        self.config = config
        self.s2 = float(config.signal_var)

    def rc(self, idx):
        return np.divmod(np.asarray(idx, dtype=np.int64), self.cols)


class _SeKernel(_Kernel):
    separable = True

    def __init__(self, shape, config):
        super().__init__(shape, config)
        d = np.arange(max(self.rows, self.cols), dtype=float)
        g = np.exp(-0.5 * (d / config.length_scale) ** 2)
        ir, ic = np.arange(self.rows), np.arange(self.cols)
        self.gr = g[np.abs(ir[:, None] - ir[None, :])]
        self.gc = g[np.abs(ic[:, None] - ic[None, :])]

    def cross(self, a, b):
        ra, ca = self.rc(a)
        rb, cb = self.rc(b)
        # two row gathers from small (R x |b|), (C x |b|) tables: memcpy-speed, no exp
        k = np.take(self.gr[:, rb], ra, axis=0)
        k *= np.take(self.gc[:, cb], ca, axis=0)
        k *= self.s2
        return k

    def diag(self, a):
        return np.full(np.size(a), self.s2)

    def column_all(self, n):
        """k(*, n) for every cell of the grid (flat)."""
        r, c = divmod(int(n), self.cols)
        return self.s2 * np.outer(self.gr[:, r], self.gc[:, c]).ravel()

    def filter(self, w_grid):
        """s2 * Gr @ W @ Gc for W of shape (rows, cols) or (rows, cols, k)."""
        if w_grid.ndim == 2:
            return self.s2 * (self.gr @ w_grid @ self.gc)
        k = w_grid.shape[2]
        z = (self.gr @ w_grid.reshape(self.rows, -1)).reshape(self.rows, self.cols, k)
        return self.s2 * np.matmul(self.gc, z)


class _NnKernel(_Kernel):
    separable = False

    def __init__(self, shape, config):
        super().__init__(shape, config)
        self.b2 = config.nn_bias_std ** 2
        self.w2 = config.nn_weight_std ** 2
        self.r0, self.c0 = (self.rows - 1) / 2.0, (self.cols - 1) / 2.0

    def _xy(self, a):
        r, c = self.rc(a)
        return r - self.r0, c - self.c0

    def cross(self, a, b):
        ra, ca = self._xy(a)
        rb, cb = self._xy(b)
        qa = 1.0 + 2.0 * (self.b2 + self.w2 * (ra * ra + ca * ca))
        qb = 1.0 + 2.0 * (self.b2 + self.w2 * (rb * rb + cb * cb))
        num = 2.0 * (self.b2 + self.w2 * (np.multiply.outer(ra, rb) + np.multiply.outer(ca, cb)))
        return self.s2 * (2.0 / np.pi) * np.arcsin(num / np.sqrt(np.multiply.outer(qa, qb)))

    def diag(self, a):
        ra, ca = self._xy(a)
        q = 2.0 * (self.b2 + self.w2 * (ra * ra + ca * ca))
        return self.s2 * (2.0 / np.pi) * np.arcsin(q / (1.0 + q))

    def column_all(self, n):
        return self.cross(np.arange(self.n), [int(n)])[:, 0]


def _make_kernel(shape, config):
    return _SeKernel(shape, config) if config.kernel == "se" else _NnKernel(shape, config)


# ----------------------------------------------------------------------------- marginal likelihood

def _chol(a):
    """Lower Cholesky factor in place (LAPACK potrf); ScenexError if not positive definite."""
    if a.flags.c_contiguous:
        a = a.T    # symmetric: the transpose is the same matrix in Fortran order (no copy)
    c, info = lapack.dpotrf(a, lower=1, clean=1, overwrite_a=1)
    if info != 0:
        raise ScenexError("GP kernel matrix is not positive definite; raise GpConfig.jitter or GpConfig.noise_var")
    return c


def _inv_from_chol(c):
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
    with _threads(config):
        return _lml(shape, train_idx, y, config, return_grad)


def _lml(shape, train_idx, y, config, return_grad):
    x = np.asarray(train_idx, dtype=np.int64).ravel()
    y = np.asarray(y, dtype=float).ravel()
    kern = _make_kernel(shape, config)
    k = kern.cross(x, x)
    a = k.copy()
    a[np.diag_indices_from(a)] += config.diag_var
    c = _chol(a)
    alpha = scipy.linalg.cho_solve((c, True), y, check_finite=False)
    value = -0.5 * y @ alpha - np.log(np.diag(c)).sum() - 0.5 * x.size * np.log(2 * np.pi)
    if not return_grad:
        return float(value)
    if config.kernel != "se":
        raise ScenexError("analytic LML gradient is only implemented for GpConfig.kernel='se'")
    w = np.outer(alpha, alpha) - _inv_from_chol(c)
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
    with _threads(config):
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


# ----------------------------------------------------------------------------- the predictor

class GridGP:
    """GP over the cells of a (rows, cols) grid, kept up to date measurement by measurement.

    Args:
        shape: (rows, cols) of the grid.
        config: hyperparameters and options (``GpConfig``).

    After ``fit`` / ``fit_grid``, ``predict`` returns the latent mean and
    variance of every cell and ``add_measurement`` brings both up to date for
    one new training cell (or a new target of a training cell) without a refit.
    """

    def __init__(self, shape: tuple[int, int], config: GpConfig = GpConfig()):
        try:
            rows, cols = (int(s) for s in shape)
        except (TypeError, ValueError):
            raise ScenexError(f"GridGP shape must be (rows, cols), got {shape!r}") from None
        if rows < 1 or cols < 1:
            raise ScenexError(f"GridGP shape must be two positive integers, got {shape!r}")
        if not isinstance(config, GpConfig):
            raise ScenexError(f"GridGP config must be a GpConfig, got {type(config).__name__}")
        self.shape = (rows, cols)
        self.size = rows * cols
        self.config = config          # the values in use (learnt ones after a learning fit)
        self._init_config = config
        self._kern = _make_kernel(self.shape, config)
        self._drop_rng = np.random.default_rng([config.seed, 1])
        self._clear()

    # -- state ------------------------------------------------------------------
    def _clear(self):
        self._m = 0
        self._x = np.zeros(0, dtype=np.int64)      # flat indices, buffer (capacity)
        self._y = np.zeros(0)
        self._from_fit = np.zeros(0, dtype=bool)   # drawn by fit (may be dropped to keep the cap)
        self._alpha = np.zeros(0)                  # A^-1 y
        self._b = np.zeros((0, 0))                 # A^-1 in [:m, :m], zero elsewhere
        self._kstar = None                         # NN only: K(*, X), (N, capacity)
        self._kron = None                          # full-grid Kronecker factors (SE, all cells)
        self._slot = np.full(self.size, -1, dtype=np.int64)
        self._mean = np.zeros(self.size)
        self._var = self._kern.diag(np.arange(self.size))      # the prior

    @property
    def n_train(self) -> int:
        """Number of training cells M currently conditioning the GP."""
        return self._kron["n"] if self._kron is not None else self._m

    @property
    def train_idx(self) -> np.ndarray:
        """Flat indices of the current training cells."""
        if self._kron is not None:
            return np.arange(self.size)
        return self._x[: self._m].copy()

    @property
    def train_y(self) -> np.ndarray:
        """Targets of the current training cells (same order as ``train_idx``)."""
        if self._kron is not None:
            return self._kron["y"].ravel().copy()
        return self._y[: self._m].copy()

    # -- fitting ----------------------------------------------------------------
    @_limited
    def fit(self, train_idx: np.ndarray, y: np.ndarray) -> None:
        """Condition on targets ``y`` at flat (row-major) cell indices ``train_idx`` (a full refit).

        Learns the hyperparameters first when ``config.learn`` (starting from
        the constructor's config). Cell indices must be distinct and inside the grid.
        """
        x = np.asarray(train_idx, dtype=np.int64).ravel()
        y = np.asarray(y, dtype=float).ravel()
        if x.shape != y.shape:
            raise ScenexError(f"GridGP.fit: train_idx has {x.size} cells but y has {y.size} targets")
        if x.size and (x.min() < 0 or x.max() >= self.size):
            raise ScenexError(f"GridGP.fit: train_idx must lie in [0, {self.size}), got {x.min()}..{x.max()}")
        if np.unique(x).size != x.size:
            raise ScenexError("GridGP.fit: train_idx has repeated cells; give each cell once")
        if not np.all(np.isfinite(y)):
            raise ScenexError("GridGP.fit: y must be finite")
        if self._init_config.learn and x.size >= 2:
            self.config = learn_hyperparameters(self.shape, x, y, self._init_config)
            self._kern = _make_kernel(self.shape, self.config)
        self._clear()
        if x.size == 0:
            return
        if self._kern.separable and x.size == self.size:
            self._fit_kron(x, y)
        else:
            self._fit_dense(x, y)
        self._from_fit[: self._m] = True

    @_limited
    def fit_grid(self, prob: np.ndarray, known: np.ndarray, rng=None) -> np.ndarray:
        """Fit on (at most ``config.n_train``) cells drawn from the known set.

        Args:
            prob: P(occ) of every cell, shape ``self.shape``.
            known: bool mask of the known set P_k, shape ``self.shape``.
            rng: ``np.random.Generator`` or seed for the draw; None uses
                ``config.seed`` (same seed, same cells).

        Returns:
            The flat indices of the training cells used (sorted).
        """
        prob = np.asarray(prob, dtype=float)
        known = np.asarray(known, dtype=bool)
        if prob.shape != self.shape or known.shape != self.shape:
            raise ScenexError(f"GridGP.fit_grid: prob and known must have shape {self.shape}, "
                              f"got {prob.shape} and {known.shape}")
        cand = np.flatnonzero(known)
        cap = self._init_config.n_train
        if cap is not None and cand.size > cap:
            if not isinstance(rng, np.random.Generator):
                rng = np.random.default_rng(self._init_config.seed if rng is None else rng)
            cand = np.sort(rng.choice(cand, size=cap, replace=False))
        self.fit(cand, targets_from_probabilities(prob.ravel()[cand], self._init_config))
        return cand

    @_limited
    def refit(self) -> None:
        """Refit from scratch on the current training cells and targets (clears rounding drift)."""
        x, y, from_fit = self.train_idx, self.train_y, None
        if self._kron is None:
            from_fit = self._from_fit[: self._m].copy()
        learn_config = self._init_config
        self._init_config = replace(self.config, learn=False)
        try:
            self.fit(x, y)
        finally:
            self._init_config = learn_config
        if from_fit is not None and self._kron is None:
            self._from_fit[: self._m] = from_fit

    def _fit_kron(self, x, y):
        kern = self._kern
        yg = np.empty(self.size)
        yg[x] = y
        yg = yg.reshape(self.shape)
        lr, qr = np.linalg.eigh(kern.gr)
        lc, qc = np.linalg.eigh(kern.gc)
        lk = kern.s2 * np.outer(lr, lc)          # eigenvalues of K
        lam = lk + self.config.diag_var          # eigenvalues of A
        ty = qr.T @ yg @ qc
        self._mean = (qr @ (lk / lam * ty) @ qc.T).ravel()
        self._var = kern.s2 - ((qr * qr) @ (lk * lk / lam) @ (qc * qc).T).ravel()
        self._kron = {"qr": qr, "qc": qc, "gain": lk / lam, "y": yg, "n": self.size}

    def _fit_dense(self, x, y):
        kern, m = self._kern, x.size
        order = np.argsort(x, kind="stable")   # row-major order: _se_quad_diag relies on it
        x, y = x[order], y[order]
        a = kern.cross(x, x)
        a[np.diag_indices_from(a)] += self.config.diag_var
        c = _chol(a)
        self._m = m
        self._x, self._y = x.copy(), y.copy()
        self._from_fit = np.zeros(m, dtype=bool)
        self._slot[x] = np.arange(m)
        if kern.separable:
            self._b = _inv_from_chol(c)
            self._alpha = self._b @ y
            self._mean = self._apply(self._alpha)
            self._var = kern.s2 - self._se_quad_diag()
        else:
            kstar = kern.cross(np.arange(self.size), x)                      # (N, M)
            v = scipy.linalg.solve_triangular(c, kstar.T, lower=True, check_finite=False)
            self._var = kern.diag(np.arange(self.size)) - np.einsum("ij,ij->j", v, v)
            del v
            self._b = _inv_from_chol(c)
            self._alpha = self._b @ y
            self._kstar = kstar
            self._mean = kstar @ self._alpha

    def _se_quad_diag(self) -> np.ndarray:
        """diag(K(*, X) B K(X, *)) for every cell, exploiting K = s2 Gr (x) Gc.

        term[j] = s2^2 sum_{u,v} Gr[rj,ru] Gc[cj,cu] B[u,v] Gr[rj,rv] Gc[cj,cv]; the
        training cells are sorted row-major, so the cells of one grid row are
        a contiguous block. Per grid row ru: T1 = Gc[:, c(u in ru)] @ B[u in ru, :]
        (C x M), times Gc[cj, cv], summed over the cells v of each grid row rv
        -> T2[ru, cj, rv]; then two small contractions with Gr. O(C M^2) flops.
        """
        kern, m = self._kern, self._m
        rows, cols = self.shape
        x = self._x[:m]
        rx, cx = kern.rc(x)
        starts = np.flatnonzero(np.r_[True, rx[1:] != rx[:-1]])   # first training cell of each used row
        used = rx[starts]
        ends = np.r_[starts[1:], m]
        gcx = kern.gc[:, cx]                                        # (C, M)
        t2 = np.zeros((rows, cols, rows))
        for ru, s, e in zip(used, starts, ends):
            t1 = kern.gc[:, cx[s:e]] @ self._b[s:e, :m]             # (C, M)
            t1 *= gcx
            t2[ru][:, used] = np.add.reduceat(t1, starts, axis=1)
        t3 = (kern.gr @ t2.reshape(rows, cols * rows)).reshape(rows, cols, rows)
        return kern.s2 ** 2 * np.einsum("jcr,jr->jc", t3, kern.gr).ravel()

    def _apply(self, w) -> np.ndarray:
        """K(*, X) w for every cell (flat), w over the current training cells."""
        m = self._m
        if self._kern.separable:
            g = np.zeros(self.size)
            g[self._x[:m]] = w
            return self._kern.filter(g.reshape(self.shape)).ravel()
        return self._kstar[:, :m] @ w

    # -- prediction -------------------------------------------------------------
    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Latent mean (Eq. 4) and latent variance (Eq. 5, no noise term, clipped at 0), shape ``shape``."""
        return self._mean.reshape(self.shape).copy(), np.maximum(self._var, 0.0).reshape(self.shape)

    def prob(self) -> np.ndarray:
        """P(occ) of every cell: Eq. 7 on the latent mean (``squash="mean"``, the paper),
        or ``Phi(mean / sqrt(1 + var))`` with ``squash="moderated"``."""
        mean = self._mean
        if self.config.squash == "moderated":
            mean = mean / np.sqrt(1.0 + np.maximum(self._var, 0.0))
        return probit(mean).reshape(self.shape)

    # -- incremental updates ----------------------------------------------------
    @_limited
    def add_measurement(self, idx: int, y: float) -> None:
        """Condition on one more cell, or give a training cell a new target, without a refit.

        A new cell costs O(M^2 + R C (R + C)); a new target for a training cell
        changes only the mean. Keeps ``config.n_train`` (module docstring).
        Hyperparameters are not re-learnt.
        """
        idx = int(idx)
        y = float(y)
        if not (0 <= idx < self.size):
            raise ScenexError(f"GridGP.add_measurement: cell index must lie in [0, {self.size}), got {idx}")
        if not np.isfinite(y):
            raise ScenexError(f"GridGP.add_measurement: target must be finite, got {y}")
        if self._kron is not None:
            self._kron_retarget(idx, y)
            return
        u = self._slot[idx]
        if u >= 0:
            dy = y - self._y[u]
            if dy != 0.0:
                col = self._b[: self._m, u]
                self._alpha[: self._m] += col * dy
                self._mean += self._apply(col) * dy
                self._y[u] = y
            return
        cap = self.config.n_train
        if cap is not None and self._m >= cap:
            self._drop_one()
        self._append(idx, y)

    def _kron_retarget(self, idx, y):
        kr = self._kron
        r, c = divmod(idx, self.shape[1])
        dy = y - kr["y"][r, c]
        if dy != 0.0:
            qr, qc = kr["qr"], kr["qc"]
            self._mean += (qr @ (kr["gain"] * np.outer(qr[r], qc[c])) @ qc.T).ravel() * dy
            kr["y"][r, c] = y

    def _grow(self, need):
        cap = self._b.shape[0]
        if need <= cap:
            return
        limit = self.config.n_train
        new = need + max(64, need // 8)
        if limit is not None:
            new = max(need, min(new, limit))
        m = self._m
        b = np.zeros((new, new))
        b[:m, :m] = self._b[:m, :m]
        self._b = b
        for name in ("_x", "_y", "_alpha", "_from_fit"):
            old = getattr(self, name)
            buf = np.zeros(new, dtype=old.dtype)
            buf[:m] = old[:m]
            setattr(self, name, buf)
        if self._kstar is not None:
            ks = np.zeros((self.size, new))
            ks[:, :m] = self._kstar[:, :m]
            self._kstar = ks

    def _append(self, idx, y):
        kern, m = self._kern, self._m
        kxn = kern.cross(self._x[:m], [idx])[:, 0]
        knn = float(kern.diag([idx])[0])
        w = self._b[:m, :m] @ kxn                     # A^-1 k(X, n)
        s = knn + self.config.diag_var - kxn @ w      # predictive variance of y_n
        if not s > 0:
            raise ScenexError("GP update lost positive definiteness; raise GpConfig.jitter or noise_var")
        kall = kern.column_all(idx)
        cov = kall - self._apply(w)                   # posterior covariance with cell n
        resid = (y - self._mean[idx]) / s
        self._mean += cov * resid
        self._var -= cov * cov / s
        self._grow(m + 1)
        b = self._b
        # block inverse: B <- [[B + w w'/s, -w/s], [-w'/s, 1/s]]; BLAS ger in place on the whole
        # buffer (zero-padded vectors) avoids an M x M temporary.
        wp = np.zeros(b.shape[0])
        wp[:m] = w
        self._ger(1.0 / s, wp)
        b[:m, m] = -w / s
        b[m, :m] = -w / s
        b[m, m] = 1.0 / s
        self._alpha[:m] -= w * resid
        self._alpha[m] = resid
        self._x[m], self._y[m], self._from_fit[m] = idx, y, False
        if self._kstar is not None:
            self._kstar[:, m] = kall
        self._slot[idx] = m
        self._m = m + 1

    def _ger(self, alpha, v):
        """B += alpha v v' in place (B symmetric, so a C-ordered B is its own Fortran-ordered transpose)."""
        a = self._b if self._b.flags.f_contiguous else self._b.T
        out = scipy.linalg.blas.dger(alpha, v, v, a=a, overwrite_a=1)
        if not np.shares_memory(out, self._b):
            self._b = out

    def _drop_one(self):
        """Remove one fit-drawn training cell (random, seeded), exactly (rank-one downdate)."""
        m = self._m
        cand = np.flatnonzero(self._from_fit[:m])
        u = int(self._drop_rng.choice(cand)) if cand.size else 0
        b = self._b
        col = b[:m, u].copy()
        buu = col[u]
        kcol = self._apply(col)                      # K(*, X) B e_u
        a_u = self._alpha[u]
        # posterior without cell u: var += (K B e_u)^2 / B_uu ; mean -= K B e_u alpha_u / B_uu
        self._var += kcol * kcol / buu
        self._mean -= kcol * (a_u / buu)
        self._alpha[:m] -= col * (a_u / buu)
        last = m - 1
        if u != last:                                # move the last slot into u
            self._slot[self._x[last]] = u
            b[[u, last], :m] = b[[last, u], :m]
            b[:m, [u, last]] = b[:m, [last, u]]
            col[[u, last]] = col[[last, u]]
            for arr in (self._x, self._y, self._alpha, self._from_fit):
                arr[[u, last]] = arr[[last, u]]
            if self._kstar is not None:
                self._kstar[:, [u, last]] = self._kstar[:, [last, u]]
        self._slot[self._x[last]] = -1
        col[last] = 0.0
        cp = np.zeros(b.shape[0])
        cp[:m] = col
        self._ger(-1.0 / buu, cp)
        b[last, :m] = 0.0
        b[:m, last] = 0.0
        self._alpha[last] = 0.0
        self._m = last
