"""Camera beam model with a Gaussian profile (Elfes 1989) for the synthetic camera.

A synthetic camera view is a fan of rays cast from a pose through a ground-truth
map. Each ray stops at its first occupied cell. Along the ray the inverse sensor
model is

    P(occ | r, z) = 0.5 + (p_occ - 0.5) * G(r - z) - (0.5 - p_emp) * (1 - G(r - z)),
    G(u) = exp(-u^2 / (2 sigma^2)),

for the cells a ray crosses up to its hit (``z`` the measured range, i.e. the
range of the hit cell; a cell's range is its centre projected on the ray):
P(occ) peaks at ``p_occ`` on the hit cell and falls, over a few
``sigma``, to the empty level ``p_emp`` for cells well before it. Cells behind
the hit get nothing (they stay at the prior and unknown). A ray that meets no
object within ``max_range`` (or leaves the grid) is a max-range reading: only
empty evidence along its whole length.

Ranges are in cells, measured from the camera position. Grid
coordinates follow :mod:`scenex_drake.core.grid`: a point is ``(row, col)`` in
cell units, cell ``(r, c)`` covers ``[r, r+1) x [c, c+1)``; a direction angle
``theta`` points along ``(d_row, d_col) = (sin theta, cos theta)`` (0 = +col = +x).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenex_drake.core.grid import OccupancyGrid, logit
from scenex_drake.errors import ScenexError


@dataclass(frozen=True)
class CameraPose:
    """A synthetic camera view.

    Attributes:
        position: (row, col) of the optical centre in cell units (may lie
            outside the grid).
        direction: viewing direction (rad), 0 along +col, pi/2 along +row.
        fov: full horizontal field of view (rad).
        n_rays: number of rays in the fan, spread evenly over ``fov``.
        max_range: longest range a ray is traced (cells).
    """

    position: tuple[float, float]
    direction: float
    fov: float = np.deg2rad(60.0)
    n_rays: int = 400
    max_range: float = 120.0

    def __post_init__(self):
        if not (0 < self.fov < 2 * np.pi):
            raise ScenexError(f"camera fov must be in (0, 2*pi) rad, got {self.fov}")
        if int(self.n_rays) < 1:
            raise ScenexError(f"camera n_rays must be >= 1, got {self.n_rays}")
        if not self.max_range > 0:
            raise ScenexError(f"camera max_range must be positive (cells), got {self.max_range}")

    def ray_angles(self) -> np.ndarray:
        """Direction (rad) of every ray of the fan."""
        n = int(self.n_rays)
        if n == 1:
            return np.array([float(self.direction)])
        return self.direction + np.linspace(-0.5 * self.fov, 0.5 * self.fov, n)


@dataclass(frozen=True)
class BeamModel:
    """Gaussian-profile inverse sensor model of one camera ray.

    Attributes:
        p_occ: P(occ) given to the cell where the ray stops (the hit).
        p_emp: P(occ) given to cells well before the hit (free space seen
            through). 0.3 rather than lower: stereo free space is weaker
            evidence than a touch, and three views add up.
        sigma: width (cells) of the Gaussian around the measured range; 0.5
            keeps the occupied bump to about the hit cell and its neighbour.
        step: sampling step (cells) along a ray when finding the cells it
            crosses; 0.1 misses only corner-clipped slivers of cells.
    """

    p_occ: float = 0.9
    p_emp: float = 0.3
    sigma: float = 0.5
    step: float = 0.1

    def __post_init__(self):
        if not (0.5 < self.p_occ < 1.0):
            raise ScenexError(f"beam p_occ must be in (0.5, 1), got {self.p_occ}")
        if not (0.0 < self.p_emp < 0.5):
            raise ScenexError(f"beam p_emp must be in (0, 0.5), got {self.p_emp}")
        if not self.sigma > 0:
            raise ScenexError(f"beam sigma must be positive (cells), got {self.sigma}")
        if not (0 < self.step <= 0.5):
            raise ScenexError(f"beam step must be in (0, 0.5] cells, got {self.step}")

    def profile(self, r, z) -> np.ndarray:
        """P(occ | cell at range r, measured range z) for a ray that hit at z."""
        g = np.exp(-0.5 * ((np.asarray(r, float) - np.asarray(z, float)) / self.sigma) ** 2)
        return 0.5 + (self.p_occ - 0.5) * g - (0.5 - self.p_emp) * (1.0 - g)

    def trace(self, truth: np.ndarray, pose: CameraPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells seen by every ray of a view and the evidence on each.

        Args:
            truth: ground-truth map, bool ``(rows, cols)``, True = occupied.
            pose: the camera view.

        Returns:
            ``ray`` (int), ``cell`` (flat index) and ``p_occ`` (float) arrays,
            one entry per (ray, cell) pair, for every cell a ray crosses up to
            and including its first hit.
        """
        truth = np.asarray(truth, dtype=bool)
        if truth.ndim != 2:
            raise ScenexError(f"ground-truth map must be 2-D, got shape {truth.shape}")
        rows, cols = truth.shape
        angles = pose.ray_angles()
        t = np.arange(0.0, float(pose.max_range) + 1e-9, self.step)
        pr = pose.position[0] + np.sin(angles)[:, None] * t[None, :]
        pc = pose.position[1] + np.cos(angles)[:, None] * t[None, :]
        r = np.floor(pr).astype(np.int64)
        c = np.floor(pc).astype(np.int64)
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        flat = np.where(inside, r * cols + c, -1)
        occ = np.zeros_like(inside)
        occ[inside] = truth.ravel()[flat[inside]]
        n_ray, n_t = flat.shape
        hit_any = occ.any(axis=1)
        first_hit = np.where(hit_any, occ.argmax(axis=1), n_t)
        # one entry per (ray, cell): keep the first sample of each run of equal cells
        new_cell = np.ones_like(inside)
        new_cell[:, 1:] = flat[:, 1:] != flat[:, :-1]
        keep = inside & new_cell & (np.arange(n_t)[None, :] <= first_hit[:, None])
        ray_id, sample = np.nonzero(keep)
        cell = flat[ray_id, sample]
        # range of a cell = its centre projected on the ray, so the hit cell
        # sits at the Gaussian's peak and its neighbours one cell off
        dr, dc = np.sin(angles), np.cos(angles)
        cr, cc = np.divmod(cell, cols)
        rng_cell = (cr + 0.5 - pose.position[0]) * dr[ray_id] + (cc + 0.5 - pose.position[1]) * dc[ray_id]
        hit_cell = flat[np.arange(n_ray), np.minimum(first_hit, n_t - 1)]
        hr, hc = np.divmod(hit_cell, cols)
        z = (hr + 0.5 - pose.position[0]) * dr + (hc + 0.5 - pose.position[1]) * dc
        p = np.where(hit_any[ray_id], self.profile(rng_cell, z[ray_id]), self.p_emp)
        return ray_id, cell, p

    def observe(self, grid: OccupancyGrid, truth: np.ndarray, pose: CameraPose) -> np.ndarray:
        """Update ``grid`` (Eq. 2) with one synthetic view of ``truth``.

        A view is one measurement: a cell crossed by several rays of the same
        view gets a single update, the mean log-odds of those rays' evidence,
        so that denser ray fans near the camera do not count as more views.

        Returns:
            Bool mask of the cells this view updated.
        """
        if grid.spec.shape != np.shape(truth):
            raise ScenexError(f"ground-truth map shape {np.shape(truth)} does not match grid shape {grid.spec.shape}")
        _, cell, p = self.trace(truth, pose)
        n = grid.spec.size
        count = np.bincount(cell, minlength=n)
        total = np.bincount(cell, weights=logit(p), minlength=n)
        seen = np.flatnonzero(count)
        grid.add_logodds(seen, total[seen] / count[seen])
        mask = np.zeros(n, dtype=bool)
        mask[seen] = True
        return mask.reshape(grid.spec.shape)
