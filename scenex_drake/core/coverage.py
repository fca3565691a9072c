"""Spanning Tree Coverage (Sec. VII-A; Gabriely & Rimon 2001).

The planning grid has cells of the tool size d. STC groups them into *blocks*
of 2x2 cells (size 2d): block ``(R, C)`` holds cells ``(2R+i, 2C+j)``,
``i, j in {0, 1}``. A grid with an odd number of rows or columns gets a last
row/column of half blocks; their missing cells are *virtual* (outside the grid).

Rules chosen where the paper is silent:

* **Vertices.** A block is a vertex of G(V, E) when it holds at least one cell
  of the unknown set P_u that is free (not blocked) and reachable from the arm
  through free cells.
* **Edges.** Two 4-neighbouring vertex blocks are joined when at least one pair
  of facing cells across their shared side is free and reachable, i.e. the
  finger can cross from one block to the other.
* **Tree.** All edges weigh 1, so every spanning tree is minimal. Prim's
  algorithm (:func:`prim_spanning_forest`) runs on a binary heap keyed by
  (weight, insertion counter); with uniform weights that FIFO tie-break makes
  it grow the tree breadth-first from the root (the arm's block), and it is
  deterministic. ``mst="scipy"`` uses ``scipy.sparse.csgraph.minimum_spanning_tree``
  instead (Kruskal-like): with uniform weights its tree has the same total
  weight |V|-1, so it is an equally valid MST; only its shape (hence the
  visiting order) differs.
* **Circumnavigation.** Each vertex block contributes a 4-cycle of its cells;
  each tree edge replaces the two facing sides of its blocks by the two
  crossing edges. The result is one cycle per tree through every cell of its
  blocks that runs around the tree (the classic STC construction, built here
  with array operations; no recursion). It is oriented **counter-clockwise in
  the table frame** (x = col to the right, y = row up, seen from above; the
  shoelace area of the cell centres is positive), so the tree is always on the
  finger's left. On a plot with row 0 at the *top* (``imshow`` default) the
  tour therefore looks clockwise.
* **Partial blocks.** Cells of a vertex block that are blocked, unreachable or
  virtual are dropped from the cycle, and the cells before and after each gap
  are joined by a shortest path through free cells (a local detour of a few
  cells, usually around the missing corner). Free but *known* cells of vertex
  blocks stay on the tour: the finger passes them (and re-measures them) to
  keep the sweep continuous.
* **Start and components.** The tour starts and ends at the arm's cell. When
  that cell is not on a cycle (its block has nothing unknown) the finger first
  goes to the nearest cycle cell by a shortest path through free cells. When
  G has several connected components, the nearest remaining one (shortest path
  from where the previous tour closed) is toured next; at the end the finger
  returns to its start. Unknown cells that no free path reaches are ignored.

Re-planning after a contact is just another call of :meth:`SpanningTreeCoverage.plan`
with the updated grid and the arm's current cell.
"""

from __future__ import annotations

import heapq

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order, minimum_spanning_tree

from scenex_drake.core.gridpaths import EMPTY_PATH, bfs, check_plan_inputs, reachable_targets, stitch, to_cells
from scenex_drake.errors import ScenexError

MST_METHODS = ("prim", "scipy")


