"""PRM active learning: staircases, U1/U2/U3 by hand, blocked cells, seeds, walls."""

import numpy as np
import pytest
from planner_walk import explore_by_touch
from scipy.ndimage import label

from scenex_drake.core.gridpaths import grid_graph, reachable_from
from scenex_drake.core.roadmap import (
    RoadmapPlanner,
    build_roadmap,
    discounted_utility,
    sample_nodes,
    supercover,
    supercover_paths,
    utilities,
)
from scenex_drake.errors import ScenexError


def _check_sweep(path, start, blocked):
    full = np.vstack([np.asarray(start)[None], path])
    assert np.all(np.abs(np.diff(full, axis=0)).sum(axis=1) == 1)
    assert not blocked[path[:, 0], path[:, 1]].any()


def test_supercover_by_hand():
    # column boundaries at t = 1/6, 3/6, 5/6, row boundaries at t = 1/4, 3/4
    assert supercover((0, 0), (2, 3)).tolist() == [[0, 0], [0, 1], [1, 1], [1, 2], [2, 2], [2, 3]]
    assert supercover((3, 3), (0, 1)).tolist() == [[3, 3], [2, 3], [2, 2], [1, 2], [1, 1], [0, 1]]
    # through a corner: the column step first
    assert supercover((0, 0), (1, 1)).tolist() == [[0, 0], [0, 1], [1, 1]]
    assert supercover((4, 2), (4, 2)).tolist() == [[4, 2]]
    assert supercover((1, 5), (1, 2)).tolist() == [[1, 5], [1, 4], [1, 3], [1, 2]]


def test_supercover_contains_every_cell_the_segment_crosses():
    rng = np.random.default_rng(0)
    p0 = rng.integers(-20, 20, size=(300, 2))
    p1 = rng.integers(-20, 20, size=(300, 2))
    cells, off = supercover_paths(p0, p1)
    assert np.array_equal(np.diff(off), np.abs(p1 - p0).sum(axis=1) + 1)
    t = np.linspace(0.0, 1.0, 997)[1:-1]
    for e in range(300):
        seg = cells[off[e]:off[e + 1]]
        assert np.array_equal(seg[0], p0[e]) and np.array_equal(seg[-1], p1[e])
        assert np.all(np.abs(np.diff(seg, axis=0)).sum(axis=1) == 1)
        pts = p0[e] + t[:, None] * (p1[e] - p0[e])
        # points strictly inside a cell (not on a boundary) must be in a staircase cell
        frac = np.abs(pts - np.round(pts))
        inside = np.all(np.abs(frac - 0.5) > 1e-9, axis=1)
        hit = {tuple(c) for c in np.round(pts[inside]).astype(int)}
        assert hit <= {tuple(c) for c in seg}


# a 1 x 7 corridor, the arm in the middle: high variance near on the left, the single
# highest cell far on the right
CORRIDOR_VAR = np.array([[0.1, 0.9, 0.9, 0.0, 0.1, 0.1, 1.0]])


def _corridor_roadmap():
    u = np.ones((1, 7), bool)
    u[0, 3] = False
    free = np.ones_like(u)
    # every cell is a node (n_samples >= cells), radius 1: the PRM is the corridor itself
    rm = build_roadmap((0, 3), free, free, u, CORRIDOR_VAR, 10, 1.0, np.random.default_rng(0))
    return u, rm


def test_corridor_roadmap_distances():
    u, rm = _corridor_roadmap()
    assert rm.nodes.shape == (7, 2)
    assert np.array_equal(rm.dist, np.abs(rm.nodes[:, 1] - 3))


def test_utilities_by_hand_on_the_corridor():
    u, rm = _corridor_roadmap()
    cand = np.flatnonzero(u[rm.nodes[:, 0], rm.nodes[:, 1]])
    col = rm.nodes[cand, 1]
    u1 = dict(zip(col.tolist(), utilities(rm, CORRIDOR_VAR, cand, "u1").tolist()))
    assert u1 == pytest.approx({0: 0.1, 1: 0.9, 2: 0.9, 4: 0.1, 5: 0.1, 6: 1.0})
    # U2 = 0.5 * S / max S - 0.5 * d / max d, max S = 1.0, max d = 3
    u2 = dict(zip(col.tolist(), utilities(rm, CORRIDOR_VAR, cand, "u2", alpha=0.5).tolist()))
    assert u2[2] == pytest.approx(0.45 - 0.5 / 3)
    assert u2[6] == pytest.approx(0.0)
    assert u2[0] == pytest.approx(0.05 - 0.5)
    # U3 with delta = 0.5: left end 0.5*0.9 + 0.25*0.9 + 0.125*0.1, right end 0.05 + 0.025 + 0.125
    u3 = dict(zip(col.tolist(), utilities(rm, CORRIDOR_VAR, cand, "u3", delta=0.5).tolist()))
    assert u3[0] == pytest.approx(0.6875)
    assert u3[1] == pytest.approx(0.675)
    assert u3[6] == pytest.approx(0.2)
    assert u3[4] == pytest.approx(0.05)


