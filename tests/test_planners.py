"""Planner interface: config validation, factory, random-walk baseline, the common contract."""

import numpy as np
import pytest
from planner_walk import explore_by_touch
from scipy.ndimage import label

from scenex_drake.core.coverage import SpanningTreeCoverage
from scenex_drake.core.infogain import InfoGainPlanner
from scenex_drake.core.planners import STRATEGIES, PlannerConfig, RandomWalkPlanner, make_planner
from scenex_drake.core.roadmap import RoadmapPlanner
from scenex_drake.errors import ScenexError


@pytest.mark.parametrize("kw,field", [
    ({"strategy": "greedy"}, "strategy"),
    ({"alpha": 0.0}, "alpha"), ({"alpha": 1.5}, "alpha"), ({"alpha": float("nan")}, "alpha"),
    ({"delta": 1.0}, "delta"), ({"delta": 0.0}, "delta"), ({"delta": "0.9"}, "delta"),
    ({"n_samples": 0}, "n_samples"), ({"n_samples": 10.5}, "n_samples"),
    ({"connect_radius": 0.0}, "connect_radius"),
    ({"random_walk_length": 0}, "random_walk_length"),
    ({"random_unknown_weight": 0.5}, "random_unknown_weight"),
    ({"stc_mst": "boruvka"}, "stc_mst"),
    ({"ig_length_scale": 0.0}, "ig_length_scale"), ({"ig_noise_var": -1.0}, "ig_noise_var"),
    ({"ig_plan_cost": -1.0}, "ig_plan_cost"), ({"ig_sweep_length": 0}, "ig_sweep_length"),
    ({"ig_prior_occ": 1.0}, "ig_prior_occ"),
    ({"ig_n_samples": 0}, "ig_n_samples"), ({"ig_node_floor": float("inf")}, "ig_node_floor"),
    ({"ig_route_below": 1.5}, "ig_route_below"),
])
def test_config_rejects_bad_fields_naming_them(kw, field):
    with pytest.raises(ScenexError, match=field):
        PlannerConfig(**kw)


def test_factory_builds_each_strategy():
    kinds = {"stc": SpanningTreeCoverage, "u1": RoadmapPlanner, "u2": RoadmapPlanner,
             "u3": RoadmapPlanner, "random": RandomWalkPlanner, "ig": InfoGainPlanner}
    for s in STRATEGIES:
        p = make_planner(PlannerConfig(strategy=s, alpha=0.3, delta=0.7, n_samples=77, connect_radius=6.0))
        assert isinstance(p, kinds[s]) and p.name == s
        assert p.needs_variance == (s in ("u1", "u2", "u3", "ig"))
        if isinstance(p, RoadmapPlanner):
            assert (p.alpha, p.delta, p.n_samples, p.connect_radius) == (0.3, 0.7, 77, 6.0)
        if isinstance(p, InfoGainPlanner):                # ig has its own node count
            assert (p.n_samples, p.connect_radius) == (200, 6.0)
    assert make_planner(PlannerConfig(strategy="ig", ig_n_samples=55)).n_samples == 55
    assert make_planner(PlannerConfig(stc_mst="scipy")).mst == "scipy"
    with pytest.raises(ScenexError):
        make_planner({"strategy": "stc"})


def _scene(seed, shape=(30, 34)):
    rng = np.random.default_rng(seed)
    b = np.zeros(shape, bool)
    for _ in range(6):
        r, c = rng.integers(0, shape[0] - 3), rng.integers(0, shape[1] - 3)
        b[r:r + rng.integers(2, 8), c:c + rng.integers(2, 8)] = True
    start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    b[start] = False
    u = (rng.random(shape) < 0.8) & ~b
    var = np.where(u, rng.random(shape), 0.01)
    return start, u, b, var


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("seed", range(4))
def test_every_planner_keeps_the_contract(strategy, seed):
    start, u, b, var = _scene(seed)
    planner = make_planner(PlannerConfig(strategy=strategy))
    path = planner.plan(start, u, b, var if planner.needs_variance else None, np.random.default_rng(seed))
    assert path.ndim == 2 and path.shape[1] == 2 and path.dtype.kind == "i" and len(path) > 0
    full = np.vstack([np.asarray(start)[None], path])
    assert np.all(np.abs(np.diff(full, axis=0)).sum(axis=1) == 1)
    assert not b[path[:, 0], path[:, 1]].any()
    assert np.all((path >= 0) & (path < np.array(u.shape)))
    # and nothing left: an empty (0, 2) path
    done = planner.plan(start, np.zeros_like(u), b, var, np.random.default_rng(seed))
    assert done.shape == (0, 2)


def test_random_walk_is_seeded_and_of_the_set_length():
    start, u, b, _ = _scene(7)
    p = RandomWalkPlanner(length=40)
    a = p.plan(start, u, b, None, np.random.default_rng(9))
    assert np.array_equal(a, p.plan(start, u, b, None, np.random.default_rng(9)))
    assert not np.array_equal(a, p.plan(start, u, b, None, np.random.default_rng(10)))
    assert a.shape == (40, 2)


def test_random_walk_prefers_unknown_neighbours_by_its_weight():
    # start in the middle of known cells with exactly one unknown neighbour:
    # P(first step there) = 4 / (4 + 1 + 1 + 1)
    u = np.zeros((5, 5), bool)
    u[2, 3] = True
    p = RandomWalkPlanner(length=1, unknown_weight=4.0)
    firsts = [tuple(p.plan((2, 2), u, np.zeros_like(u), None, np.random.default_rng(s))[0]) for s in range(1500)]
    share = sum(f == (2, 3) for f in firsts) / 1500
    assert abs(share - 4 / 7) < 0.04
    # unbiased walk: 1/4
    p = RandomWalkPlanner(length=1, unknown_weight=1.0)
    firsts = [tuple(p.plan((2, 2), u, np.zeros_like(u), None, np.random.default_rng(s))[0]) for s in range(1500)]
    assert abs(sum(f == (2, 3) for f in firsts) / 1500 - 0.25) < 0.04


def test_random_walk_stays_in_its_free_component():
    u = np.ones((8, 8), bool)
    b = np.zeros_like(u)
    b[:, 4] = True
    path = RandomWalkPlanner(length=200).plan((0, 0), u, b, None, np.random.default_rng(1))
    assert np.all(path[:, 1] < 4)
    lone = np.ones((3, 3), bool)
    lone[1, 1] = False
    # a start boxed in by blocked cells cannot move; its unknown neighbours are unreachable
    assert RandomWalkPlanner().plan((1, 1), np.ones((3, 3), bool), lone, None,
                                    np.random.default_rng(0)).shape == (0, 2)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_exploration_loop_finishes_for_every_strategy(strategy):
    # walk each plan until a contact, re-plan; every strategy must eventually measure every
    # reachable free cell (random within a generous step budget)
    truth = np.zeros((14, 14), bool)
    truth[3:6, 3:8] = True
    truth[9:12, 8:12] = True
    planner = make_planner(PlannerConfig(strategy=strategy, n_samples=40, connect_radius=6.0,
                                         random_walk_length=30))
    unknown, blocked, here, steps = explore_by_touch(planner, truth, max_steps=20000)
    lab, _ = label(~blocked)
    assert not (unknown & ~truth & (lab == lab[here])).any()
    if strategy == "stc":
        assert steps < 2 * truth.size
