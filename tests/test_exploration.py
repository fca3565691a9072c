"""Exploration loop (Algorithm 1) on small hand-made maps with the real planners and GP."""

import numpy as np
import pytest

from scenex_drake.core.exploration import (
    ExplorationConfig,
    GpTracker,
    SyntheticTouch,
    explore,
    gp_map_probability,
    start_cell,
)
from scenex_drake.core.gp import GpConfig, GridGP, targets_from_probabilities
from scenex_drake.core.grid import GridSpec, OccupancyGrid
from scenex_drake.core.planners import PlannerConfig, make_planner
from scenex_drake.errors import ScenexError


def _box_map():
    truth = np.zeros((8, 8), dtype=bool)
    truth[3:5, 4:6] = True
    return truth


class RecordingPlanner:
    """Passes every call to a real planner and remembers where each plan started."""

    def __init__(self, planner):
        self.inner = planner
        self.name, self.needs_variance = planner.name, planner.needs_variance
        self.starts, self.paths = [], []

    def plan(self, start, unknown, blocked, variance, rng):
        path = self.inner.plan(start, unknown, blocked, variance, rng)
        self.starts.append(tuple(start))
        self.paths.append(np.asarray(path))
        return path


def test_stc_explores_everything_and_grid_values_follow_eq2():
    truth = _box_map()
    planner = RecordingPlanner(make_planner(PlannerConfig(strategy="stc")))
    cfg = ExplorationConfig(budget=500, record_every=10)
    res = explore(truth, OccupancyGrid(GridSpec((8, 8))), planner, None, cfg, np.random.default_rng(0), keep_grid=True)
    assert res.stop_reason == "explored" and res.unknown_left == 0
    assert res.n_measurements < 500
    p = res.final_grid.prob()
    # occupied cells were touched (contact: 0.5 -> 0.95), free cells at most 0.05
    np.testing.assert_allclose(p[truth], 0.95, atol=1e-12)
    assert np.all(p[~truth] <= 0.05 + 1e-12)
    assert np.isclose(p[~truth], 0.05, atol=1e-12).sum() > 30  # measured exactly once
    assert res.og_auc[0] == 0.5 and res.og_auc[-1] == 1.0
    assert np.all(np.diff(res.measurements) == 10) and res.measurements[-1] == 500
    # one plan per contact plus the first one (a path end with unknown left would add one)
    assert res.n_plans >= res.n_contacts + 1
    assert res.n_contacts == 4  # each object cell is hit once and blocked afterwards
    # the arm never stands in an occupied cell; after a contact it re-plans where it stood
    for start, prev_path in zip(planner.starts[1:], planner.paths[:-1]):
        assert not truth[start]
        hit = [i for i, (r, c) in enumerate(prev_path) if truth[r, c]]
        if hit:
            before = tuple(prev_path[hit[0] - 1]) if hit[0] > 0 else None
            assert before is None or start == before


def test_budget_stops_the_run_and_curves_are_recorded_at_checkpoints():
    truth = _box_map()
    cfg = ExplorationConfig(budget=25, record_every=10)
    res = explore(truth, OccupancyGrid(GridSpec((8, 8))), make_planner(PlannerConfig(strategy="stc")), None,
                  cfg, np.random.default_rng(0))
    assert res.stop_reason == "budget" and res.n_measurements == 25
    np.testing.assert_array_equal(res.measurements, [0, 10, 20, 25])
    assert np.all(np.isnan(res.gp_auc))
    assert res.og_auc[-1] > res.og_auc[0] == 0.5


def test_unreachable_stop_when_arm_is_walled_in():
    truth = np.zeros((6, 6), dtype=bool)
    grid = OccupancyGrid(GridSpec((6, 6)))
    # the arm's corner (5, 0) is walled in by known-occupied cells
    grid.update((np.array([4, 4, 5]), np.array([0, 1, 1])), 0.95, 0.05)
    res = explore(truth, grid, make_planner(PlannerConfig(strategy="stc")), None,
                  ExplorationConfig(budget=100, record_every=50), np.random.default_rng(0))
    assert res.stop_reason == "unreachable" and res.n_measurements == 0
    assert res.unknown_left == 36 - 3


