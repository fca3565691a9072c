"""Options of the GP map predictor (``GpConfig``), its targets and the Eq. 7 squash."""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.special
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
                raise ScenexError(
                    f"GpConfig.blas_threads must be a positive integer or None, got {self.blas_threads!r}")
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


def blas_limit(config: GpConfig):
    """Context limiting BLAS threads to ``config.blas_threads`` (no-op for None)."""
    if config.blas_threads is None:
        return contextlib.nullcontext()
    return _controller().limit(limits=config.blas_threads, user_api="blas")


def blas_limited(method):
    """Run a GridGP method under its config's BLAS thread limit."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with blas_limit(self._init_config):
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

