"""Haptic sensor model (Sec. IV-B and V of the paper).

A tactile pad's frame ``h`` (one pressure per taxel, flattened) is modelled
under "no contact" as ``h ~ N(mu, Sigma)`` (the *noise profile*). A contact is a
multivariate outlier: the Mahalanobis distance of Eq. 1,
``d(h) = sqrt((h - mu)^T Sigma^-1 (h - mu))``, exceeds a threshold ``phi``.
Eq. 3 turns the same distance into the likelihood of the measurement given an
empty cell, ``P(h | emp) = exp(-d / 2)`` (the paper writes ``d``, not ``d^2``,
and so do we). The paper leaves ``P(h | occ)`` open; our choice is documented
in :func:`likelihoods`.

Every open choice lives in :class:`HapticConfig`:

* **Covariance rule.** With ``N`` calibration frames of dimension ``k``: if
  ``N >= min_frames_per_dim * k`` (default 10 k, the usual rule of thumb for a
  well-conditioned sample covariance) the covariance is the sample covariance
  shrunk toward its own diagonal (Schaefer & Strimmer 2005, target "D":
  variances kept, correlations scaled by ``1 - lambda``; ``lambda`` from their
  closed-form estimate unless fixed). Otherwise only the diagonal is kept
  (``lambda = 1``). Variances are floored so a noise-free taxel cannot make
  ``Sigma`` singular.
* **Threshold.** ``phi = sqrt(q-quantile of chi^2(k))`` (the null
  distribution of ``d^2`` with known ``mu``, ``Sigma``), ``q = 1 - 1e-6`` by
  default. The test runs on every frame of every pad: a 3 cm cell swept at
  5 cm/s is 60 frames x 2 pads = 120 tests, so ``q = 0.999`` would flag about
  11 % of free cells as occupied, ``1 - 1e-6`` about 0.01 %. Contacts are far
  beyond either threshold (0.5 N spread over a pad with 200 Pa taxel noise
  gives d ~ 30 against phi ~ 13), so the stricter test costs no detection. With
  ``finite_sample=True`` (default) the quantile is corrected for ``mu`` and
  ``Sigma`` being estimated from ``N`` frames (see :func:`threshold`); without
  it the false-alarm rate of a 84-taxel pad calibrated on 50 frames is several
  times ``1 - q``.
* **P(h | occ).** ``"flat"`` (default): a constant, ``exp(-phi / 2)``, i.e. the
  occupied hypothesis is a broad outlier density whose height equals the
  empty-cell likelihood at the threshold. The log-likelihood ratio is then
  ``(d - phi) / 2``: positive exactly when the detector says contact. The
  alternatives ``"complement"`` (``max(1 - P(h|emp), floor)``) and
  ``"logistic"`` (``sigmoid((d - phi) / scale)``) are kept for comparison;
  note that for a pad with many taxels a no-contact frame already has
  ``d ~ sqrt(k)`` (about 9 for 84 taxels), so ``P(h|emp) = exp(-d/2)`` is about
  0.01 and both alternatives then read a *no-contact* frame as evidence for
  *occupied*.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.special
import scipy.stats

from scenex_drake.errors import ScenexError

OCC_MODELS = ("flat", "complement", "logistic")


@dataclass
class HapticConfig:
    """Every choice of the haptic sensor model, with defaults.

    Attributes:
        quantile: q of the chi-square quantile that sets phi (false-alarm rate
            per pad and frame about 1 - q; see the module docstring).
        phi: fixed threshold on d (Eq. 1, not squared); ``None`` = from
            ``quantile``.
        finite_sample: correct the quantile for a profile estimated from few
            frames (see :func:`threshold`).
        occ_model: P(h | occ) model, one of ``OCC_MODELS``.
        floor: lower bound of P(h | occ) for ``"complement"``/``"logistic"``.
        logistic_scale: width of the ``"logistic"`` model, in units of d.
        min_frames_per_dim: full (shrunk) covariance only when
            ``N >= min_frames_per_dim * k``; otherwise diagonal.
        shrinkage: fixed shrinkage intensity in [0, 1]; ``None`` = estimated.
        min_variance: absolute variance floor (units of h squared, Pa^2).
        rel_min_variance: variance floor relative to the median taxel variance.
    """

    quantile: float = 0.999999
    phi: float | None = None
    finite_sample: bool = True
    occ_model: str = "flat"
    floor: float = 1e-3
    logistic_scale: float = 1.0
    min_frames_per_dim: float = 10.0
    shrinkage: float | None = None
    min_variance: float = 1e-12
    rel_min_variance: float = 1e-6

    def __post_init__(self):
        if not 0.0 < self.quantile < 1.0:
            raise ScenexError(f"haptic quantile must be in (0, 1), got {self.quantile!r}")
        if self.phi is not None and not (np.isfinite(self.phi) and self.phi > 0):
            raise ScenexError(f"haptic phi must be a positive distance or null, got {self.phi!r}")
        if self.occ_model not in OCC_MODELS:
            raise ScenexError(f"haptic occ_model must be one of {', '.join(OCC_MODELS)}, got {self.occ_model!r}")
        if not 0.0 < self.floor < 1.0:
            raise ScenexError(f"haptic floor must be in (0, 1), got {self.floor!r}")
        if not self.logistic_scale > 0:
            raise ScenexError(f"haptic logistic_scale must be positive, got {self.logistic_scale!r}")
        if self.shrinkage is not None and not 0.0 <= self.shrinkage <= 1.0:
            raise ScenexError(f"haptic shrinkage must be in [0, 1] or null, got {self.shrinkage!r}")
        if self.min_frames_per_dim < 0:
            raise ScenexError(f"haptic min_frames_per_dim must be >= 0, got {self.min_frames_per_dim!r}")


@dataclass(frozen=True)
class NoiseProfile:
    """No-contact distribution N(mu, Sigma) of one pad's frames.

    Attributes:
        mean: mu, shape (k,).
        cov: Sigma, shape (k, k) (regularised, positive definite).
        chol: lower Cholesky factor L of Sigma (Sigma = L L^T).
        n_frames: number of frames it was estimated from.
        shrinkage: correlation shrinkage used (1.0 = diagonal).
    """

    mean: np.ndarray
    cov: np.ndarray
    chol: np.ndarray
    n_frames: int
    shrinkage: float = field(default=1.0)

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    @property
    def diagonal(self) -> bool:
        return self.shrinkage >= 1.0

    @classmethod
    def fit(cls, frames, config: HapticConfig | None = None) -> NoiseProfile:
        """Estimates the profile from no-contact frames, shape (N, k), N >= 2."""
        cfg = config or HapticConfig()
        x = np.asarray(frames, dtype=float)
        if x.ndim != 2 or x.shape[0] < 2 or x.shape[1] < 1:
            raise ScenexError(f"noise profile needs frames of shape (N >= 2, k >= 1), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ScenexError("noise profile frames must be finite")
        n, k = x.shape
        mu = x.mean(axis=0)
        xc = x - mu
        var = (xc**2).sum(axis=0) / (n - 1)
        floor = max(cfg.min_variance, cfg.rel_min_variance * float(np.median(var)))
        var = np.maximum(var, floor)
        if n >= cfg.min_frames_per_dim * k and k > 1:
            lam = cfg.shrinkage if cfg.shrinkage is not None else _schaefer_strimmer_lambda(xc, var)
        else:
            lam = 1.0
        sd = np.sqrt(var)
        if lam < 1.0:
            corr = (xc.T @ xc) / (n - 1) / np.outer(sd, sd)
            corr *= 1.0 - lam
            np.fill_diagonal(corr, 1.0)
            cov = corr * np.outer(sd, sd)
        else:
            cov = np.diag(var)
        chol = scipy.linalg.cholesky(cov, lower=True)
        return cls(mean=mu, cov=cov, chol=chol, n_frames=n, shrinkage=float(lam))

    @classmethod
    def from_cholesky(cls, mean, chol, n_frames: int, shrinkage: float = 1.0) -> NoiseProfile:
        """Rebuilds a profile from its mean and Cholesky factor (e.g. from state)."""
        mean = np.asarray(mean, dtype=float).ravel()
        chol = np.asarray(chol, dtype=float).reshape(mean.size, mean.size)
        return cls(mean=mean, cov=chol @ chol.T, chol=chol, n_frames=int(n_frames), shrinkage=float(shrinkage))


def _schaefer_strimmer_lambda(xc: np.ndarray, var: np.ndarray) -> float:
    """Closed-form shrinkage intensity toward the diagonal (target D).

    lambda = sum_{i!=j} Var(r_ij) / sum_{i!=j} r_ij^2 on standardised data,
    clipped to [0, 1] (Schaefer & Strimmer 2005, Sec. 2.3 and Table 1).
    """
    n = xc.shape[0]
    z = xc / np.sqrt(var)
    r = (z.T @ z) / (n - 1)
    w_bar = (z.T @ z) / n
    z2 = z**2
    var_r = n / (n - 1) ** 3 * ((z2.T @ z2) - n * w_bar**2)
    off = ~np.eye(r.shape[0], dtype=bool)
    denom = float((r[off] ** 2).sum())
    if denom <= 0.0:
        return 1.0
    return float(np.clip(var_r[off].sum() / denom, 0.0, 1.0))


def mahalanobis(h, profile: NoiseProfile) -> np.ndarray:
    """Eq. 1: d(h) = sqrt((h - mu)^T Sigma^-1 (h - mu)).

    Args:
        h: one frame, shape (k,), or frames, shape (n, k).
        profile: the noise profile.

    Returns:
        d, a float for one frame or shape (n,) for many.
    """
    return mahalanobis_cholesky(h, profile.mean, profile.chol)


def mahalanobis_cholesky(h, mean, chol) -> np.ndarray:
    """Eq. 1 from mu and the lower Cholesky factor L of Sigma directly.

    ``d = ||L^-1 (h - mu)||``; same shapes as :func:`mahalanobis`.
    """
    h = np.asarray(h, dtype=float)
    mean = np.asarray(mean, dtype=float)
    single = h.ndim == 1
    hh = np.atleast_2d(h)
    if hh.shape[-1] != mean.shape[0]:
        raise ScenexError(f"tactile frame has {hh.shape[-1]} taxels, the noise profile expects {mean.shape[0]}")
    chol = np.asarray(chol, dtype=float)
    if single:
        return mahalanobis_one(hh[0], mean, chol)
    y = scipy.linalg.solve_triangular(chol, (hh - mean).T, lower=True, check_finite=False)
    return np.sqrt(np.einsum("ij,ij->j", y, y))


def mahalanobis_one(h: np.ndarray, mean: np.ndarray, chol: np.ndarray) -> float:
    """d (Eq. 1, unitless) of one frame, as :func:`mahalanobis_cholesky` without its
    checks: ``h`` and ``mean`` float (k,) arrays, ``chol`` the (k, k) C-order lower factor
    (the detectors' per-frame path, ~900 calls a simulated second)."""
    # the bare BLAS triangular solve (L^T's F-order view of a C-order L, transposed back)
    # costs ~10 us against ~60 us through solve_triangular
    y = scipy.linalg.blas.dtrsv(chol.T, h - mean, lower=0, trans=1)
    return float(np.sqrt(y @ y))


def threshold(dim: int, quantile: float = 0.999, n_frames: int | None = None, diagonal: bool = True) -> float:
    """Threshold phi on d (Eq. 1) from a chi-square quantile.

    With ``n_frames=None``: ``phi = sqrt(chi2.ppf(quantile, dim))`` (mu and
    Sigma known). With ``n_frames = N``, the profile is treated as estimated
    from N frames, which inflates and widens the null distribution of d^2:

    * diagonal profile: each term of d^2 is ``(1 + 1/N)`` times an F(1, N-1)
      variable; d^2 is matched in mean and variance to ``a * chi2(b)``
      (Satterthwaite) and ``phi = sqrt(a * chi2.ppf(q, b))``. Needs N > 5.
    * full covariance with N > dim: Hotelling's T^2 for a new observation,
      ``d^2 ~ dim (N+1)(N-1) / (N (N-dim)) * F(dim, N-dim)`` (exact for the
      sample covariance; used as an approximation for a shrunk one).

    Args:
        dim: k, the number of taxels of the pad.
        quantile: q in (0, 1).
        n_frames: calibration frames N, or None.
        diagonal: whether the profile is diagonal.
    """
    if dim < 1 or not 0.0 < quantile < 1.0:
        raise ScenexError(f"threshold needs dim >= 1 and quantile in (0, 1), got {dim!r}, {quantile!r}")
    if n_frames is None:
        return float(np.sqrt(scipy.stats.chi2.ppf(quantile, dim)))
    n = int(n_frames)
    if not diagonal and n > dim + 1:
        scale = dim * (n + 1) * (n - 1) / (n * (n - dim))
        return float(np.sqrt(scale * scipy.stats.f.ppf(quantile, dim, n - dim)))
    if n <= 5:
        raise ScenexError(f"a finite-sample threshold needs more than 5 calibration frames, got {n}")
    nu = n - 1
    c = 1.0 + 1.0 / n
    term_mean = c * nu / (nu - 2)
    term_var = c**2 * 2 * nu**2 * (nu - 1) / ((nu - 2) ** 2 * (nu - 4))
    m, v = dim * term_mean, dim * term_var
    a, b = v / (2 * m), 2 * m**2 / v
    return float(np.sqrt(a * scipy.stats.chi2.ppf(quantile, b)))


def profile_threshold(profile: NoiseProfile, config: HapticConfig | None = None) -> float:
    """phi for a fitted profile under ``config`` (its ``phi`` if fixed)."""
    cfg = config or HapticConfig()
    if cfg.phi is not None:
        return float(cfg.phi)
    n = profile.n_frames if cfg.finite_sample else None
    return threshold(profile.dim, cfg.quantile, n, profile.diagonal)


def log_likelihoods(d, phi: float, config: HapticConfig | None = None):
    """Natural logs of (P(h | occ), P(h | emp)); safe for large d.

    ``d`` and ``phi`` broadcast against each other (one phi per pad is fine).

    ``log P(h | emp) = -d / 2`` (Eq. 3). ``log P(h | occ)`` per
    ``config.occ_model`` (module docstring).
    """
    cfg = config or HapticConfig()
    d, phi = np.broadcast_arrays(np.asarray(d, dtype=float), np.asarray(phi, dtype=float))
    log_emp = -0.5 * d
    if cfg.occ_model == "flat":
        log_occ = -0.5 * phi
    elif cfg.occ_model == "complement":
        log_occ = np.log(np.maximum(-np.expm1(log_emp), cfg.floor))
    else:
        s = scipy.special.expit((d - phi) / cfg.logistic_scale)
        log_occ = np.log(np.maximum(s, cfg.floor))
    return log_occ, log_emp


def likelihoods(d, phi: float, config: HapticConfig | None = None):
    """(P(h | occ), P(h | emp)) for distances d (Eq. 3 and our P(h|occ)).

    These feed Eq. 2 directly (``OccupancyGrid.update(cells, p_occ, p_emp)``).
    P(h | emp) underflows to 0 for d > ~1490; use :func:`log_likelihoods` for
    the log-odds increment in that regime.
    """
    lo, le = log_likelihoods(d, phi, config)
    return np.exp(lo), np.exp(le)


def charged_contact_logodds(log_p_occ, log_p_emp, p_misplaced: float):
    """Log-odds increment of a contact charged to a cell, allowing for a misplaced charge.

    The detector's likelihoods (:func:`log_likelihoods`) say how sure it is
    that *something* was touched, not that it lies in the cell the contact is
    charged to. A contact near a cell's rim may come from an object that only
    reaches into the cell, not over its centre. With ``eps = p_misplaced``,
    the probability of such a charge, the empty-cell likelihood becomes the
    mixture ``P(z | emp) = (1 - eps) P(h | emp) + eps P(h | occ)``, so that
    ``delta = log P(h | occ) - log P(z | emp)``: about ``(1 - eps)`` times
    the detector's ratio for a faint contact, and at most ``log(1 / eps)``
    for a hard one. ``eps = 0`` is Eq. 2 with the detector's likelihoods
    unchanged. The mixture treats the cell's prior as it is: a contact in a
    cell that several camera views saw empty (log-odds -6.9) leaves it empty
    (-5.3), read as a charge that belongs to a neighbour.
    """
    eps = float(p_misplaced)
    if not 0.0 <= eps < 1.0:
        raise ScenexError(f"the probability of a misplaced contact must be in [0, 1), got {p_misplaced!r}")
    lo, le = np.asarray(log_p_occ, dtype=float), np.asarray(log_p_emp, dtype=float)
    if eps == 0.0:
        return lo - le
    return lo - np.logaddexp(np.log1p(-eps) + le, np.log(eps) + lo)


def detect(d, phi: float) -> np.ndarray:
    """z_t = contact (True) where d > phi (Sec. IV-B)."""
    return np.asarray(d, dtype=float) > float(phi)
