"""``ig``: measurement paths by expected information per unit of travel, knowing a path stops at its first contact.

None of the paper's utilities (Eqs. 8-10) models that a sweep ends at the
first cell that is occupied. This planner scores a candidate path
``p = [c_1 .. c_K]`` (start excluded) by

    G(p) = sum_k w_k g_k,   C(p) = sum_k w_k,   score = G / (C + plan_cost)

* ``w_k = prod_{i<k} (1 - q_i)`` is the probability that the finger is
  still moving when it reaches ``c_k`` (cell ``c_k`` itself is measured
  whether it is free or not; a contact ends the path). ``q_i`` is the
  chance that ``c_i`` stops the path *given that the path got there*, i.e.
  that ``c_{i-1}`` was just found free: the GP's P(occ) of ``c_i`` after
  its rank-one update for a -1 target at ``c_{i-1}``
  (:func:`occupancy_after_free`; ``given_previous``), calibrated
  (:func:`calibrated_occupancy`), 0 on known free cells (the path never
  enters a known occupied one). Why: the GP's marginal P(occ) is 0.5 where
  it knows nothing, so the earlier ``ig`` expected a sweep into unexplored
  space to stop after about two cells and preferred short hops near the
  known cells; but objects are blobs, so after a free cell the next one is
  rarely occupied. Measured after the camera (seeds 1 and 2, 20 scenes
  each, 346 291 pairs of 4-adjacent unknown cells with the first free): the
  second was occupied in 2.8 % (2.3 % where the GP is at its prior,
  P(occ) 0.48-0.52); the GP's after-free update says 0.18 there.
* The calibration: far from any data the GP's latent mean is its prior 0,
  so Eq. 7 gives 0.5 there, yet of the unknown cells the GP put at
  0.48-0.52 after the camera only 17 % were occupied (same scenes; above
  0.55 its P(occ) was about right: 0.49 at 0.55-0.6, 0.97 above 0.95). A
  prior occupied fraction ``p0`` enters as a prior mean ``m0 =
  Phi^-1(p0)`` of the latent, whose weight in the posterior mean is about
  the posterior variance ``V`` (signal variance 1), so ``q = Phi(mu + m0
  V)``, ``mu = Phi^-1(P(occ))``: unchanged where the GP is sure, ``p0``
  where it knows nothing. ``prior_occ = 0.05`` (default) puts the
  after-free stopping chance at the GP's prior at 0.007 (0.1: 0.015, 0.2:
  0.04, against the true 0.023; Brier score over all pairs 0.0291 / 0.0294
  / 0.0303, uncalibrated 0.0505); 0.05, 0.1 and 0.2 tied on the tuning
  seeds (GP AUC 0.95 after 298-307 touches of 40 scenes of seed 1, 314-319
  of seed 2, with plan cost 1.5). Without ``given_previous`` a calibration
  alone (0.2) had not helped (0.95 after 329 / 346 touches against 309 /
  362 on 20 scenes of seeds 1 / 2) and cost 20 % more on the user maps.
* ``g_k`` (next-but-one item) is built from ``g(n)``, the expected
  reduction of the GP's integrated predictive variance over
  the unknown set when cell n is measured (the information
  measure: for a Gaussian the integrated variance is the expected squared
  error of the map the AUC scores, so reducing it is what improves the GP
  map). Measuring an unknown cell n removes its own variance ``V_n`` from
  the unknown set (it becomes known) and, through the GP's rank-one update,
  lowers each unknown cell j by ``cov(j, n)^2 / (V_n + noise_var)``. The
  planner sees only the marginal variances, so ``cov(j, n)`` is taken as
  ``rho(j, n) sqrt(V_j V_n)`` with ``rho`` the SE kernel's correlation
  (Eq. 6), giving the *disk* term ``a_n sum_j rho(j, n)^2 V_j``, ``a_n = V_n /
  (V_n + noise_var)``: a Gaussian filtering of ``V`` over the unknown set
  (``cell_gain(along=False)``). Consecutive cells of a sweep share most of
  their neighbours, so for a cell inside a sweep the neighbour term is
  divided by ``s1 = sum_k exp(-k^2 / l^2)``, the number of cells one
  neighbour is counted for along a straight sweep: the *strip* term, the
  variance removed from a one-cell strip across the path (``cell_gain``).
  A cell with ``V_n <= min_var`` does not join the GP
  (``ExplorationConfig.gp_min_var``), so it has no neighbour term. Known
  cells have ``g = 0``.
* Each cell's variance is weighed by its share of the AUC's pairs
  (:func:`auc_weight`, ``auc_weight=True``): the GP-map AUC counts (occupied,
  free) pairs, so an occupied cell is in ``1 / N_occ`` of them and a free
  one in ``1 / N_free``; with the calibrated P(occ) ``q_j`` the expected
  weight is ``q_j / pi + (1 - q_j) / (1 - pi)``, ``pi`` the map's expected
  occupied fraction (known occupied cells plus ``q`` summed over the unknown
  ones; 0.07-0.14 after the camera on ten seed-1 scenes, whose true occupied
  fraction is 0.14-0.22). An approximation: it counts a cell's pairs, not
  how many of them are still ranked wrongly. A surely occupied cell weighs
  ``(1 - pi) / pi`` times a surely free one (6-13 there), so variance next to
  the objects counts more than in empty unexplored space. Both ``V`` terms
  of ``g`` (the cell's own and its neighbours') carry the weight; the
  roadmap's nodes are still drawn by the unweighted variance (weighted nodes
  were later, round 6). In the Drake loop the blocked mask also holds the
  cells the arm cannot reach (``ExplorationSession.blocked``), which ``pi``
  then counts as occupied.
  Measured in round 6 (``docs/ig_comparison/design_history.md``): on 360
  scenes never tuned on, 16 % fewer touches than U3 to GP AUC 0.95 against
  13 % without it.
* The cells of a path are measured one after the other, and the path only
  reaches ``c_k`` if ``c_{k-1}`` was just measured (and found free). With
  the SE correlation of two adjacent cells ``rho_1 = exp(-1 / (2 l^2))``
  (0.97 at l = 4), measuring ``c_{k-1}`` has already removed the share
  ``rho_1^2 a_{k-1}`` of ``c_k``'s variance (:func:`after_previous`; ``a``
  is 0 where the previous cell is known or does not join the GP). So ``g_k
  = V(c_k) (1 - rho_1^2 a(c_{k-1}))`` plus the strip term of ``c_k`` if
  ``c_{k-1}`` joined the GP (the sweep goes on), else its disk term (the
  first cell of a run into unknown space). Checked against the exact GP (a
  straight sweep of K cells into fresh space, l = 4, 41 x 80 cells; the
  test suite recomputes it): K = 1 / 5 / 20 remove 46.7 / 67.0 / 170.4 of
  integrated variance; this model says 47.9 / 71.5 / 160.1. The earlier
  model (strip term for every cell, all of ``g`` after the first cell scaled
  by ``1 - rho_1^2 a``, 0.105) said 6.6 / 9.5 / 20.4: it undervalued every
  run into fresh space 7-8x against work in nearly measured pockets (in
  seed 2 scene 17, with the roadmap gap below, it swept a 15 x 15 corner
  cell by cell for 250 touches while a fresh region of V 0.87 lay 30 cells
  away). Why the correction was
  wanted at all: the GP takes only about every second or third cell of a
  sweep (the others fall below ``min_var``; in six scenes of seed 1, 1 400
  of 2 400 measurements of U3 and the earliest ``ig`` did not change the
  GP), which the own-variance share and the strip term now model.
* ``C`` is the expected number of measurements the path costs (every cell
  entered is measured), ``plan_cost`` a fixed cost per plan in measurements
  (a re-plan stops the arm; it also keeps paths from shrinking to one cell).

Why variance and not the AUC itself. The GP-map AUC ranks cells; measured
per measurement in six seed-1 scenes (first 400 touches, U3 and ``ig``),
80-95 % of its gain came from the ~10 % of contacts that changed the GP (a
+1 target raising an occluded object's cells past the many free cells the
GP leaves at 0.5), free cells that joined the GP gave 1/40 of that each,
and the 60 % of measurements that did not change the GP gave nothing. A
one-step expected AUC gain (each outcome's rank changes of the cell and,
through the rank-one update, its neighbours, labels from the calibrated
P(occ)) predicted the measured gain of single cells with correlation 0.7
(contacts) and 0.1-0.4 (free), but as a path score it did worse than the
variance (GP AUC 0.95 after 371 / 476 touches on seeds 1 / 2 against 351 /
422) and was 3x slower: an expected contact is by definition not a
surprise, so it steered away from the contacts that pay. Kept: the
variance, with the along-path correction above.

Candidates: every prefix of every path of the PRM's Dijkstra tree
(``core.roadmap``), plus straight sweeps from the start in the four grid
directions up to ``sweep_length`` cells. All are scored by cumulative sums
along the tree, O(cells of the tree). The PRM's nodes are drawn in
proportion to ``V + node_floor mean(V over the reachable cells)``
(:func:`node_weights`, ``node_floor = 1``), not ``V`` alone as U1-U3 draw
them: known free space has ``V ~ 0`` and got no nodes, so where a known band
wider than the 10-cell edge radius lay between the arm and the unknown, the
tree held only the arm's pocket (seed 2 scene 17: 2-3 of 151 nodes
connected in 20 plans in a row). Optional, off by default: edges that avoid
unknown cells whose marginal P(contact) is above ``route_below`` (the tree
is by length, so its path to a region could run through cells likely
occupied where a detour through free cells existed).

How each part was measured and what was tried and not kept (rounds 2-6, with
the figures): ``docs/ig_comparison/design_history.md``.
"""

