"""Spanning Tree Coverage: exact tours, orientation, partial blocks, components, re-planning."""

import numpy as np
import pytest
from scipy.ndimage import label

from scenex_drake.core.coverage import (
    SpanningTreeCoverage,
    block_graph,
    prim_spanning_forest,
    scipy_spanning_forest,
    signed_area,
)
from scenex_drake.core.gridpaths import grid_graph, stitch
from scenex_drake.errors import ScenexError


def _check_sweep(path, start, blocked):
    """4-adjacent from the start on, never in a blocked cell (the start may be anything)."""
    full = np.vstack([np.asarray(start)[None], path])
    assert np.all(np.abs(np.diff(full, axis=0)).sum(axis=1) == 1)
    b = np.asarray(blocked, bool).copy()
    b[start] = False
    assert not b[path[:, 0], path[:, 1]].any()


def _turns(closed):
    """(left turns, right turns) of a closed cell tour, x = col, y = row."""
    d = np.diff(np.vstack([closed, closed[:1]]), axis=0)
    d_next = np.roll(d, -1, axis=0)
    cross = d[:, 1] * d_next[:, 0] - d[:, 0] * d_next[:, 1]
    return int((cross > 0).sum()), int((cross < 0).sum())


def test_two_blocks_tour_is_the_ccw_rectangle():
    u = np.ones((2, 4), bool)
    path = SpanningTreeCoverage().plan((0, 0), u, np.zeros_like(u))
    assert path.tolist() == [[0, 1], [0, 2], [0, 3], [1, 3], [1, 2], [1, 1], [1, 0], [0, 0]]


@pytest.mark.parametrize("shape,start", [((8, 10), (3, 4)), ((6, 6), (0, 0)), ((4, 12), (3, 11)),
                                         ((10, 8), (5, 2))])
@pytest.mark.parametrize("mst", ["prim", "scipy"])
def test_fully_unknown_even_grid_is_a_ccw_hamiltonian_cycle(shape, start, mst):
    u = np.ones(shape, bool)
    path = SpanningTreeCoverage(mst).plan(start, u, np.zeros_like(u))
    n = shape[0] * shape[1]
    _check_sweep(path, start, np.zeros_like(u))
    assert len(path) == n
    assert len({tuple(c) for c in path}) == n          # every cell exactly once
    assert tuple(path[-1]) == start                     # back at the arm's cell
    closed = np.vstack([np.asarray(start)[None], path[:-1]])
    # Pick's theorem: all n cells on the boundary, none inside -> area n/2 - 1, > 0 means CCW
    assert signed_area(closed) == pytest.approx(n / 2 - 1)
    left, right = _turns(closed)
    assert left - right == 4                            # a simple CCW loop turns +360 degrees


def test_tree_is_on_the_left_of_every_step():
    # around a tree the CCW tour keeps the tree (the block centres) on its left:
    # for every step, the centre of the block the cell belongs to is left of the motion
    u = np.ones((8, 8), bool)
    start = (0, 0)
    path = SpanningTreeCoverage().plan(start, u, np.zeros_like(u))
    full = np.vstack([np.asarray(start)[None], path])
    for a, b in zip(full[:-1], full[1:]):
        centre = (a // 2) * 2 + 0.5                      # block centre (row, col)
        d = b - a
        rel = centre - a
        cross = d[1] * rel[0] - d[0] * rel[1]            # z of (dx, dy) x (rx, ry)
        assert cross > 0


@pytest.mark.parametrize("shape", [(7, 9), (5, 5), (1, 7), (3, 1), (9, 4), (6, 2), (2, 6)])
@pytest.mark.parametrize("mst", ["prim", "scipy"])
def test_odd_grids_cover_every_cell(shape, mst):
    u = np.ones(shape, bool)
    path = SpanningTreeCoverage(mst).plan((0, 0), u, np.zeros_like(u))
    _check_sweep(path, (0, 0), np.zeros_like(u))
    visited = np.zeros(shape, bool)
    visited[path[:, 0], path[:, 1]] = True
    assert visited.all()
    assert tuple(path[-1]) == (0, 0)
    # the half blocks cost some revisits, but few (measured: 68 steps for 63 cells)
    n = shape[0] * shape[1]
    assert len(path) <= 2 * n - 2
    if shape == (7, 9):
        assert len(path) == 68


def test_partial_block_is_covered_around_its_blocked_cell():
    u = np.ones((4, 4), bool)
    b = np.zeros_like(u)
    b[1, 1] = True
    path = SpanningTreeCoverage().plan((0, 0), u, b)
    _check_sweep(path, (0, 0), b)
    visited = np.zeros_like(u)
    visited[path[:, 0], path[:, 1]] = True
    assert (visited == ~b).all()
    assert len(path) == 16  # 15 free cells, one revisit at the missing corner
    assert tuple(path[-1]) == (0, 0)


@pytest.mark.parametrize("seed", range(25))
def test_random_maps_cover_reachable_unknown_and_never_enter_blocked(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(3, 24)), int(rng.integers(3, 24)))
    u = rng.random(shape) < rng.uniform(0.2, 1.0)
    b = rng.random(shape) < rng.uniform(0.0, 0.3)
    start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    path = SpanningTreeCoverage().plan(start, u, b)
    free = ~b
    free[start] = True
    lab, _ = label(free)                                 # 4-connected components
    targets = u & free & (lab == lab[start])
    targets[start] = False
    if not targets.any():
        assert path.shape == (0, 2)
        return
    _check_sweep(path, start, b)
    visited = np.zeros(shape, bool)
    visited[path[:, 0], path[:, 1]] = True
    assert not (targets & ~visited).any()
    assert tuple(path[-1]) == start


