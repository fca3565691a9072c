"""``GridGP``: the exact GP map predictor, fitted once and updated measurement by measurement.

How it is fast (all exact up to rounding; no kernel truncation):

* The SE kernel on the integer grid is separable (see ``kernels``).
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

from dataclasses import replace

import numpy as np
import scipy.linalg

from scenex_drake.core.gp.config import GpConfig, blas_limited, probit, targets_from_probabilities
from scenex_drake.core.gp.kernels import make_kernel
from scenex_drake.core.gp.learning import cholesky, inverse_from_cholesky, learn_hyperparameters
from scenex_drake.errors import ScenexError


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
        self._kern = make_kernel(self.shape, config)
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
    @blas_limited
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
            self._kern = make_kernel(self.shape, self.config)
        self._clear()
        if x.size == 0:
            return
        if self._kern.separable and x.size == self.size:
            self._fit_kron(x, y)
        else:
            self._fit_dense(x, y)
        self._from_fit[: self._m] = True

    @blas_limited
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

    @blas_limited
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
        c = cholesky(a)
        self._m = m
        self._x, self._y = x.copy(), y.copy()
        self._from_fit = np.zeros(m, dtype=bool)
        self._slot[x] = np.arange(m)
        if kern.separable:
            self._b = inverse_from_cholesky(c)
            self._alpha = self._b @ y
            self._mean = self._apply(self._alpha)
            self._var = kern.s2 - self._se_quad_diag()
        else:
            kstar = kern.cross(np.arange(self.size), x)                      # (N, M)
            v = scipy.linalg.solve_triangular(c, kstar.T, lower=True, check_finite=False)
            self._var = kern.diag(np.arange(self.size)) - np.einsum("ij,ij->j", v, v)
            del v
            self._b = inverse_from_cholesky(c)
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
    @blas_limited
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