from __future__ import annotations

import numpy as np
import scipy.ndimage
import scipy.special

from scenex_drake.core.gridpaths import EMPTY_PATH, NEIGHBOURS, check_plan_inputs, nearest, reachable_targets, to_cells
from scenex_drake.core.roadmap import Roadmap, build_roadmap
from scenex_drake.errors import ScenexError

#: q is kept below 1 so that log(1 - q) stays finite
_Q_MAX = 1.0 - 1e-9


def cell_gain(variance: np.ndarray, unknown: np.ndarray, length_scale: float, noise_var: float,
              min_var: float = 0.0, along: bool = True, weight: np.ndarray | None = None) -> np.ndarray:
    """Expected integrated-variance reduction over the unknown set from measuring each cell (module docstring).

    Args:
        variance: GP latent variance per cell, [rows, cols].
        unknown: bool [rows, cols], the unknown set.
        length_scale: SE length scale l of the GP, in cells.
        noise_var: the GP's noise variance (its diagonal term).
        min_var: cells with variance at or below this do not update the GP.
        along: True: the share of one cell of a straight sweep (the neighbour
            term divided by ``s1``); False: a lone measurement (the whole disk).
        weight: per-cell weight of the variance removed there, [rows, cols]
            (:func:`auc_weight`); None: 1 everywhere.

    Returns:
        float [rows, cols], 0 on known cells.
    """
    v = np.clip(np.asarray(variance, dtype=float), 0.0, None) * unknown
    wv = v if weight is None else v * np.asarray(weight, dtype=float)
    sigma = length_scale / np.sqrt(2.0)            # rho^2 = exp(-d^2 / l^2)
    k = np.arange(-int(np.ceil(4 * sigma)), int(np.ceil(4 * sigma)) + 1)
    s1 = np.exp(-(k / length_scale) ** 2).sum()
    # normalised filter * s1^2 = sum_j rho^2 V_j; divided by s1 for the overlap along a sweep
    spread = (s1 if along else s1 ** 2) * scipy.ndimage.gaussian_filter(wv, sigma, mode="constant", truncate=4.0)
    a = np.where(v > min_var, v / (v + noise_var), 0.0)
    return np.where(unknown, wv + a * np.maximum(spread - wv, 0.0), 0.0)