@pytest.mark.parametrize("utility,end,length", [("u1", (0, 6), 3), ("u2", (0, 2), 1), ("u3", (0, 0), 3)])
def test_each_utility_picks_its_hand_computed_cell(utility, end, length):
    u = np.ones((1, 7), bool)
    u[0, 3] = False
    planner = RoadmapPlanner(utility, alpha=0.5, delta=0.5, n_samples=10, connect_radius=1.0)
    path = planner.plan((0, 3), u, np.zeros_like(u), CORRIDOR_VAR, np.random.default_rng(0))
    assert tuple(path[-1]) == end and len(path) == length
    _check_sweep(path, (0, 3), np.zeros_like(u))


def _obstacle_map(seed, shape=(40, 50)):
    rng = np.random.default_rng(seed)
    b = np.zeros(shape, bool)
    for _ in range(8):
        r, c = rng.integers(0, shape[0] - 4), rng.integers(0, shape[1] - 4)
        b[r:r + rng.integers(2, 10), c:c + rng.integers(2, 10)] = True
    b[0, 0] = False
    u = rng.random(shape) < 0.7
    var = rng.random(shape)
    return u, b, var


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("utility", ["u1", "u2", "u3"])
def test_paths_are_4_adjacent_and_avoid_blocked(seed, utility):
    u, b, var = _obstacle_map(seed)
    planner = RoadmapPlanner(utility, n_samples=120, connect_radius=8.0)
    path = planner.plan((0, 0), u, b, var, np.random.default_rng(seed))
    assert len(path) > 0
    _check_sweep(path, (0, 0), b)
    assert u[tuple(path[-1])]                      # the target lies in P_u
    rm = planner.last_roadmap
    assert not b[rm.edge_cells[:, 0], rm.edge_cells[:, 1]].any()
    # every edge joins its two nodes, is 4-adjacent and weighs its step count
    for e, (i, j) in enumerate(rm.edges[:50]):
        cells = rm.edge_cells[rm.edge_offsets[e]:rm.edge_offsets[e + 1]]
        assert np.array_equal(cells[0], rm.nodes[i]) and np.array_equal(cells[-1], rm.nodes[j])
        assert np.all(np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1)
        assert np.linalg.norm(rm.nodes[i] - rm.nodes[j]) <= 8.0


def test_u3_along_the_tree_equals_eq10_on_the_concatenated_path():
    u, b, var = _obstacle_map(11)
    free = ~b
    reach = reachable_from(grid_graph(free), free.shape, (0, 0))
    rm = build_roadmap((0, 0), free, reach, u, var, 150, 10.0, np.random.default_rng(5))
    cand = np.flatnonzero(np.isfinite(rm.dist) & (np.arange(len(rm.nodes)) > 0))
    assert cand.size > 50
    u3 = utilities(rm, var, cand, "u3", delta=0.85)
    for j, val in zip(cand, u3):
        p = rm.path_to(j)
        assert len(p) == rm.dist[j]                 # Dijkstra length = cells walked
        assert val == pytest.approx(discounted_utility(var[p[:, 0], p[:, 1]], 0.85), rel=1e-12, abs=1e-15)


def test_same_seed_same_path_other_seed_other_roadmap():
    u, b, var = _obstacle_map(2)
    planner = RoadmapPlanner("u3")
    a = planner.plan((0, 0), u, b, var, np.random.default_rng(42))
    nodes_a = planner.last_roadmap.nodes.copy()
    c = planner.plan((0, 0), u, b, var, np.random.default_rng(42))
    assert np.array_equal(a, c)
    assert np.array_equal(nodes_a, planner.last_roadmap.nodes)
    planner.plan((0, 0), u, b, var, np.random.default_rng(43))
    assert not np.array_equal(nodes_a, planner.last_roadmap.nodes)


