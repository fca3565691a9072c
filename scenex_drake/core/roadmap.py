"""Active learning over a probabilistic roadmap (Sec. VII-B, Eqs. 8-10).

One plan:

1. **Nodes.** The arm's cell C_s (node 0) plus ``n_samples`` distinct cells
   drawn without replacement (seeded ``rng``) with probability proportional
   to the GP predictive variance. The pool is every free cell connected to
   C_s through free cells (cells no free path reaches cannot be measured, so
   sampling them would waste nodes). If fewer pool cells have a positive
   variance than asked for, all of those are taken; if none has, the pool's
   unknown cells are drawn uniformly.
2. **Edges.** Node pairs at most ``connect_radius`` cells apart (Euclidean,
   ``scipy.spatial.cKDTree``) whose segment, rasterised into a 4-connected
   staircase (:func:`supercover_paths`), touches no blocked cell. Weight =
   number of steps of the staircase (|d_row| + |d_col|), i.e. the number of
   measurements the sweep costs. If no such edge leaves C_s (it often sits in
   known, low-variance space where nothing is sampled), C_s is joined to the
   node nearest by grid distance along a shortest path through free cells.
3. **Dijkstra** from node 0 (``scipy.sparse.csgraph.dijkstra``) gives d(C_s, C_i)
   and the predecessor tree.
4. **Utilities** of every reachable node lying in the unknown set P_u
   (the only candidate targets):

   * U1 (Eq. 8): Sigma_i.
   * U2 (Eq. 9): alpha * Sigma_i / max_j Sigma_j - (1 - alpha) * d_i / max_j d_j.
     Both terms are normalised by their maximum over the candidates, so each
     lies in [0, 1] and alpha weighs comparable quantities whatever the GP's
     signal variance or the grid size.
   * U3 (Eq. 10): sum_{r=1..R} delta^r Sigma_{p(r)} over *every* cell of the
     rasterised path p = [C_{s+1} .. C_i] (r = 1 is the first cell after
     C_s). It is accumulated down the Dijkstra tree: U3(child) = U3(parent) +
     delta^{d(parent)} * (discounted sum over the edge's own cells).

5. The path to the best candidate (ties: lowest node index) is the
   concatenation of the edges' staircases. When no candidate node is
   reachable through the roadmap although reachable unknown cells exist, the
   planner falls back to the grid shortest path to the nearest unknown cell,
   so that exploration never stops early.

Staircase rule: cell centres sit at integer coordinates; the segment crosses a
column boundary at parameter t = (2k+1) / (2|d_col|) and a row boundary at
t = (2m+1) / (2|d_row|), k, m = 0, 1, ...; the steps are taken in order of t
(compared exactly in integers). When both happen at once (the segment passes
through a cell corner) the column step comes first. Every cell the open
segment passes through is on the staircase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from scenex_drake.core.gridpaths import (
    EMPTY_PATH,
    check_plan_inputs,
    grid_graph,
    nearest,
    path_from_predecessors,
    reachable_targets,
    to_cells,
)
from scenex_drake.errors import ScenexError

UTILITIES = ("u1", "u2", "u3")


def _ranks(counts):
    """For items counted per segment: each item's segment and its rank 0.. within it."""
    seg = np.repeat(np.arange(counts.size), counts)
    first = np.cumsum(counts) - counts
    return seg, np.arange(seg.size) - first[seg]