def auc_weight(q: np.ndarray, unknown: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """Weight of each cell's variance: its expected share of the AUC's (occupied, free) pairs (module docstring).

    ``q / pi + (1 - q) / (1 - pi)``, ``q`` the cell's P(occ), ``pi`` the
    expected occupied fraction of the whole map (known occupied cells plus
    ``q`` summed over the unknown ones). Only the ratios matter to the planner.

    Args:
        q: P(occ) per cell (used on unknown cells), [rows, cols].
        unknown, blocked: bool [rows, cols], the unknown set and the known occupied cells.
    """
    unknown = np.asarray(unknown, bool)
    q = np.clip(np.asarray(q, dtype=float), 0.0, 1.0)
    pi = (np.count_nonzero(np.asarray(blocked, bool) & ~unknown) + q[unknown].sum()) / unknown.size
    pi = float(np.clip(pi, 1e-6, 1.0 - 1e-6))
    return q / pi + (1.0 - q) / (1.0 - pi)


def node_weights(variance: np.ndarray, reach: np.ndarray, floor: float) -> np.ndarray:
    """Roadmap sampling weight per cell: ``V + floor * mean(V over reach)`` (module docstring, roadmap).

    ``floor = 0`` gives the variance alone (clipped at 0), as U1-U3 sample.
    """
    v = np.clip(np.asarray(variance, dtype=float), 0.0, None)
    reach = np.asarray(reach, bool)
    return v + floor * (float(v[reach].mean()) if reach.any() else 0.0)


def calibrated_occupancy(probability: np.ndarray, variance: np.ndarray, prior_occ: float) -> np.ndarray:
    """The GP's P(occ) with the prior occupied fraction ``prior_occ`` where it knows nothing (module docstring).

    ``Phi(Phi^-1(p) + Phi^-1(prior_occ) V)``, V the latent variance (clipped
    at 0); ``prior_occ = 0.5`` returns ``p`` unchanged.
    """
    mu = scipy.special.ndtri(np.clip(np.asarray(probability, dtype=float), 1e-12, 1.0 - 1e-12))
    return scipy.special.ndtr(mu + scipy.special.ndtri(prior_occ) * np.clip(np.asarray(variance, float), 0.0, None))


def fallback_occupancy(unknown: np.ndarray, blocked: np.ndarray, length_scale: float) -> np.ndarray:
    """P(occ) of unknown cells without the GP's mean: the Gaussian-weighted occupied fraction of nearby known cells.

    Used when ``plan`` is given no ``probability`` (e.g. by
    ``scripts/bench_planners.py``, which runs no GP); the global occupied
    fraction of the known cells where no known cell is near.
    """
    known = ~unknown
    occ = known & blocked
    if not known.any():
        return np.full(unknown.shape, 0.5)
    prior = occ.sum() / known.sum()
    num = scipy.ndimage.gaussian_filter(occ.astype(float), length_scale, mode="constant")
    den = scipy.ndimage.gaussian_filter(known.astype(float), length_scale, mode="constant")
    weight = np.clip(den / max(den.max(), 1e-12), 0.0, 1.0)
    local = np.where(den > 1e-9, num / np.maximum(den, 1e-12), prior)
    return weight * local + (1.0 - weight) * prior


def after_previous(variance: np.ndarray, unknown: np.ndarray, length_scale: float, noise_var: float,
                   min_var: float = 0.0) -> np.ndarray:
    """Share of a cell's gain left when the 4-neighbour measured just before it is this cell (module docstring).

    Returns ``1 - rho_1^2 a``, float [rows, cols]: ``a = V / (V + noise_var)``
    on unknown cells with ``V > min_var`` (they join the GP when measured),
    else 0 (factor 1); ``rho_1 = exp(-1 / (2 l^2))``.
    """
    v = np.clip(np.asarray(variance, dtype=float), 0.0, None)
    a = np.where(np.asarray(unknown, bool) & (v > min_var), v / (v + noise_var), 0.0)
    return 1.0 - np.exp(-1.0 / length_scale ** 2) * a


def occupancy_after_free(probability: np.ndarray, variance: np.ndarray, unknown: np.ndarray, cells: np.ndarray,
                         prev: np.ndarray, length_scale: float, noise_var: float, min_var: float = 0.0) -> np.ndarray:
    """The GP's P(occ) of each cell in ``cells`` once the 4-neighbour ``prev`` before it was measured free.

    The path only reaches a cell after the one before it was found free; the
    GP's rank-one update for the target -1 at ``p`` moves the latent mean of
    ``c`` by ``rho_1 sqrt(V_c V_p) (-1 - mu_p) / (V_p + noise_var)`` (``mu =
    Phi^-1(P(occ))``, Eq. 7; ``rho_1 = exp(-1 / (2 l^2))``). No change where
    ``prev`` is known or would not join the GP (``V_p <= min_var``).

    Args:
        probability, variance: the GP's P(occ) and latent variance per cell, [rows, cols].
        unknown: bool [rows, cols], the unknown set.
        cells, prev: int (K, 2) cells and the cell measured just before each.
        length_scale, noise_var, min_var: as :func:`cell_gain`.

    Returns:
        float (K,), P(occ) of ``cells`` given ``prev`` free.
    """
    p_all = np.clip(np.asarray(probability, dtype=float), 1e-12, 1.0 - 1e-12)
    v_all = np.clip(np.asarray(variance, dtype=float), 0.0, None)
    c, p = np.asarray(cells).reshape(-1, 2), np.asarray(prev).reshape(-1, 2)
    mu_c = scipy.special.ndtri(p_all[c[:, 0], c[:, 1]])
    mu_p = scipy.special.ndtri(p_all[p[:, 0], p[:, 1]])
    v_c, v_p = v_all[c[:, 0], c[:, 1]], v_all[p[:, 0], p[:, 1]]
    joins = np.asarray(unknown, bool)[p[:, 0], p[:, 1]] & (v_p > min_var)
    shift = np.exp(-0.5 / length_scale ** 2) * np.sqrt(v_c * v_p) * (-1.0 - mu_p) / (v_p + noise_var)
    return scipy.special.ndtr(mu_c + np.where(joins, shift, 0.0))


def path_value(gain_cells: np.ndarray, q_cells: np.ndarray) -> tuple[float, float]:
    """(G, C) of one path: expected gain and expected measurements, given per-cell gains and P(contact)."""
    g = np.asarray(gain_cells, dtype=float)
    q = np.clip(np.asarray(q_cells, dtype=float), 0.0, 1.0)
    w = np.concatenate([[1.0], np.cumprod(1.0 - q)[:-1]]) if q.size else q
    return float(np.sum(w * g)), float(np.sum(w))


def _tree_edges(rm: Roadmap):
    """Tree edges parent -> child in Dijkstra order and their cells (parent's cell excluded), concatenated."""
    n = rm.nodes.shape[0]
    child = np.flatnonzero(np.isfinite(rm.dist) & (np.arange(n) > 0))
    child = child[np.argsort(rm.dist[child], kind="stable")]
    parent = rm.pred[child]
    if child.size == 0:
        return child, parent, np.zeros(0, np.int64), np.zeros(1, np.int64)
    e = np.asarray(rm._edge_id[parent, child]).ravel().astype(np.int64)
    lo, hi = rm.edge_offsets[np.abs(e) - 1], rm.edge_offsets[np.abs(e)]
    length = hi - lo - 1                               # cells after the parent's
    off = np.zeros(child.size + 1, dtype=np.int64)
    np.cumsum(length, out=off[1:])
    seg = np.repeat(np.arange(child.size), length)
    k = np.arange(off[-1]) - off[seg]                  # 0 .. length-1 within the edge
    idx = np.where(e[seg] > 0, lo[seg] + 1 + k, hi[seg] - 2 - k)
    return child, parent, idx, off


class InfoGainPlanner:
    """The ``ig`` strategy (module docstring).

    Args:
        length_scale: SE length scale of the GP, in cells (GpConfig's default 4).
        noise_var: the GP's noise variance (GpConfig's default 0.05).
        min_var: variance at or below which a measured cell does not join the GP.
        n_samples: PRM nodes (PlannerConfig.ig_n_samples, 200), drawn by :func:`node_weights`.
        connect_radius: PRM edge radius in cells.
        sweep_length: longest straight sweep from the start, in cells.
        plan_cost: fixed cost of a plan, in measurements.
        prior_occ: occupied fraction of unexplored space, calibrating the GP's P(occ) (0.5: no calibration).
        given_previous: stopping probability of a path cell given the cell before it found free
            (:func:`occupancy_after_free`); False: the GP's marginal P(occ).
        auc_weight: weigh the variance removed at each cell by :func:`auc_weight`; False: all alike.
        node_floor: PRM nodes are drawn in proportion to ``V + node_floor * mean(V)`` (:func:`node_weights`).
        route_below: PRM edges avoid unknown cells whose P(contact) is above this (1: none avoided).
    """

    name = "ig"
    needs_variance = True
    needs_probability = True

    def __init__(self, length_scale: float = 4.0, noise_var: float = 0.05, min_var: float = 0.2,
                 n_samples: int = 200, connect_radius: float = 10.0, sweep_length: int = 25,
                 plan_cost: float = 3.0, prior_occ: float = 0.05, given_previous: bool = True,
                 node_floor: float = 1.0, route_below: float = 1.0, auc_weight: bool = True):
        for field, v, ok in (("ig_length_scale", length_scale, length_scale > 0),
                             ("ig_noise_var", noise_var, noise_var > 0), ("ig_min_var", min_var, min_var >= 0),
                             ("n_samples", n_samples, int(n_samples) >= 1),
                             ("connect_radius", connect_radius, connect_radius >= 1.0),
                             ("ig_sweep_length", sweep_length, int(sweep_length) >= 1),
                             ("ig_plan_cost", plan_cost, plan_cost >= 0),
                             ("ig_prior_occ", prior_occ, 0.0 < prior_occ < 1.0),
                             ("ig_node_floor", node_floor, node_floor >= 0),
                             ("ig_route_below", route_below, 0.0 < route_below <= 1.0)):
            if not ok:
                raise ScenexError(f"{field} out of range, got {v!r}")
        self.length_scale, self.noise_var, self.min_var = float(length_scale), float(noise_var), float(min_var)
        self.n_samples, self.connect_radius = int(n_samples), float(connect_radius)
        self.sweep_length, self.plan_cost = int(sweep_length), float(plan_cost)
        self.prior_occ = float(prior_occ)
        self.given_previous, self.auc_weight = bool(given_previous), bool(auc_weight)
        self.node_floor, self.route_below = float(node_floor), float(route_below)
        self.last_roadmap: Roadmap | None = None
        self.last_score = float("nan")

    def contact_probability(self, unknown, blocked, variance, probability) -> np.ndarray:
        """q per cell: P(occ) on unknown cells (the GP's calibrated, else ``fallback_occupancy``), 0 elsewhere."""
        if probability is None:
            p = fallback_occupancy(unknown, blocked, self.length_scale)
        else:
            p = np.asarray(probability, dtype=float)
            if p.shape != unknown.shape or not np.all(np.isfinite(p)):
                raise ScenexError(f"probability must be a finite array of shape {unknown.shape}, got {p.shape}")
            p = calibrated_occupancy(p, variance, self.prior_occ)
        return np.where(unknown, np.clip(p, 0.0, _Q_MAX), 0.0)

    def plan(self, start, unknown, blocked, variance, rng, probability=None) -> np.ndarray:
        """The best-scoring candidate path, (K, 2) int 4-adjacent cells from ``start`` (excluded).

        ``probability``: the GP's P(occ) per cell (Eq. 7), optional. Shape
        (0, 2) when no unknown cell is reachable.
        """
        start, unknown, free, variance = check_plan_inputs(start, unknown, blocked, variance, needs_variance=True)
        rows, cols = unknown.shape
        graph, reach, targets = reachable_targets(start, unknown, free)
        if not targets.any():
            return EMPTY_PATH.copy()
        q = self.contact_probability(unknown, ~free, variance, probability)
        weight = auc_weight(q, unknown, ~free) if self.auc_weight else None
        own = np.where(unknown, np.clip(variance, 0.0, None) * (1.0 if weight is None else weight), 0.0)
        # neighbour terms: per cell of a sweep, and of a lone measurement (the first cell of a run)
        strip = cell_gain(variance, unknown, self.length_scale, self.noise_var, self.min_var, weight=weight) - own
        disk = cell_gain(variance, unknown, self.length_scale, self.noise_var, self.min_var, along=False,
                         weight=weight) - own
        left = after_previous(variance, unknown, self.length_scale, self.noise_var, self.min_var)
        pair = self.given_previous and probability is not None

        def terms(cells, prev):
            """Gain and log-survival of each path cell given the cell before it."""
            r, c, lp = cells[:, 0], cells[:, 1], left[prev[:, 0], prev[:, 1]]
            g = own[r, c] * lp + np.where(lp < 1.0, strip[r, c], disk[r, c])
            if pair:
                qc = occupancy_after_free(probability, variance, unknown, cells, prev, self.length_scale,
                                          self.noise_var, self.min_var)
                qc = calibrated_occupancy(qc, variance[cells[:, 0], cells[:, 1]], self.prior_occ)
                qc = np.where(unknown[cells[:, 0], cells[:, 1]], np.clip(qc, 0.0, _Q_MAX), 0.0)
            else:
                qc = q[cells[:, 0], cells[:, 1]]
            return g, np.log1p(-qc)

        best = (-np.inf, None)
        # straight sweeps from the start
        for d in NEIGHBOURS:
            cells = np.asarray(start) + np.arange(1, self.sweep_length + 1)[:, None] * d
            inside = (cells[:, 0] >= 0) & (cells[:, 0] < rows) & (cells[:, 1] >= 0) & (cells[:, 1] < cols)
            cells = cells[np.cumprod(inside) > 0]
            cells = cells[np.cumprod(free[cells[:, 0], cells[:, 1]]) > 0]
            if cells.shape[0] == 0:
                continue
            prev = np.vstack([np.asarray(start)[None], cells[:-1]])
            g, ls = terms(cells, prev)
            w = np.exp(np.concatenate([[0.0], np.cumsum(ls)[:-1]]))
            score = np.cumsum(w * g) / (np.cumsum(w) + self.plan_cost)
            k = int(np.argmax(score))
            if score[k] > best[0]:
                best = (float(score[k]), cells[: k + 1])
        # every prefix of every PRM tree path
        # nodes also in known space; edges off cells likely to end the path only if route_below < 1 (module docstring)
        edge_free = free & ~(q > self.route_below)
        edge_free[start] = True
        rm = build_roadmap(start, edge_free, reach, targets, node_weights(variance, reach, self.node_floor),
                           self.n_samples, self.connect_radius, rng)
        self.last_roadmap = rm
        child, parent, idx, off = _tree_edges(rm)
        if idx.size:
            cells = rm.edge_cells[idx]
            seg = np.repeat(np.arange(child.size), np.diff(off))
            # the cell before each: the previous one on its edge, the parent node's for an edge's first
            prev = np.vstack([cells[:1], cells[:-1]])
            prev[off[:-1]] = rm.nodes[parent]
            g, ls = terms(cells, prev)
            # survival within an edge up to (excluding) each cell, then the cumulative sums per edge
            cum_ls = np.cumsum(ls)
            start_ls = np.r_[0.0, cum_ls][off[:-1]][seg]
            w_in = np.exp(cum_ls - ls - start_ls)
            cg, cc = np.cumsum(w_in * g), np.cumsum(w_in)
            base_g = np.r_[0.0, cg][off[:-1]]
            base_c = np.r_[0.0, cc][off[:-1]]
            loc_g, loc_c = cg - base_g[seg], cc - base_c[seg]
            edge_g, edge_c = loc_g[off[1:] - 1], loc_c[off[1:] - 1]
            edge_ls = cum_ls[off[1:] - 1] - np.r_[0.0, cum_ls][off[:-1]]
            n = rm.nodes.shape[0]
            node_g, node_c, node_ls = np.zeros(n), np.zeros(n), np.zeros(n)
            for i, (j, p) in enumerate(zip(child.tolist(), parent.tolist())):
                sp = np.exp(node_ls[p])
                node_g[j] = node_g[p] + sp * edge_g[i]
                node_c[j] = node_c[p] + sp * edge_c[i]
                node_ls[j] = node_ls[p] + edge_ls[i]
            sp = np.exp(node_ls[parent])[seg]
            score = (node_g[parent][seg] + sp * loc_g) / (node_c[parent][seg] + sp * loc_c + self.plan_cost)
            m = int(np.argmax(score))
            if score[m] > best[0]:
                e = seg[m]
                head = rm.path_to(int(parent[e]))
                best = (float(score[m]), np.concatenate([head, cells[off[e]: m + 1]]))
        self.last_score = best[0]
        if best[1] is None or not best[0] > 0:
            _, path = nearest(graph, start[0] * cols + start[1], targets.ravel())
            return to_cells(path[1:], cols)
        return np.asarray(best[1], dtype=np.int64)