def test_gp_is_updated_incrementally_and_matches_a_refit():
    rng = np.random.default_rng(3)
    truth = _box_map()
    truth[0:2, 0:3] = True
    grid = OccupancyGrid(GridSpec((8, 8)))
    grid.update((np.array([7, 7, 6]), np.array([5, 6, 7])), 0.1, 0.9)  # a little camera evidence
    gcfg = GpConfig(length_scale=2.0)
    tracker = GpTracker(GridGP((8, 8), gcfg), grid, rng, lambda p: targets_from_probabilities(p, gcfg))
    assert tracker.gp.n_train == 3
    cfg = ExplorationConfig(budget=40, record_every=20)
    planner = make_planner(PlannerConfig(strategy="u3", n_samples=20))
    res = explore(truth, grid, planner, tracker, cfg, np.random.default_rng(1), keep_grid=True)
    assert res.n_measurements == 40 or res.stop_reason != "budget"
    final = res.final_grid
    # every cell measured by touch is a GP training cell with the target of its OG value
    known = np.flatnonzero(final.known_mask())
    assert set(tracker.gp.train_idx.tolist()) == set(known.tolist())
    # the incremental posterior equals a fresh fit on the same cells and targets
    fresh = GridGP((8, 8), gcfg)
    fresh.fit(tracker.gp.train_idx, tracker.gp.train_y)
    np.testing.assert_allclose(tracker.gp.predict()[0], fresh.predict()[0], atol=1e-9)
    np.testing.assert_allclose(tracker.gp.predict()[1], fresh.predict()[1], atol=1e-9)
    np.testing.assert_array_equal(
        tracker.gp.train_y, targets_from_probabilities(final.prob().ravel()[tracker.gp.train_idx], gcfg))
    assert np.all(np.isfinite(res.gp_auc)) and res.gp_auc[-1] > 0.5
    # fill_unknown keeps OG values where known
    m = gp_map_probability(tracker.gp.prob(), final, "fill_unknown")
    np.testing.assert_array_equal(m[final.known_mask()], final.prob()[final.known_mask()])


def test_same_seed_same_run_and_noise_draws():
    truth = _box_map()
    cfg = ExplorationConfig(budget=60, record_every=20, touch=SyntheticTouch(0.9, 0.2, draw_noise=True))
    runs = [explore(truth, OccupancyGrid(GridSpec((8, 8))), make_planner(PlannerConfig(strategy="random")),
                    None, cfg, np.random.default_rng(5), keep_grid=True) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].final_grid.logodds, runs[1].final_grid.logodds)
    assert runs[0].n_contacts == runs[1].n_contacts


def test_touch_model_start_cell_and_config_errors():
    touch = SyntheticTouch()
    assert touch.likelihoods(True) == (0.95, 0.05)
    assert touch.likelihoods(False) == pytest.approx((0.05, 0.95))
    assert touch.read(True, None) is True and touch.read(False, None) is False
    noisy = SyntheticTouch(0.9, 0.2, draw_noise=True)
    draws = [noisy.read(False, np.random.default_rng(s)) for s in range(2000)]
    assert abs(np.mean(draws) - 0.2) < 0.03
    truth = np.zeros((5, 4), dtype=bool)
    assert start_cell(truth) == (4, 0)
    truth[4, 0] = truth[3, 0] = True
    assert start_cell(truth) == (4, 1)
    with pytest.raises(ScenexError, match="occupied"):
        start_cell(truth, (4, 0))
    with pytest.raises(ScenexError, match="record_every"):
        ExplorationConfig(record_every=0)
    with pytest.raises(ScenexError, match="gp_map"):
        ExplorationConfig(gp_map="other")
    with pytest.raises(ScenexError, match="variance"):
        explore(truth, OccupancyGrid(GridSpec((5, 4))), make_planner(PlannerConfig(strategy="u1")), None,
                ExplorationConfig(budget=5), np.random.default_rng(0))


def test_tracker_adds_only_informative_cells():
    grid = OccupancyGrid(GridSpec((9, 9)))
    grid.update((np.array([4]), np.array([4])), 0.05, 0.95)  # one known free cell in the middle
    gcfg = GpConfig(length_scale=3.0, signal_var=1.0, noise_var=0.1)
    tracker = GpTracker(GridGP((9, 9), gcfg), grid, np.random.default_rng(0),
                        lambda p: targets_from_probabilities(p, gcfg), min_var=0.2)
    var = tracker.predict()[1].reshape(9, 9)
    # next to the training cell: 1 - k^2 / (1 + 0.1), k = exp(-1/18)
    assert var[4, 5] == pytest.approx(1 - np.exp(-1 / 9) / 1.1, abs=1e-6)  # 0.1858 < 0.2
    tracker.measured(4 * 9 + 5, 0.05)   # free, as predicted, low variance: skipped
    assert tracker.gp.n_train == 1 and tracker.n_updates == 0
    tracker.measured(4 * 9 + 3, 0.95)   # occupied against a "free" mean: added
    assert tracker.gp.n_train == 2 and tracker.n_updates == 1
    tracker.measured(0, 0.05)           # far away, variance ~1: added
    assert tracker.gp.n_train == 3
    tracker.measured(0, 0.05)           # same target again: nothing to do
    tracker.measured(0, 0.95)           # new target of a training cell: re-targeted, not added
    assert tracker.gp.n_train == 3 and tracker.n_updates == 3
    assert tracker.gp.train_y[list(tracker.gp.train_idx).index(0)] == 1.0


def test_start_avoids_a_sealed_corner_pocket():
    truth = np.zeros((6, 6), dtype=bool)
    truth[3, 0:4] = truth[3:6, 3] = True   # walls off cells (4..5, 0..2) in the top-left corner
    assert start_cell(truth) == (2, 0)     # nearest cell of the big free region (not (5, 0))
    truth2 = np.zeros((6, 6), dtype=bool)
    assert start_cell(truth2) == (5, 0)