def test_start_outside_the_unknown_goes_there_by_a_shortest_path():
    u = np.zeros((10, 10), bool)
    u[6:, :] = True
    start = (0, 0)
    path = SpanningTreeCoverage().plan(start, u, np.zeros_like(u))
    _check_sweep(path, start, np.zeros_like(u))
    first_unknown = int(np.flatnonzero(u[path[:, 0], path[:, 1]])[0])
    assert first_unknown == 5 and tuple(path[5]) == (6, 0)  # 6 steps = the Manhattan distance
    visited = np.zeros_like(u)
    visited[path[:, 0], path[:, 1]] = True
    assert (visited | ~u).all()
    assert tuple(path[-1]) == start
    # 6 steps there, 40 steps round the tour (closing at its entry), 6 back
    assert len(path) == 6 + 40 + 6


def test_two_components_are_both_toured():
    u = np.zeros((12, 12), bool)
    u[0:4, 0:4] = True
    u[8:12, 8:12] = True
    start = (0, 0)
    path = SpanningTreeCoverage().plan(start, u, np.zeros_like(u))
    _check_sweep(path, start, np.zeros_like(u))
    visited = np.zeros_like(u)
    visited[path[:, 0], path[:, 1]] = True
    assert (visited | ~u).all()
    # tour of the first patch (16 steps, closing at the start), 16 steps over to (8, 8),
    # tour of the second patch (16), 16 steps back
    assert len(path) == 16 + 16 + 16 + 16
    assert tuple(path[-1]) == start


def test_walled_off_unknown_is_ignored():
    u = np.zeros((10, 10), bool)
    b = np.zeros_like(u)
    b[5:10, 5] = True
    b[5, 5:10] = True
    u[6:, 6:] = True                 # only behind the wall
    assert SpanningTreeCoverage().plan((0, 0), u, b).shape == (0, 2)
    u[0:2, 0:2] = True               # plus a reachable patch
    path = SpanningTreeCoverage().plan((0, 0), u, b)
    assert not ((path[:, 0] > 5) & (path[:, 1] > 5)).any()
    assert len(path) == 4


def test_nothing_unknown_gives_an_empty_path():
    u = np.zeros((6, 6), bool)
    path = SpanningTreeCoverage().plan((2, 3), u, np.zeros_like(u))
    assert path.shape == (0, 2) and path.dtype.kind == "i"
    # the start cell itself does not count as left to explore
    u[2, 3] = True
    assert SpanningTreeCoverage().plan((2, 3), u, np.zeros_like(u)).shape == (0, 2)


def test_prim_grows_a_breadth_first_tree_from_the_root():
    vertex, h_ok, v_ok = block_graph(np.ones((10, 10), bool), np.ones((10, 10), bool))
    root = (2, 2)
    h, v = prim_spanning_forest(vertex, h_ok, v_ok, root)
    assert h.sum() + v.sum() == vertex.sum() - 1
    # depth in the tree of every block == its grid distance to the root (a BFS tree)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path
    idx = np.arange(25).reshape(5, 5)
    a = np.r_[idx[:, :-1][h], idx[:-1, :][v]]
    b = np.r_[idx[:, 1:][h], idx[1:, :][v]]
    tree = coo_matrix((np.ones(a.size), (a, b)), shape=(25, 25))
    depth = shortest_path(tree, directed=False, indices=idx[root]).reshape(5, 5)
    rr, cc = np.indices((5, 5))
    assert np.array_equal(depth, np.abs(rr - 2) + np.abs(cc - 2))