def supercover_paths(p0: np.ndarray, p1: np.ndarray):
    """Rasterises segments between cells into 4-connected staircases, vectorised.

    Args:
        p0, p1: (E, 2) int (row, col) end cells.

    Returns:
        (cells, offsets): ``cells`` (T, 2) int, the staircases one after the
        other, each from its p0 to its p1 inclusive (|d_row| + |d_col| + 1
        cells); segment e is ``cells[offsets[e]:offsets[e+1]]``.
    """
    p0 = np.asarray(p0, dtype=np.int64).reshape(-1, 2)
    p1 = np.asarray(p1, dtype=np.int64).reshape(-1, 2)
    d = p1 - p0
    ar, ac = np.abs(d[:, 0]), np.abs(d[:, 1])
    steps = ar + ac
    e = p0.shape[0]
    offsets = np.zeros(e + 1, dtype=np.int64)
    np.cumsum(steps + 1, out=offsets[1:])
    cells = np.empty((offsets[-1], 2), dtype=np.int64)
    cells[offsets[:-1]] = p0
    if steps.sum() == 0:
        return cells, offsets

    # Merge the column steps k (at t ~ (2k+1) ar) and row steps m (at t ~ (2m+1) ac) of each
    # segment by counting, not sorting: column step k comes after the row steps with
    # (2m+1) ac < (2k+1) ar, row step m after the column steps with (2k+1) ar <= (2m+1) ac
    # (a corner: the column first).
    seg_c, k = _ranks(ac)
    seg_r, m = _ranks(ar)
    ar_c, ac_c = ar[seg_c], ac[seg_c]
    x = (2 * k + 1) * ar_c - ac_c
    pos_c = k + np.clip(-(-x // (2 * ac_c)), 0, ar_c)
    ar_r, ac_r = ar[seg_r], ac[seg_r]
    y = (2 * m + 1) * ac_r - ar_r
    pos_r = m + np.clip(y // (2 * ar_r) + 1, 0, ac_r)
    first_step = np.cumsum(steps) - steps          # index of each segment's first step
    delta = np.zeros((int(steps.sum()), 2), dtype=np.int64)
    delta[first_step[seg_c] + pos_c, 1] = np.sign(d[seg_c, 1])
    delta[first_step[seg_r] + pos_r, 0] = np.sign(d[seg_r, 0])
    seg = np.repeat(np.arange(e), steps)
    run = np.cumsum(delta, axis=0)
    base = np.zeros((e, 2), dtype=np.int64)
    has = steps > 0
    base[has] = run[first_step[has]] - delta[first_step[has]]
    rank = np.arange(seg.size) - first_step[seg]
    cells[offsets[seg] + 1 + rank] = p0[seg] + run - base[seg]
    return cells, offsets


def supercover(p0, p1) -> np.ndarray:
    """One staircase from cell ``p0`` to ``p1`` inclusive, (L+1, 2) int."""
    cells, _ = supercover_paths(np.asarray([p0]), np.asarray([p1]))
    return cells


def discounted_utility(path_variance, delta: float) -> float:
    """Eq. 10 for one path: sum_{r=1..R} delta^r Sigma_{p(r)}, ``path_variance[r-1] = Sigma_{p(r)}``."""
    v = np.asarray(path_variance, dtype=float)
    return float(np.sum(delta ** np.arange(1, v.size + 1) * v))


def sample_nodes(variance: np.ndarray, pool: np.ndarray, unknown: np.ndarray, n: int,
                 rng: np.random.Generator) -> np.ndarray:
    """Flat indices of up to ``n`` distinct pool cells drawn in proportion to variance."""
    idx = np.flatnonzero(pool)
    w = np.clip(variance.ravel()[idx], 0.0, None)
    if not np.any(w > 0):
        idx = np.flatnonzero(pool & unknown)
        w = np.ones(idx.size)
    k = min(int(n), int(np.count_nonzero(w > 0)))
    if k == 0:
        return np.zeros(0, dtype=np.int64)
    return rng.choice(idx, size=k, replace=False, p=w / w.sum())


@dataclass
class Roadmap:
    """A PRM over the planning grid with its Dijkstra tree from node 0 (the start).

    Attributes:
        nodes: (n, 2) int cells; ``nodes[0]`` is the start.
        edges: (E, 2) node indices (i < j).
        edge_cells, edge_offsets: staircase of edge e (from ``nodes[edges[e, 0]]``
            to ``nodes[edges[e, 1]]``) is ``edge_cells[edge_offsets[e]:edge_offsets[e+1]]``.
        dist: (n,) path length from the start in cells (inf: not connected).
        pred: (n,) Dijkstra predecessor node (-9999 for the start / unconnected).
    """

    nodes: np.ndarray
    edges: np.ndarray
    edge_cells: np.ndarray
    edge_offsets: np.ndarray
    dist: np.ndarray
    pred: np.ndarray
    _edge_id: csr_matrix

    def edge_path(self, i: int, j: int) -> np.ndarray:
        """Staircase from node i to node j (both ends included)."""
        e = int(self._edge_id[i, j])
        if e == 0:
            raise KeyError(f"no roadmap edge between nodes {i} and {j}")
        cells = self.edge_cells[self.edge_offsets[abs(e) - 1]:self.edge_offsets[abs(e)]]
        return cells if e > 0 else cells[::-1]

    def node_path(self, j: int) -> np.ndarray:
        """Node indices 0 .. j along the Dijkstra tree."""
        return path_from_predecessors(self.pred, 0, int(j))

    def path_to(self, j: int) -> np.ndarray:
        """(K, 2) cells from the start (excluded) to node j (included)."""
        hops = self.node_path(j)
        if hops.size == 1:
            return EMPTY_PATH.copy()
        return np.concatenate([self.edge_path(a, b)[1:] for a, b in zip(hops[:-1], hops[1:])])

    def edge_sums(self, variance: np.ndarray, delta: float):
        """Per edge, sum_{k=1..L} delta^k Sigma of its cells walked forward (i->j) and backward."""
        off = self.edge_offsets
        v = variance[self.edge_cells[:, 0], self.edge_cells[:, 1]]
        seg = np.repeat(np.arange(off.size - 1), np.diff(off))
        k = np.arange(v.size) - off[seg]
        length = (np.diff(off) - 1)[seg]
        fwd = np.where(k >= 1, delta ** k.astype(float), 0.0) * v
        bwd = np.where(k <= length - 1, delta ** (length - k).astype(float), 0.0) * v
        return np.add.reduceat(fwd, off[:-1]), np.add.reduceat(bwd, off[:-1])


def build_roadmap(start, free: np.ndarray, pool: np.ndarray, unknown: np.ndarray,
                  variance: np.ndarray, n_samples: int, connect_radius: float,
                  rng: np.random.Generator, connect_start: bool = True) -> Roadmap:
    """Samples nodes, connects them through free cells and runs Dijkstra from the start.

    Args:
        start: (row, col) of the arm, node 0.
        free: bool [rows, cols], cells an edge may pass through.
        pool: bool, cells nodes may be sampled from (the start is excluded).
        unknown: bool, the unknown set (used only by the all-zero-variance fallback).
        variance: float, GP predictive variance per cell.
        n_samples: number of sampled nodes (fewer if the pool is smaller).
        connect_radius: maximum Euclidean node distance of an edge, in cells.
        rng: the random generator for sampling.
        connect_start: when no straight edge leaves the start, join it to the
            nearest node (grid distance) by a shortest path through free cells.
    """
    rows, cols = free.shape
    pool = pool.copy()
    pool[start] = False
    picked = sample_nodes(variance, pool, unknown, n_samples, rng)
    nodes = np.vstack([np.asarray(start, dtype=np.int64)[None], np.stack(np.divmod(picked, cols), axis=1)])
    n = nodes.shape[0]
    pairs = cKDTree(nodes).query_pairs(r=float(connect_radius), output_type="ndarray")
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    cells, offsets = supercover_paths(nodes[pairs[:, 0]], nodes[pairs[:, 1]])
    if pairs.shape[0]:
        clear = np.logical_and.reduceat(free[cells[:, 0], cells[:, 1]], offsets[:-1])
        keep = np.flatnonzero(clear)
        pairs = pairs[keep]
        seg_len = np.diff(offsets)[keep]
        cells = cells[np.repeat(clear, np.diff(offsets))]
        offsets = np.zeros(keep.size + 1, dtype=np.int64)
        np.cumsum(seg_len, out=offsets[1:])
    if connect_start and n > 1 and not np.any(pairs == 0):
        # no straight edge leaves the start (e.g. it sits in known, low-variance space
        # where nothing was sampled): join it to the nearest node by a grid shortest path
        node_mask = np.zeros(rows * cols, dtype=bool)
        node_mask[nodes[1:, 0] * cols + nodes[1:, 1]] = True
        hit, link = nearest(grid_graph(free), start[0] * cols + start[1], node_mask)
        if hit is not None:
            j = 1 + int(np.flatnonzero(nodes[1:, 0] * cols + nodes[1:, 1] == hit)[0])
            pairs = np.vstack([pairs, [[0, j]]])
            cells = np.vstack([cells, to_cells(link, cols)])
            offsets = np.r_[offsets, offsets[-1] + link.size]
    weight = (np.diff(offsets) - 1).astype(float)
    a, b = pairs[:, 0], pairs[:, 1]
    graph = coo_matrix((np.r_[weight, weight], (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()
    eid = np.arange(1, pairs.shape[0] + 1)
    edge_id = coo_matrix((np.r_[eid, -eid], (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()
    dist, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
    return Roadmap(nodes, pairs, cells, offsets, dist, pred, edge_id)


def utilities(roadmap: Roadmap, variance: np.ndarray, candidates: np.ndarray, utility: str,
              alpha: float = 0.5, delta: float = 0.9) -> np.ndarray:
    """U1/U2/U3 of the candidate nodes (Eqs. 8-10); see the module docstring.

    Args:
        candidates: int node indices (reachable, in P_u, not the start).

    Returns:
        (len(candidates),) utilities.
    """
    cand = np.asarray(candidates, dtype=np.int64)
    nodes = roadmap.nodes
    sigma = variance[nodes[cand, 0], nodes[cand, 1]]
    if utility == "u1":
        return sigma
    if utility == "u2":
        d = roadmap.dist[cand]
        s_max = sigma.max() if sigma.size and sigma.max() > 0 else 1.0
        d_max = d.max() if d.size and d.max() > 0 else 1.0
        return alpha * sigma / s_max - (1.0 - alpha) * d / d_max
    if utility != "u3":
        raise ScenexError(f"utility must be one of {', '.join(UTILITIES)}, got {utility!r}")
    fwd, bwd = roadmap.edge_sums(variance, delta)
    u3 = np.full(nodes.shape[0], np.nan)
    u3[0] = 0.0
    reach = np.flatnonzero(np.isfinite(roadmap.dist) & (np.arange(nodes.shape[0]) > 0))
    reach = reach[np.argsort(roadmap.dist[reach], kind="stable")]  # parents before children
    parent = roadmap.pred[reach]
    e = np.asarray(roadmap._edge_id[parent, reach]).ravel().astype(np.int64)
    inc = np.where(e > 0, fwd[np.abs(e) - 1], bwd[np.abs(e) - 1]) * delta ** roadmap.dist[parent]
    for j, p, x in zip(reach.tolist(), parent.tolist(), inc.tolist()):
        u3[j] = u3[p] + x
    return u3[cand]


class RoadmapPlanner:
    """Active-learning measurement paths over a PRM (Sec. VII-B).

    Args:
        utility: ``"u1"``, ``"u2"`` or ``"u3"`` (Eqs. 8, 9, 10).
        alpha: U2 trade-off, 0 < alpha < 1.
        delta: U3 discount, 0 < delta < 1.
        n_samples: number of sampled PRM nodes.
        connect_radius: PRM edge radius in cells.
    """

    needs_variance = True

    def __init__(self, utility: str = "u3", alpha: float = 0.5, delta: float = 0.9,
                 n_samples: int = 150, connect_radius: float = 10.0):
        if utility not in UTILITIES:
            raise ScenexError(f"utility must be one of {', '.join(UTILITIES)}, got {utility!r}")
        if not 0.0 < alpha < 1.0:
            raise ScenexError(f"alpha must lie strictly between 0 and 1 (Eq. 9), got {alpha!r}")
        if not 0.0 < delta < 1.0:
            raise ScenexError(f"delta must lie strictly between 0 and 1 (Eq. 10), got {delta!r}")
        if int(n_samples) < 1:
            raise ScenexError(f"n_samples must be a positive number of PRM nodes, got {n_samples!r}")
        if not connect_radius >= 1.0:
            raise ScenexError(f"connect_radius must be at least 1 cell, got {connect_radius!r}")
        self.name = utility
        self.utility = utility
        self.alpha, self.delta = float(alpha), float(delta)
        self.n_samples, self.connect_radius = int(n_samples), float(connect_radius)
        self.last_roadmap: Roadmap | None = None

    def plan(self, start, unknown, blocked, variance, rng) -> np.ndarray:
        """Path from ``start`` (excluded) to the best reachable unknown roadmap node.

        Returns an (K, 2) int array of 4-adjacent (row, col) cells, or shape
        (0, 2) when no unknown cell is reachable.
        """
        start, unknown, free, variance = check_plan_inputs(start, unknown, blocked, variance,
                                                           needs_variance=True)
        rows, cols = unknown.shape
        graph, reach, targets = reachable_targets(start, unknown, free)
        if not targets.any():
            return EMPTY_PATH.copy()
        rm = build_roadmap(start, free, reach, targets, variance, self.n_samples,
                           self.connect_radius, rng)
        self.last_roadmap = rm
        cand = np.flatnonzero(np.isfinite(rm.dist) & targets[rm.nodes[:, 0], rm.nodes[:, 1]])
        if cand.size == 0:
            _, path = nearest(graph, start[0] * cols + start[1], targets.ravel())
            return to_cells(path[1:], cols)
        u = utilities(rm, variance, cand, self.utility, self.alpha, self.delta)
        return rm.path_to(int(cand[int(np.argmax(u))]))
