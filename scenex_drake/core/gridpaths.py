"""4-connected cell graphs and shortest cell paths shared by the planners.

Cells are flattened row-major (``node = row * cols + col``) so that the
scipy.sparse.csgraph routines can work on them. Every edge joins two
4-neighbouring *free* cells and has weight 1, so a shortest path is a shortest
finger sweep measured in cells.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

from scenex_drake.errors import ScenexError

#: the four neighbour offsets (d_row, d_col)
NEIGHBOURS = np.array([(1, 0), (-1, 0), (0, 1), (0, -1)], dtype=np.int64)

EMPTY_PATH = np.zeros((0, 2), dtype=np.int64)


def check_plan_inputs(start, unknown, blocked, variance=None, needs_variance=False):
    """Validates the arguments of ``Planner.plan`` and returns them as arrays.

    Returns:
        (start, unknown, free, variance): ``start`` as a (row, col) tuple of
        ints, ``unknown`` a bool array, ``free = ~blocked`` with the start cell
        forced free (the finger is there, so it can be there), and ``variance``
        a float array or None.
    """
    unknown = np.asarray(unknown, dtype=bool)
    blocked = np.asarray(blocked, dtype=bool)
    if unknown.ndim != 2:
        raise ScenexError(f"unknown must be a 2-D bool array [rows, cols], got shape {unknown.shape}")
    if blocked.shape != unknown.shape:
        raise ScenexError(f"blocked must have the shape of unknown {unknown.shape}, got {blocked.shape}")
    if len(start) != 2:
        raise ScenexError(f"start must be a (row, col) cell, got {start!r}")
    r, c = int(start[0]), int(start[1])
    if not (0 <= r < unknown.shape[0] and 0 <= c < unknown.shape[1]):
        raise ScenexError(f"start cell {(r, c)} lies outside the planning grid of shape {unknown.shape}")
    if variance is not None:
        variance = np.asarray(variance, dtype=float)
        if variance.shape != unknown.shape:
            raise ScenexError(f"variance must have the shape of unknown {unknown.shape}, got {variance.shape}")
        if not np.all(np.isfinite(variance)):
            raise ScenexError("variance must be finite in every cell")
    elif needs_variance:
        raise ScenexError("this planner needs the GP predictive variance, got variance=None")
    free = ~blocked
    free[r, c] = True
    return (r, c), unknown, free, variance


def grid_graph(free: np.ndarray) -> csr_matrix:
    """Symmetric 4-connected graph over the free cells, unit weights."""
    rows, cols = free.shape
    n = rows * cols
    f = np.asarray(free, dtype=bool)
    # each cell's neighbours in increasing node order (up, left, right, down), written
    # straight into CSR with sorted indices: no COO sort on every plan
    nb = np.zeros((rows, cols, 4), dtype=bool)
    nb[1:, :, 0] = f[1:] & f[:-1]
    nb[:, 1:, 1] = f[:, 1:] & f[:, :-1]
    nb[:, :-1, 2] = nb[:, 1:, 1]
    nb[:-1, :, 3] = nb[1:, :, 0]
    nb = nb.reshape(n, 4)
    indices = (np.arange(n)[:, None] + np.array([-cols, -1, 1, cols]))[nb]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(nb.sum(axis=1), out=indptr[1:])
    return csr_matrix((np.ones(indices.size), indices, indptr), shape=(n, n))


def reachable_from(graph: csr_matrix, shape, start) -> np.ndarray:
    """Bool mask of the cells connected to ``start`` through free cells."""
    s = start[0] * shape[1] + start[1]
    order = breadth_first_order(graph, s, directed=True, return_predecessors=False)
    mask = np.zeros(shape[0] * shape[1], dtype=bool)
    mask[order] = True
    return mask.reshape(shape)


def reachable_targets(start, unknown: np.ndarray, free: np.ndarray):
    """The grid graph over ``free``, the cells reachable from ``start``, and the
    unknown reachable cells other than ``start`` (what a plan may aim at)."""
    graph = grid_graph(free)
    reach = reachable_from(graph, unknown.shape, start)
    targets = unknown & reach
    targets[start] = False
    return graph, reach, targets


def path_from_predecessors(pred: np.ndarray, src: int, dst: int) -> np.ndarray:
    """Flat node path ``src .. dst`` (both included) from a predecessor row."""
    out = [dst]
    node = dst
    while node != src:
        node = int(pred[node])
        if node < 0:
            raise ValueError(f"node {dst} is not reachable from {src}")
        out.append(node)
    return np.array(out[::-1], dtype=np.int64)


def bfs(graph: csr_matrix, src: int):
    """Breadth-first search from one flat node.

    Returns:
        (order, pred): the reached nodes in order of non-decreasing step
        distance from ``src`` (so the first node of a set in ``order`` is its
        nearest), and the predecessor array of a shortest-path tree (-9999 for
        ``src`` and unreached nodes). Much cheaper than Dijkstra on unit weights.
    """
    return breadth_first_order(graph, int(src), directed=True, return_predecessors=True)


def nearest(graph: csr_matrix, src: int, mask_flat: np.ndarray):
    """Nearest node of ``mask_flat`` (bool over flat nodes) from ``src`` and the path to it.

    Returns:
        (node, path) with ``path`` the flat nodes src .. node, or (None, None)
        when no node of the mask is reachable.
    """
    order, pred = bfs(graph, src)
    hit = order[mask_flat[order]]
    if hit.size == 0:
        return None, None
    return int(hit[0]), path_from_predecessors(pred, int(src), int(hit[0]))


def stitch(seq: np.ndarray, graph: csr_matrix, cols: int) -> np.ndarray:
    """Joins a sequence of flat cells into a 4-adjacent sweep.

    Consecutive cells that are not 4-neighbours are joined by a shortest path
    through free cells (a breadth-first search per gap; every cell of ``seq``
    must lie in one free component). A diagonal gap whose corner cell is free
    is closed through that corner directly.

    Returns:
        The flat cell sequence with the gaps filled (consecutive duplicates
        removed).
    """
    seq = np.asarray(seq, dtype=np.int64)
    if seq.size == 0:
        return seq
    seq = seq[np.r_[True, seq[1:] != seq[:-1]]]
    r, c = np.divmod(seq, cols)
    dr, dc = np.abs(np.diff(r)), np.abs(np.diff(c))
    gaps = np.flatnonzero(dr + dc != 1)
    if gaps.size == 0:
        return seq
    free_flat = np.diff(graph.indptr) > 0
    pieces = []
    prev = 0
    for g in gaps:
        a, b = int(seq[g]), int(seq[g + 1])
        pieces.append(seq[prev:g + 1])
        prev = g + 1
        if dr[g] == 1 and dc[g] == 1:
            corners = (r[g] * cols + c[g + 1], r[g + 1] * cols + c[g])
            corner = next((x for x in corners if free_flat[x]), None)
            if corner is not None:
                pieces.append(np.array([corner], dtype=np.int64))
                continue
        order, pred = bfs(graph, a)
        pieces.append(path_from_predecessors(pred, a, b)[1:-1])
    pieces.append(seq[prev:])
    return np.concatenate(pieces)


def to_cells(flat: np.ndarray, cols: int) -> np.ndarray:
    """(K,) flat nodes -> (K, 2) int (row, col) cells."""
    flat = np.asarray(flat, dtype=np.int64)
    return np.stack(np.divmod(flat, cols), axis=1) if flat.size else EMPTY_PATH.copy()