def test_scipy_and_prim_forests_have_the_same_size():
    rng = np.random.default_rng(3)
    t = rng.random((30, 30)) < 0.5
    vertex, h_ok, v_ok = block_graph(t, np.ones_like(t))
    hp, vp = prim_spanning_forest(vertex, h_ok, v_ok, (0, 0))
    hs, vs = scipy_spanning_forest(vertex, h_ok, v_ok)
    assert hp.sum() + vp.sum() == hs.sum() + vs.sum()
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    br, bc = vertex.shape
    idx = np.arange(br * bc).reshape(br, bc)
    g = coo_matrix((np.ones(h_ok.sum() + v_ok.sum()),
                    (np.r_[idx[:, :-1][h_ok], idx[:-1, :][v_ok]], np.r_[idx[:, 1:][h_ok], idx[1:, :][v_ok]])),
                   shape=(br * bc, br * bc))
    n_comp, lab = connected_components(g, directed=False)
    n_vertex_comp = len(np.unique(lab[vertex.ravel()]))
    assert hp.sum() + vp.sum() == vertex.sum() - n_vertex_comp


def test_replanning_after_contacts_covers_every_free_cell():
    # a hidden obstacle: the finger feels it when it tries to enter, the cell becomes
    # blocked and STC is simply called again from the arm's cell
    rng = np.random.default_rng(0)
    truth = np.zeros((20, 22), bool)
    truth[4:9, 5:11] = True
    truth[13:18, 14:20] = True
    unknown = np.ones_like(truth)
    blocked = np.zeros_like(truth)
    here = (0, 0)
    unknown[here] = False
    planner = SpanningTreeCoverage()
    steps = replans = 0
    while True:
        path = planner.plan(here, unknown, blocked, None, rng)
        if len(path) == 0:
            break
        replans += 1
        for cell in map(tuple, path):
            steps += 1
            unknown[cell] = False
            if truth[cell]:
                blocked[cell] = True   # contact: stay where we are and re-plan
                break
            here = cell
        assert replans < 500
    assert not (unknown & ~truth).any()   # every free cell measured
    assert steps < 2 * truth.size
    assert replans > 1


def test_70x70_map_plans():
    rng = np.random.default_rng(1)
    b = np.zeros((70, 70), bool)
    for _ in range(10):
        r, c = rng.integers(0, 62, size=2)
        b[r:r + rng.integers(2, 9), c:c + rng.integers(2, 9)] = True
    u = ~b
    start = (0, 0)
    b[start] = False
    path = SpanningTreeCoverage().plan(start, u, b)
    _check_sweep(path, start, b)
    lab, _ = label(~b)
    visited = np.zeros_like(u)
    visited[path[:, 0], path[:, 1]] = True
    assert not (u & (lab == lab[start]) & ~visited).any()


def test_bad_inputs_raise():
    u = np.ones((4, 4), bool)
    with pytest.raises(ScenexError, match="start cell"):
        SpanningTreeCoverage().plan((4, 0), u, np.zeros_like(u))
    with pytest.raises(ScenexError, match="blocked"):
        SpanningTreeCoverage().plan((0, 0), u, np.zeros((3, 4), bool))
    with pytest.raises(ScenexError, match="mst"):
        SpanningTreeCoverage("kruskal")


def test_stitch_fills_gaps_by_corners_and_shortest_paths():
    free = np.ones((4, 4), bool)
    free[1, 1] = False
    g = grid_graph(free)
    # (0,0)->(1,2): 3 steps around the blocked cell (BFS); (1,2)->(2,2) adjacent;
    # (2,2)->(3,3): diagonal, through a free corner
    seq = np.array([0, 6, 10, 15])
    out = stitch(seq, g, 4)
    cells = np.stack(np.divmod(out, 4), axis=1)
    assert np.all(np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1)
    assert not (out == 5).any()                  # never through the blocked (1, 1)
    assert out[0] == 0 and out[-1] == 15 and 6 in out and 10 in out
    assert len(out) == 1 + 3 + 1 + 2