def block_graph(targets: np.ndarray, passable: np.ndarray):
    """Vertices and candidate edges of the STC graph on 2x2 blocks.

    Args:
        targets: bool [rows, cols], cells that must be covered.
        passable: bool [rows, cols], cells the finger may enter.

    Returns:
        (vertex, h_ok, v_ok): ``vertex`` bool [BR, BC]; ``h_ok`` bool
        [BR, BC-1], edge between blocks (R, C) and (R, C+1); ``v_ok`` bool
        [BR-1, BC], edge between (R, C) and (R+1, C).
    """
    rows, cols = targets.shape
    br, bc = (rows + 1) // 2, (cols + 1) // 2
    t = np.zeros((2 * br, 2 * bc), dtype=bool)
    p = np.zeros_like(t)
    t[:rows, :cols] = targets
    p[:rows, :cols] = passable
    vertex = t.reshape(br, 2, bc, 2).any(axis=(1, 3))
    # facing cells: column 2C+1 of block C against column 2C+2 of block C+1
    cross_h = p[:, 1:-1:2] & p[:, 2::2]                       # [2BR, BC-1]
    h_ok = cross_h.reshape(br, 2, bc - 1).any(axis=1) & vertex[:, :-1] & vertex[:, 1:]
    cross_v = p[1:-1:2, :] & p[2::2, :]                       # [BR-1, 2BC]
    v_ok = cross_v.reshape(br - 1, bc, 2).any(axis=2) & vertex[:-1, :] & vertex[1:, :]
    return vertex, h_ok, v_ok


