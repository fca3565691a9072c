"""Table-aligned 2D occupancy grids and the Bayes update of Eq. 2.

Conventions used everywhere in the package:

* A grid is an array indexed ``[row, col]``; ``row`` grows along the table's
  +y axis and ``col`` along +x. Cell ``(r, c)`` covers
  ``x in [x0 + c*res, x0 + (c+1)*res)``, ``y in [y0 + r*res, y0 + (r+1)*res)``
  where ``(x0, y0) = spec.origin`` is the grid's corner in the table frame (m).
* Probabilities are P(s_i = occ). The prior is 0.5 (log-odds 0).
* The *known* set P_k is the set of cells that received at least one
  measurement; the *unknown* set P_u is its complement (Sec. III).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenex_drake.errors import ScenexError

#: default clamp of the log-odds, |L| <= L_MAX (P in [0.001, 0.999]); keeps a
#: cell able to change its mind after many agreeing measurements.
L_MAX = float(np.log(0.999 / 0.001))


def logit(p):
    """Log-odds of a probability (array or scalar)."""
    p = np.asarray(p, dtype=float)
    return np.log(p) - np.log1p(-p)


def expit(lo):
    """Probability of a log-odds value (array or scalar)."""
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(lo, dtype=float)))


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a table-aligned grid.

    Attributes:
        shape: (rows, cols), rows along +y, cols along +x.
        resolution: cell edge length (m).
        origin: (x0, y0), the corner of cell (0, 0) in the table frame (m).
    """

    shape: tuple[int, int]
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ScenexError(f"grid shape must be two positive integers (rows, cols), got {self.shape!r}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ScenexError(f"grid resolution must be a positive length in metres, got {self.resolution!r}")
        if len(self.origin) != 2 or not np.all(np.isfinite(self.origin)):
            raise ScenexError(f"grid origin must be two finite numbers (x0, y0) in metres, got {self.origin!r}")
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def rows(self) -> int:
        return self.shape[0]

    @property
    def cols(self) -> int:
        return self.shape[1]

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def extent(self) -> tuple[float, float]:
        """(width along x, depth along y) in metres."""
        return self.cols * self.resolution, self.rows * self.resolution

    def cell_center(self, row, col):
        """Centre (x, y) in metres of cell(s) (row, col); arrays broadcast."""
        x = self.origin[0] + (np.asarray(col) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(row) + 0.5) * self.resolution
        return x, y

    def cell_centers(self) -> np.ndarray:
        """(rows*cols, 2) array of cell centres (x, y), in row-major cell order."""
        r, c = np.indices(self.shape)
        x, y = self.cell_center(r.ravel(), c.ravel())
        return np.column_stack([x, y])

    def cell_of(self, xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells containing points ``xy`` ((n, 2), metres).

        Returns:
            rows, cols (int arrays) and ``inside`` (bool), the points that fall
            on the grid; rows/cols of outside points are clipped, not valid.
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)
        return np.clip(row, 0, self.rows - 1), np.clip(col, 0, self.cols - 1), inside

    def refined(self, factor: int) -> GridSpec:
        """The grid covering the same area with cells ``factor`` times smaller."""
        factor = int(factor)
        if factor < 1:
            raise ScenexError(f"grid refinement factor must be an integer >= 1, got {factor}")
        return GridSpec((self.rows * factor, self.cols * factor), self.resolution / factor, self.origin)


def log_likelihood_ratio(p_z_given_occ, p_z_given_emp):
    """The log-odds step of Eq. 2, log P(z | occ) - log P(z | emp) (likelihoods floored at 1e-300)."""
    return np.log(np.maximum(p_z_given_occ, 1e-300)) - np.log(np.maximum(p_z_given_emp, 1e-300))


class OccupancyGrid:
    """A traditional occupancy grid (Elfes 1989) kept in log-odds.

    Eq. 2 of the paper, written in log-odds, is
    ``L_i <- L_i + log P(z|occ) - log P(z|emp)`` (the prior 0.5 adds nothing),
    clamped to ``[-l_max, l_max]``.
    """

    def __init__(self, spec: GridSpec, l_max: float = L_MAX):
        if not l_max > 0:
            raise ScenexError(f"log-odds clamp l_max must be positive, got {l_max}")
        self.spec = spec
        self.l_max = float(l_max)
        self.logodds = np.zeros(spec.shape)
        self.observed = np.zeros(spec.shape, dtype=bool)

    def copy(self) -> OccupancyGrid:
        g = OccupancyGrid(self.spec, self.l_max)
        g.logodds = self.logodds.copy()
        g.observed = self.observed.copy()
        return g

    @classmethod
    def from_probabilities(cls, spec: GridSpec, prob, observed, l_max: float = L_MAX) -> OccupancyGrid:
        g = cls(spec, l_max)
        g.logodds = np.clip(logit(np.clip(prob, 1e-12, 1 - 1e-12)), -g.l_max, g.l_max).reshape(spec.shape)
        g.observed = np.asarray(observed, dtype=bool).reshape(spec.shape).copy()
        return g

    # --- Eq. 2 -----------------------------------------------------------------
    def update(self, cells, p_z_given_occ, p_z_given_emp) -> None:
        """Bayes update (Eq. 2) of ``cells`` with one measurement z.

        Args:
            cells: anything that indexes the grid array: a bool mask of the
                grid's shape, a ``(rows, cols)`` tuple of index arrays, or a
                flat index array.
            p_z_given_occ, p_z_given_emp: the sensor model P(z | s_i) for
                this measurement, scalars or arrays matching ``cells``.
        """
        po = np.asarray(p_z_given_occ, dtype=float)
        pe = np.asarray(p_z_given_emp, dtype=float)
        if np.any(po < 0) or np.any(pe < 0) or np.any(po + pe <= 0):
            raise ScenexError("sensor likelihoods P(z|occ), P(z|emp) must be non-negative and not both zero")
        self.add_logodds(cells, log_likelihood_ratio(po, pe))

    def update_cell(self, row: int, col: int, delta: float) -> None:
        """Add the log-odds ``delta`` (:func:`log_likelihood_ratio`) to one cell and mark it known.

        The same as :meth:`add_logodds` on one cell, without the array
        machinery: the synthetic benchmark makes tens of thousands of these.
        """
        self.logodds[row, col] = min(max(self.logodds[row, col] + delta, -self.l_max), self.l_max)
        self.observed[row, col] = True

    def update_inverse(self, cells, p_occ_given_z) -> None:
        """Update with an inverse sensor model P(occ | z) (prior 0.5 divided out)."""
        p = np.clip(np.asarray(p_occ_given_z, dtype=float), 1e-12, 1 - 1e-12)
        self.add_logodds(cells, logit(p))

    def add_logodds(self, cells, delta) -> None:
        """Add log-odds evidence to ``cells`` and mark them known."""
        if isinstance(cells, np.ndarray) and cells.dtype != bool and cells.ndim == 1:
            cells = np.unravel_index(cells, self.spec.shape)
        lo = self.logodds
        lo[cells] = np.clip(lo[cells] + delta, -self.l_max, self.l_max)
        self.observed[cells] = True

    # --- views -----------------------------------------------------------------
    def prob(self) -> np.ndarray:
        """P(s_i = occ | z_1..t) of every cell, shape ``spec.shape``."""
        return expit(self.logodds)

    def known_mask(self) -> np.ndarray:
        """The known set P_k as a bool array."""
        return self.observed.copy()

    def unknown_mask(self) -> np.ndarray:
        """The unknown set P_u as a bool array."""
        return ~self.observed


@dataclass(frozen=True)
class CoarseFromFine:
    """How the coarse planning grid is initialised from the fine stereo grid.

    A coarse cell is known when at least ``known_fraction`` of its fine cells
    are known. Its log-odds is then, with ``mode``:

    * ``"mean"`` (default): the mean log-odds of its known fine cells, i.e.
      the evidence spread over the cell's area. A finger-sized cell that an
      object only clips stays free-ish and gets touched, which is how touch
      refines the stereo map at the objects' edges.
    * ``"peak"``: the largest fine log-odds when any known fine cell is
      occupied (p > 0.5), else the mean: a conservative grid in which a cell
      with any object in it is never entered.

    On the demo scene the vision-only planning grid scores AUC 0.927 with
    "mean" and 0.885 with "peak" against the true footprints.
    """

    known_fraction: float = 0.5
    mode: str = "mean"

    def __post_init__(self):
        if self.mode not in ("mean", "peak"):
            raise ScenexError(f"coarse-from-fine mode must be 'mean' or 'peak', got {self.mode!r}")
        if not 0.0 < self.known_fraction <= 1.0:
            raise ScenexError(f"coarse-from-fine known_fraction must be in (0, 1], got {self.known_fraction}")


class TwoLevelGrid:
    """The coarse planning grid and the fine stereo grid, updated together.

    One coarse cell covers a ``factor x factor`` block of fine cells (Sec.
    VIII-B: "one cell in the planning grid, a set of cells in the stereo grid").
    """

    def __init__(self, coarse_spec: GridSpec, factor: int, l_max: float = L_MAX):
        self.factor = int(factor)
        if self.factor < 1:
            raise ScenexError(f"fine cells per coarse cell must be an integer >= 1, got {factor}")
        self.coarse = OccupancyGrid(coarse_spec, l_max)
        self.fine = OccupancyGrid(coarse_spec.refined(self.factor), l_max)

    def fine_block(self, row: int, col: int) -> tuple[slice, slice]:
        k = self.factor
        return slice(row * k, (row + 1) * k), slice(col * k, (col + 1) * k)

    def update_cell(self, row: int, col: int, p_z_given_occ: float, p_z_given_emp: float) -> None:
        """Eq. 2 on one coarse cell and on the block of fine cells it covers."""
        self.coarse.update((np.array([row]), np.array([col])), p_z_given_occ, p_z_given_emp)
        self.fine.update(self.fine_block(row, col), p_z_given_occ, p_z_given_emp)

    def add_cell_logodds(self, row: int, col: int, delta: float) -> None:
        """Eq. 2 in log space, ``delta = log P(z|occ) - log P(z|emp)``, on one
        coarse cell and its block of fine cells."""
        self.coarse.add_logodds((np.array([row]), np.array([col])), float(delta))
        self.fine.add_logodds(self.fine_block(row, col), float(delta))

    def coarse_from_fine(self, rule: CoarseFromFine = CoarseFromFine()) -> None:
        """Set the coarse grid from the fine grid's evidence (see CoarseFromFine)."""
        k = self.factor
        rows, cols = self.coarse.spec.shape
        lo = self.fine.logodds.reshape(rows, k, cols, k).transpose(0, 2, 1, 3).reshape(rows, cols, k * k)
        ob = self.fine.observed.reshape(rows, k, cols, k).transpose(0, 2, 1, 3).reshape(rows, cols, k * k)
        n_known = ob.sum(axis=2)
        known = n_known >= max(1, int(np.ceil(rule.known_fraction * k * k)))
        lo_known = np.where(ob, lo, 0.0)
        mean = lo_known.sum(axis=2) / np.maximum(n_known, 1)
        if rule.mode == "peak":
            peak = np.where(ob, lo, -np.inf).max(axis=2)
            value = np.where(peak > 0, peak, mean)
        else:
            value = mean
        self.coarse.logodds = np.where(known, value, 0.0)
        self.coarse.observed = known