def test_nodes_follow_the_variance():
    # zero variance is never sampled; the start is node 0 and not sampled again
    u = np.ones((20, 20), bool)
    var = np.zeros((20, 20))
    var[:, 10:] = 1.0
    free = np.ones_like(u)
    rm = build_roadmap((0, 12), free, free, u, var, 50, 5.0, np.random.default_rng(0))
    assert tuple(rm.nodes[0]) == (0, 12)
    assert np.all(rm.nodes[1:, 1] >= 10)
    assert len({tuple(n) for n in rm.nodes}) == len(rm.nodes) == 51
    # variance 1 vs 3 on two halves, one node per draw: the 3-side wins 3/4 of the time
    var = np.where(np.arange(20)[None, :] < 10, 1.0, 3.0) * np.ones((20, 1))
    hits = sum(sample_nodes(var, free, u, 1, np.random.default_rng(s))[0] % 20 >= 10 for s in range(2000))
    assert abs(hits / 2000 - 0.75) < 0.035


def test_walled_off_targets_are_not_chosen():
    u = np.ones((12, 12), bool)
    b = np.zeros_like(u)
    b[6, :] = True                                 # a wall across the table
    var = np.full(u.shape, 0.01)
    var[7:, :] = 10.0                              # all the uncertainty behind it
    u[6, :] = False
    for utility in ("u1", "u2", "u3"):
        path = RoadmapPlanner(utility).plan((0, 0), u, b, var, np.random.default_rng(0))
        assert len(path) > 0 and np.all(path[:, 0] < 6)
    u[:6, :] = False                               # nothing reachable left
    u[0, 0] = True
    assert RoadmapPlanner("u3").plan((0, 0), u, b, var, np.random.default_rng(0)).shape == (0, 2)


def test_isolated_start_is_joined_to_the_nearest_node():
    # the only sampled node is far from the start and the radius is 1: no straight edge,
    # so the start is linked to it by a grid shortest path (18 steps)
    u = np.zeros((10, 10), bool)
    u[9, 9] = u[5, 0] = True
    var = np.zeros((10, 10))
    var[9, 9] = 1.0
    planner = RoadmapPlanner("u1", n_samples=1, connect_radius=1.0)
    path = planner.plan((0, 0), u, np.zeros_like(u), var, np.random.default_rng(0))
    assert planner.last_roadmap.edges.tolist() == [[0, 1]]
    assert tuple(path[-1]) == (9, 9) and len(path) == 18
    _check_sweep(path, (0, 0), np.zeros_like(u))


def test_fallback_when_no_unknown_node_is_connected():
    # the one sampled node is a known cell: no candidate target on the roadmap, so the
    # planner walks the grid shortest path to the nearest unknown cell instead of giving up
    u = np.zeros((10, 10), bool)
    u[9, 9] = u[5, 0] = True
    var = np.zeros((10, 10))
    var[0, 2] = 1.0
    planner = RoadmapPlanner("u3", n_samples=1, connect_radius=3.0)
    path = planner.plan((0, 0), u, np.zeros_like(u), var, np.random.default_rng(0))
    assert tuple(planner.last_roadmap.nodes[1]) == (0, 2)
    assert tuple(path[-1]) == (5, 0) and len(path) == 5
    _check_sweep(path, (0, 0), np.zeros_like(u))


@pytest.mark.parametrize("kw,field", [({"alpha": 0.0}, "alpha"), ({"alpha": 1.0}, "alpha"),
                                      ({"delta": 1.0}, "delta"), ({"delta": -0.1}, "delta"),
                                      ({"n_samples": 0}, "n_samples"), ({"connect_radius": 0.5}, "connect_radius"),
                                      ({"utility": "u4"}, "utility")])
def test_bad_parameters_raise(kw, field):
    with pytest.raises(ScenexError, match=field):
        RoadmapPlanner(**kw)


def test_variance_is_required():
    u = np.ones((4, 4), bool)
    with pytest.raises(ScenexError, match="variance"):
        RoadmapPlanner("u1").plan((0, 0), u, np.zeros_like(u), None, np.random.default_rng(0))
    with pytest.raises(ScenexError, match="variance"):
        RoadmapPlanner("u1").plan((0, 0), u, np.zeros_like(u), np.ones((3, 4)), np.random.default_rng(0))


def test_exploration_with_u3_measures_all_reachable_free_cells():
    # the planner alone (variance = 1 on unknown cells, a small floor elsewhere) must keep
    # finding paths until every reachable free cell is known
    truth = np.zeros((16, 16), bool)
    truth[3:7, 4:9] = True
    truth[10:14, 10:15] = True
    planner = RoadmapPlanner("u3", n_samples=40, connect_radius=6.0)
    unknown, blocked, here, _ = explore_by_touch(planner, truth, max_plans=400)
    lab, _ = label(~blocked)
    assert not (unknown & ~truth & (lab == lab[here])).any()