def prim_spanning_forest(vertex: np.ndarray, h_ok: np.ndarray, v_ok: np.ndarray, root=None):
    """Prim's algorithm on the block graph with uniform weights (a forest if disconnected).

    The heap is keyed by (weight, insertion counter); the weight is always 1,
    so edges leave the heap in insertion order and the tree grows breadth-first
    from ``root``. Components not containing ``root`` are grown from their
    lowest-index block. Iterative (no recursion).

    Args:
        vertex, h_ok, v_ok: as returned by :func:`block_graph`.
        root: (R, C) block to grow the first tree from, or None.

    Returns:
        (h_tree, v_tree): bool arrays shaped like ``h_ok`` and ``v_ok``
        marking the tree edges.
    """
    br, bc = vertex.shape
    n = br * bc
    idx = np.arange(n).reshape(br, bc)
    # neighbour lists as plain Python lists: the loop below is scalar work
    nbrs: list[list[int]] = [[] for _ in range(n)]
    for ok, a, b in ((h_ok, idx[:, :-1], idx[:, 1:]), (v_ok, idx[:-1, :], idx[1:, :])):
        for u, w in zip(a[ok].tolist(), b[ok].tolist()):
            nbrs[u].append(w)
            nbrs[w].append(u)
    # fixed push order: +col, +row, -col, -row (any fixed order gives a valid BFS tree)
    rank = {1: 0, bc: 1, -1: 2, -bc: 3}
    for u, lst in enumerate(nbrs):
        lst.sort(key=lambda w, u=u: rank[w - u])
    in_tree = (~vertex).ravel().tolist()  # non-vertices count as done
    roots = [] if root is None or not vertex[tuple(root)] else [int(idx[tuple(root)])]
    roots += np.flatnonzero(vertex.ravel()).tolist()
    parent = [-1] * n
    counter = 0
    heap: list = []
    for rt in roots:
        if in_tree[rt]:
            continue
        in_tree[rt] = True
        new = rt
        while True:
            for w in nbrs[new]:
                if not in_tree[w]:
                    heapq.heappush(heap, (1, counter, new, w))
                    counter += 1
            new = -1
            while heap:
                _, _, u, w = heapq.heappop(heap)
                if not in_tree[w]:
                    in_tree[w] = True
                    parent[w] = u
                    new = w
                    break
            if new < 0:
                break
    child = np.flatnonzero(np.array(parent) >= 0)
    par = np.array(parent)[child]
    lo, hi = np.minimum(child, par), np.maximum(child, par)
    h_tree = np.zeros_like(h_ok)
    v_tree = np.zeros_like(v_ok)
    horiz = lo // bc == hi // bc  # same block row (bc may be 1)
    h_tree[lo[horiz] // bc, lo[horiz] % bc] = True
    v_tree[lo[~horiz] // bc, lo[~horiz] % bc] = True
    return h_tree, v_tree


def scipy_spanning_forest(vertex: np.ndarray, h_ok: np.ndarray, v_ok: np.ndarray, root=None):
    """Same contract as :func:`prim_spanning_forest`, using scipy's MST (``root`` unused)."""
    br, bc = vertex.shape
    idx = np.arange(br * bc).reshape(br, bc)
    a = np.concatenate([idx[:, :-1][h_ok], idx[:-1, :][v_ok]])
    b = np.concatenate([idx[:, 1:][h_ok], idx[1:, :][v_ok]])
    g = coo_matrix((np.ones(a.size), (a, b)), shape=(br * bc, br * bc)).tocsr()
    t = minimum_spanning_tree(g).tocoo()
    lo, hi = np.minimum(t.row, t.col), np.maximum(t.row, t.col)
    h_tree = np.zeros_like(h_ok)
    v_tree = np.zeros_like(v_ok)
    horiz = lo // bc == hi // bc  # same block row (bc may be 1)
    hr, hc = np.divmod(lo[horiz], bc)
    h_tree[hr, hc] = True
    vr, vc = np.divmod(lo[~horiz], bc)
    v_tree[vr, vc] = True
    return h_tree, v_tree


def circumnavigation_graph(vertex: np.ndarray, h_tree: np.ndarray, v_tree: np.ndarray):
    """Cycle edges around the spanning forest on the (virtual) cell grid.

    Returns:
        A symmetric csr adjacency on the ``2BR x 2BC`` cell grid (flat index
        ``row * 2BC + col``): every cell of a vertex block has degree 2 and
        the cells around each tree form one cycle.
    """
    br, bc = vertex.shape
    ec = 2 * bc
    R, C = np.nonzero(vertex)
    r0, c0 = 2 * R, 2 * C
    # which sides of each vertex block face a tree edge
    tree_lo_r = np.zeros_like(vertex)
    tree_lo_r[1:, :] = v_tree   # edge to (R-1, C)
    tree_hi_r = np.zeros_like(vertex)
    tree_hi_r[:-1, :] = v_tree  # edge to (R+1, C)
    tree_lo_c = np.zeros_like(vertex)
    tree_lo_c[:, 1:] = h_tree   # edge to (R, C-1)
    tree_hi_c = np.zeros_like(vertex)
    tree_hi_c[:, :-1] = h_tree  # edge to (R, C+1)
    a_parts, b_parts = [], []

    def side(mask, ra, ca, rb, cb):
        a_parts.append((ra * ec + ca)[mask])
        b_parts.append((rb * ec + cb)[mask])

    side(~tree_lo_r[R, C], r0, c0, r0, c0 + 1)              # row 2R side
    side(~tree_hi_r[R, C], r0 + 1, c0, r0 + 1, c0 + 1)      # row 2R+1 side
    side(~tree_lo_c[R, C], r0, c0, r0 + 1, c0)              # col 2C side
    side(~tree_hi_c[R, C], r0, c0 + 1, r0 + 1, c0 + 1)      # col 2C+1 side
    hr, hc = np.nonzero(h_tree)                              # crossings to the block at C+1
    for i in (0, 1):
        a_parts.append((2 * hr + i) * ec + 2 * hc + 1)
        b_parts.append((2 * hr + i) * ec + 2 * hc + 2)
    vr, vc = np.nonzero(v_tree)                              # crossings to the block at R+1
    for j in (0, 1):
        a_parts.append((2 * vr + 1) * ec + 2 * vc + j)
        b_parts.append((2 * vr + 2) * ec + 2 * vc + j)
    a = np.concatenate(a_parts)
    b = np.concatenate(b_parts)
    n = 4 * br * bc
    return coo_matrix((np.ones(2 * a.size), (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()


def signed_area(cells: np.ndarray) -> float:
    """Shoelace area of the closed polygon through (row, col) cells, x = col, y = row.

    Positive for a counter-clockwise tour in the table frame.
    """
    cells = np.asarray(cells, dtype=float)
    x, y = cells[:, 1], cells[:, 0]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _oriented_cycle(cyc_graph, entry_virtual: int, ec: int) -> np.ndarray:
    """Cycle through ``entry_virtual`` (flat index on the virtual grid), CCW, starting there."""
    # on a cycle graph a depth-first order from one node walks the cycle
    order = depth_first_order(cyc_graph, entry_virtual, directed=True, return_predecessors=False)
    cells = np.stack(np.divmod(order, ec), axis=1)
    if signed_area(cells) < 0:
        order = np.r_[order[:1], order[:0:-1]]
    return order


class SpanningTreeCoverage:
    """STC measurement paths (Sec. VII-A). See the module docstring for the rules.

    Args:
        mst: ``"prim"`` (heap-based Prim, the paper's choice) or ``"scipy"``.
        return_to_start: close the tour at the arm's cell (the paper's circular
            path). False ends it where the last component's tour closes.
    """

    name = "stc"
    needs_variance = False

    def __init__(self, mst: str = "prim", return_to_start: bool = True):
        if mst not in MST_METHODS:
            raise ScenexError(f"mst must be one of {', '.join(MST_METHODS)}, got {mst!r}")
        self.mst = mst
        self.return_to_start = bool(return_to_start)
        self._forest = prim_spanning_forest if mst == "prim" else scipy_spanning_forest

    def plan(self, start, unknown, blocked, variance=None, rng=None) -> np.ndarray:
        """Coverage path from ``start`` (excluded) over the reachable unknown cells.

        ``variance`` and ``rng`` are unused (STC is deterministic). Returns an
        (K, 2) int array of 4-adjacent (row, col) cells ending at ``start``,
        or shape (0, 2) when no reachable unknown cell is left.
        """
        start, unknown, free, _ = check_plan_inputs(start, unknown, blocked)
        rows, cols = unknown.shape
        graph, reach, targets = reachable_targets(start, unknown, free)
        if not targets.any():
            return EMPTY_PATH.copy()
        vertex, h_ok, v_ok = block_graph(targets, reach)
        root = (start[0] // 2, start[1] // 2)
        h_tree, v_tree = self._forest(vertex, h_ok, v_ok, root)
        cyc = circumnavigation_graph(vertex, h_tree, v_tree)
        br, bc = vertex.shape
        ec = 2 * bc
        # virtual cell -> real flat index, or -1 when virtual / blocked / unreachable
        vr, vc = np.divmod(np.arange(4 * br * bc), ec)
        real = (vr < rows) & (vc < cols)
        to_real = np.full(4 * br * bc, -1, dtype=np.int64)
        ok = real.copy()
        ok[real] = reach[vr[real], vc[real]]
        to_real[ok] = vr[ok] * cols + vc[ok]
        on_cycle = np.asarray(cyc.getnnz(axis=1) > 0) & ok
        _, label = connected_components(cyc, directed=False)
        remaining = np.unique(label[on_cycle])
        seq = [np.array([start[0] * cols + start[1]])]
        here = seq[0][0]
        while remaining.size:
            # the nearest cell of a cycle not toured yet (BFS order = distance order)
            cand = np.zeros(rows * cols, dtype=bool)
            cand[to_real[on_cycle & np.isin(label, remaining)]] = True
            order, _ = bfs(graph, here)
            entry = int(order[cand[order]][0])
            entry_v = (entry // cols) * ec + entry % cols
            order = _oriented_cycle(cyc, entry_v, ec)
            tour = to_real[order]
            tour = tour[tour >= 0]
            seq.append(tour)
            seq.append(tour[:1])  # close the cycle at its entry
            here = int(tour[0])
            remaining = remaining[remaining != label[entry_v]]
        if self.return_to_start:
            seq.append(seq[0])
        path = stitch(np.concatenate(seq), graph, cols)
        return to_cells(path[1:], cols)
