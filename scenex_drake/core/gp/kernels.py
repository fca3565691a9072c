"""Kernels of the grid GP, evaluated between flat cell indices (distances in cells).

* ``"se"``, Eq. 6: ``k(u, v) = s2 * exp(-|u - v|^2 / (2 l^2))``. The paper writes
  ``L^-1`` with ``L`` "the identity multiplied with the length scale"; we use
  the usual convention of Rasmussen & Williams, ``L = l^2 I``, so ``l`` is a
  distance in cells (the same as scikit-learn's ``RBF(length_scale=l)``).
  On the integer grid it is separable: ``K[u, v] = s2 * Gr[ru, rv] * Gc[cu, cv]``
  with two small 1-D tables, so kernel matrices are built by lookup and
  ``K(*, X) w`` for all cells is the 2-D Gaussian filtering ``s2 * Gr @ W @ Gc``
  of the weights ``w`` placed on the grid (O(R C (R + C)) instead of O(N M)).
* ``"nn"``, Rasmussen & Williams Eq. 4.29: ``k(u, v) = s2 * 2/pi *
  asin(2 u~' S v~ / sqrt((1 + 2 u~' S u~)(1 + 2 v~' S v~)))`` with
  ``u~ = (1, row - row0, col - col0)`` (coordinates relative to the grid
  centre) and ``S = diag(nn_bias_std^2, nn_weight_std^2, nn_weight_std^2)``.
"""

from __future__ import annotations

import numpy as np

from scenex_drake.core.gp.config import GpConfig


class Kernel:
    """Kernel values between flat cell indices of a (rows, cols) grid."""

    def __init__(self, shape, config: GpConfig):
        self.rows, self.cols = shape
        self.n = self.rows * self.cols
        self.config = config
        self.s2 = float(config.signal_var)

    def rc(self, idx):
        return np.divmod(np.asarray(idx, dtype=np.int64), self.cols)


class SeKernel(Kernel):
    """Squared-exponential kernel, Eq. 6 (separable on the grid: two 1-D tables ``gr``, ``gc``)."""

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


class NnKernel(Kernel):
    """Neural-network kernel (Rasmussen & Williams Eq. 4.29) on centred cell coordinates; not separable."""

    separable = False

    def __init__(self, shape, config):
        super().__init__(shape, config)
        self.b2 = config.nn_bias_std ** 2
        self.w2 = config.nn_weight_std ** 2
        self.r0, self.c0 = (self.rows - 1) / 2.0, (self.cols - 1) / 2.0

    def _xy(self, a):
        r, c = self.rc(a)
        return r - self.r0, c - self.c0

    def _features(self, a):
        """Rows (1, r, c) of the centred coordinates scaled by sqrt(2 S), and 1 + 2 u~' S u~."""
        r, c = self._xy(a)
        f = np.stack([np.full(r.shape, np.sqrt(2.0 * self.b2)), np.sqrt(2.0 * self.w2) * r,
                      np.sqrt(2.0 * self.w2) * c], axis=-1)
        return f, 1.0 + np.einsum("...i,...i->...", f, f)

    def cross(self, a, b):
        fa, qa = self._features(a)
        fb, qb = self._features(b)
        # the (|a|, |b|) product by one BLAS call, then scaled and squashed in place: this kernel
        # is the camera GP's whole grid against every training cell, tens of millions of entries
        k = fa @ fb.T
        k *= (1.0 / np.sqrt(qa))[:, None]
        k *= 1.0 / np.sqrt(qb)
        np.clip(k, -1.0, 1.0, out=k)
        np.arcsin(k, out=k)
        k *= self.s2 * 2.0 / np.pi
        return k

    def diag(self, a):
        ra, ca = self._xy(a)
        q = 2.0 * (self.b2 + self.w2 * (ra * ra + ca * ca))
        return self.s2 * (2.0 / np.pi) * np.arcsin(q / (1.0 + q))

    def column_all(self, n):
        return self.cross(np.arange(self.n), [int(n)])[:, 0]


def make_kernel(shape, config: GpConfig) -> Kernel:
    """The kernel named by ``config.kernel`` on a grid of ``shape`` (rows, cols)."""
    return SeKernel(shape, config) if config.kernel == "se" else NnKernel(shape, config)
