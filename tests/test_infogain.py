"""The ``ig`` planner (core/infogain.py): gain model, survival weighting, path validity."""

import numpy as np
import pytest

from scenex_drake.core.infogain import (
    InfoGainPlanner,
    after_previous,
    auc_weight,
    calibrated_occupancy,
    cell_gain,
    fallback_occupancy,
    node_weights,
    occupancy_after_free,
    path_value,
)
from scenex_drake.core.planners import PlannerConfig, make_planner
from scenex_drake.errors import ScenexError


def _valid(path, start, blocked):
    path = np.asarray(path)
    steps = np.abs(np.diff(np.vstack([start, path]), axis=0)).sum(axis=1)
    return path.shape[0] > 0 and np.all(steps == 1) and not blocked[path[:, 0], path[:, 1]].any()


def test_path_value_weighs_each_cell_by_the_chance_the_path_still_runs():
    # w = 1, (1 - 0.5), (1 - 0.5)(1 - 0.5): G = 1*2 + 0.5*4 + 0.25*8, C = 1.75
    assert path_value([2.0, 4.0, 8.0], [0.5, 0.5, 0.0]) == pytest.approx((6.0, 1.75))
    # a certain contact on the first cell: only that cell is measured
    assert path_value([2.0, 4.0, 8.0], [1.0, 0.0, 0.0]) == pytest.approx((2.0, 1.0))
    assert path_value([], []) == (0.0, 0.0)


def test_cell_gain_is_zero_on_known_cells_and_the_own_variance_when_alone():
    unknown = np.zeros((15, 15), bool)
    unknown[7, 7] = True
    var = np.full((15, 15), 0.7)
    g = cell_gain(var, unknown, 4.0, 0.05)
    assert g[7, 7] == pytest.approx(0.7) and np.count_nonzero(g) == 1
    # with unknown neighbours the cell also informs them: more gain; none below min_var
    unknown[5:10, 5:10] = True
    g2 = cell_gain(var, unknown, 4.0, 0.05)
    assert g2[7, 7] > 0.7 + 0.5 and g2[7, 7] > g2[5, 5]
    assert cell_gain(var, unknown, 4.0, 0.05, min_var=0.7)[7, 7] == pytest.approx(0.7)


def test_fallback_occupancy_is_the_local_occupied_fraction():
    unknown = np.ones((20, 20), bool)
    assert np.all(fallback_occupancy(unknown, np.zeros_like(unknown), 4.0) == 0.5)
    unknown[:, :10] = False                      # left half known: its top half occupied
    blocked = np.zeros_like(unknown)
    blocked[:10, :10] = True
    p = fallback_occupancy(unknown, blocked, 4.0)
    assert p[2, 12] > 0.6 and p[17, 12] < 0.4 and p[2, 19] < p[2, 12]


def _corridor():
    """1 x 21 corridor, arm in the middle; left: high variance behind a likely-occupied cell; right: free-looking."""
    unknown = np.ones((1, 21), bool)
    unknown[0, 10] = False
    var = np.where(np.arange(21) < 10, 1.0, 0.5)[None, :]
    prob = np.full((1, 21), 0.01)
    prob[0, 9] = 0.99
    return (0, 10), unknown, np.zeros((1, 21), bool), var, prob


def _scored(path, start, var, unknown, q, min_var=0.2, weight=None):
    """(G, C) of a path by hand, survival-weighted: each cell's own variance times the share its predecessor
    leaves, plus its neighbour term -- the strip if the predecessor joined the GP, else the whole disk.

    ``q``: P(contact) per cell [rows, cols], or a function (cells, prev) -> P(contact) per path cell.
    ``weight``: per-cell weight of the variance (the AUC weight), None for 1.
    """
    prev = np.vstack([np.asarray(start)[None], path[:-1]])
    own = np.where(unknown, var, 0.0) * (1.0 if weight is None else weight)
    strip = cell_gain(var, unknown, 4.0, 0.05, min_var, weight=weight) - own
    disk = cell_gain(var, unknown, 4.0, 0.05, min_var, along=False, weight=weight) - own
    left = after_previous(var, unknown, 4.0, 0.05, min_var)[prev[:, 0], prev[:, 1]]
    r, c = path[:, 0], path[:, 1]
    g = own[r, c] * left + np.where(left < 1.0, strip[r, c], disk[r, c])
    return path_value(g, q(path, prev) if callable(q) else q[path[:, 0], path[:, 1]])


def test_survival_weighting_turns_the_path_away_from_a_likely_contact():
    start, unknown, blocked, var, prob = _corridor()
    # min_var 1: no measured cell joins the GP, so a cell's gain is its own variance and the
    # predecessor takes none of it: only the survival weighting differs between the two sides (the AUC
    # weight, which would favour the side next to the likely occupied cell, is off)
    planner = InfoGainPlanner(plan_cost=3.0, n_samples=10, sweep_length=12, min_var=1.0, prior_occ=0.2,
                              auc_weight=False)
    path = planner.plan(start, unknown, blocked, var, np.random.default_rng(0), probability=prob)
    assert _valid(path, start, blocked)
    assert np.all(path[:, 1] > 10) and path.shape[0] == 10            # the whole right side
    # right: 10 cells of gain 0.5, each stopping the path with the calibrated q = Phi(Phi^-1(0.01) + Phi^-1(0.2) 0.5)
    q = float(calibrated_occupancy(0.01, 0.5, 0.2))
    assert q == pytest.approx(0.003006, abs=2e-6)              # Phi(-2.3263 - 0.4208)
    c = (1 - (1 - q) ** 10) / q                       # sum of the survival weights (1 - q)^k, k = 0..9
    assert planner.last_score == pytest.approx(0.5 * c / (c + 3.0))
    # without the weighting (nothing expected to stop the path) the richer left side wins
    path = planner.plan(start, unknown, blocked, var, np.random.default_rng(0), probability=np.zeros((1, 21)))
    assert np.all(path[:, 1] < 10) and path.shape[0] == 10


def test_calibrated_occupancy_moves_the_prior_cells_only():
    # V = 1 (nothing known), latent mean 0: P(occ) 0.5 becomes the prior fraction itself
    assert calibrated_occupancy(0.5, 1.0, 0.2) == pytest.approx(0.2)
    # V = 0: the GP is sure, nothing changes; prior 0.5: nothing changes anywhere
    assert calibrated_occupancy(0.9, 0.0, 0.2) == pytest.approx(0.9)
    assert calibrated_occupancy([0.3, 0.7], [1.0, 0.4], 0.5) == pytest.approx([0.3, 0.7])
    # in between: Phi(Phi^-1(0.8) + Phi^-1(0.2) 0.5) = Phi(0.8416 - 0.4208)
    assert calibrated_occupancy(0.8, 0.5, 0.2) == pytest.approx(0.66305, abs=1e-4)


def test_after_previous_is_the_variance_share_an_adjacent_measurement_leaves():
    var = np.array([[1.0, 0.5, 0.1, 1.0]])
    unknown = np.array([[True, True, True, False]])
    left = after_previous(var, unknown, 4.0, 0.05, 0.2)
    rho2 = np.exp(-1.0 / 16.0)                      # rho_1^2 of the SE kernel, l = 4
    # 1 - rho^2 V / (V + 0.05); 1 where the cell does not join the GP (V <= min_var) or is known
    assert left[0] == pytest.approx([1 - rho2 / 1.05, 1 - rho2 * 0.5 / 0.55, 1.0, 1.0])


def test_occupancy_after_free_is_the_gp_update_for_a_free_predecessor():
    prob, var, unknown = np.full((3, 3), 0.5), np.ones((3, 3)), np.ones((3, 3), bool)
    cells, prev = np.array([[1, 1]]), np.array([[1, 0]])
    # mu = 0, V = 1: the mean moves by rho_1 (-1 - 0) / (1 + 0.05), rho_1 = exp(-1/32) = 0.96923
    q = occupancy_after_free(prob, var, unknown, cells, prev, 4.0, 0.05)
    assert q == pytest.approx([0.177983], abs=1e-6)             # Phi(-0.92308)
    # the predecessor already known, or below min_var (it does not join the GP): no change
    known = unknown.copy()
    known[1, 0] = False
    assert occupancy_after_free(prob, var, known, cells, prev, 4.0, 0.05) == pytest.approx([0.5])
    assert occupancy_after_free(prob, var, unknown, cells, prev, 4.0, 0.05, min_var=1.0) == pytest.approx([0.5])
    # a predecessor the GP thought occupied (mu_p = Phi^-1(0.8) = 0.8416) found free pulls harder:
    # mu_c = 0 - 1.8416 rho_1 / 1.05 = -1.69993
    prob[1, 0] = 0.8
    assert occupancy_after_free(prob, var, unknown, cells, prev, 4.0, 0.05) == pytest.approx([0.044572], abs=1e-5)


def test_given_previous_lets_a_sweep_run_on_after_free_cells():
    # 1 x 12 corridor, arm at the left end, the GP at its prior (P(occ) 0.5, V = 1) everywhere else
    shape = (1, 12)
    unknown = np.ones(shape, bool)
    unknown[0, 0] = False
    var, prob = np.ones(shape), np.full(shape, 0.5)
    planner = InfoGainPlanner(plan_cost=1.5, n_samples=5, sweep_length=11, prior_occ=0.5, given_previous=True,
                              auc_weight=False)
    path = planner.plan((0, 0), unknown, np.zeros(shape, bool), var, np.random.default_rng(0), probability=prob)
    disk = cell_gain(var, unknown, 4.0, 0.05, 0.2, along=False)   # the first cell: start known, the whole disk
    strip = cell_gain(var, unknown, 4.0, 0.05, 0.2) - 1.0           # later ones: the strip term ...
    share = 1 - np.exp(-1.0 / 16.0) / 1.05                          # ... and the share of V = 1 left
    # the first cell stops the path with P 0.5 (its predecessor, the start, is known), every later one with
    # 0.177983 (its predecessor was just found free); the best prefix scores the planner's score
    q = np.r_[0.5, np.full(10, 0.177983)]
    rates = []
    for j in range(1, 12):
        g, c = path_value(np.r_[disk[0, 1], share + strip[0, 2:j + 1]], q[:j])
        rates.append(g / (c + 1.5))
    assert planner.last_score == pytest.approx(max(rates), rel=1e-5)
    assert path.shape[0] == int(np.argmax(rates)) + 1
    # expected measurements of the 4-cell prefix: 1 + 0.5 (1 + 0.822017 + 0.822017^2) = 2.248864; with the
    # unconditioned P(occ) 0.5 at every cell it would be 1 + 0.5 + 0.25 + 0.125 = 1.875
    assert path_value(np.zeros(4), q[:4])[1] == pytest.approx(2.248864, abs=1e-6)


def test_a_sweep_into_the_unknown_counts_the_disk_of_its_first_cell_and_the_strip_of_the_rest():
    # 1 x 9 corridor, arm at the left end, uniform variance, no contact expected
    unknown = np.ones((1, 9), bool)
    unknown[0, 0] = False
    var = np.full((1, 9), 1.0)
    planner = InfoGainPlanner(plan_cost=3.0, n_samples=5, sweep_length=8, length_scale=4.0, min_var=0.2,
                              auc_weight=False)
    path = planner.plan((0, 0), unknown, np.zeros((1, 9), bool), var, np.random.default_rng(1),
                        probability=np.zeros((1, 9)))
    disk = cell_gain(var, unknown, 4.0, 0.05, 0.2, along=False)
    strip = cell_gain(var, unknown, 4.0, 0.05, 0.2) - 1.0
    share = 1 - np.exp(-1.0 / 16.0) / 1.05          # ~0.107 of a cell's own variance once its predecessor was measured
    k = path.shape[0]
    expected = (disk[0, 1] + (share + strip[0, 2:k + 1]).sum()) / (k + 3.0)
    assert planner.last_score == pytest.approx(expected)
    # the best prefix: adding a cell pays only while its reduced gain beats the running rate
    for j in range(1, 9):
        rate = (disk[0, 1] + (share + strip[0, 2:j + 1]).sum()) / (j + 3.0)
        assert rate <= planner.last_score + 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_paths_are_valid_and_score_what_path_value_says(seed):
    rng = np.random.default_rng(seed)
    shape = (30, 34)
    blocked = np.zeros(shape, bool)
    for _ in range(6):
        r, c = rng.integers(0, shape[0] - 3), rng.integers(0, shape[1] - 3)
        blocked[r:r + rng.integers(2, 8), c:c + rng.integers(2, 8)] = True
    start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    blocked[start] = False
    unknown = (rng.random(shape) < 0.7) & ~blocked
    var = np.where(unknown, rng.random(shape), 0.01)
    prob = rng.random(shape)
    given = bool(seed % 2)                         # both survival models
    planner = make_planner(PlannerConfig(strategy="ig", ig_n_samples=60, connect_radius=8.0, ig_prior_occ=0.2,
                                         ig_plan_cost=3.0, ig_given_previous=given))
    path = planner.plan(start, unknown, blocked, var, np.random.default_rng(seed), probability=prob)
    assert _valid(path, start, blocked)

    def q_given(cells, prev):
        q = occupancy_after_free(prob, var, unknown, cells, prev, 4.0, 0.05, 0.2)
        return np.where(unknown[cells[:, 0], cells[:, 1]], calibrated_occupancy(q, var[cells[:, 0], cells[:, 1]],
                                                                                0.2), 0.0)

    q = q_given if given else np.where(unknown, calibrated_occupancy(prob, var, 0.2), 0.0)
    # the AUC weight from the calibrated marginal P(occ): occupied cells count 1 / pi, free ones 1 / (1 - pi)
    q_marginal = np.where(unknown, calibrated_occupancy(prob, var, 0.2), 0.0)
    pi = (blocked.sum() + q_marginal[unknown].sum()) / unknown.size
    g, c = _scored(path, start, var, unknown, q, weight=q_marginal / pi + (1 - q_marginal) / (1 - pi))
    assert planner.last_score == pytest.approx(g / (c + 3.0), rel=1e-9)
    # a call without the probability (the fallback occupancy; bench_planners.py plans so) gives a valid path too
    path = planner.plan(start, unknown, blocked, var, np.random.default_rng(seed))
    assert _valid(path, start, blocked)


def test_nothing_reachable_and_bad_inputs():
    planner = InfoGainPlanner()
    boxed = np.ones((3, 3), bool)
    boxed[1, 1] = False
    assert planner.plan((1, 1), np.ones((3, 3), bool), boxed, np.ones((3, 3)), np.random.default_rng(0)).shape == (0, 2)
    with pytest.raises(ScenexError, match="variance"):
        planner.plan((0, 0), np.ones((3, 3), bool), np.zeros((3, 3), bool), None, np.random.default_rng(0))
    with pytest.raises(ScenexError, match="probability"):
        planner.plan((0, 0), np.ones((3, 3), bool), np.zeros((3, 3), bool), np.ones((3, 3)),
                     np.random.default_rng(0), probability=np.ones((2, 2)))
    with pytest.raises(ScenexError, match="ig_plan_cost"):
        InfoGainPlanner(plan_cost=-1.0)
    with pytest.raises(ScenexError, match="ig_given_previous"):
        PlannerConfig(strategy="ig", ig_given_previous="yes")
    with pytest.raises(ScenexError, match="ig_route_below"):
        PlannerConfig(strategy="ig", ig_route_below=0.0)
    with pytest.raises(ScenexError, match="ig_node_floor"):
        PlannerConfig(strategy="ig", ig_node_floor=-1.0)
    with pytest.raises(ScenexError, match="ig_route_below"):
        InfoGainPlanner(route_below=1.5)
    planner = make_planner(PlannerConfig(strategy="ig", ig_node_floor=0.25, ig_route_below=0.7))
    assert (planner.node_floor, planner.route_below) == (0.25, 0.7)


def test_ig_plugs_into_the_drake_loops_session_as_the_planner_system_calls_it():
    from scenex_drake.core.session import ExplorationSession

    shape = (12, 12)
    reachable = np.ones(shape, bool)
    reachable[:, 10:] = False                     # outside the arm's reach
    session = ExplorationSession(shape, (0, 0), reachable, budget=100)
    prob = np.full(shape, 0.5)
    known = np.zeros(shape, bool)
    known[0, :3] = True
    prob[0, :3] = 0.1
    planner = make_planner(PlannerConfig(strategy="ig", ig_n_samples=30))
    assert planner.needs_variance
    # ExplorationPlanner passes the grid's P(occ), the known mask and the GP variance as flat vectors
    path = session.plan(planner, prob.ravel(), known.ravel(), np.ones(shape).ravel(), np.random.default_rng(0))
    assert _valid(path, (0, 0), ~reachable) and session.path_len == len(path) and not session.done


def _exact_sweep_reduction(length, shape=(41, 80), ell=4.0, noise=0.05, min_var=0.2):
    """Integrated variance removed from the unknown set by a straight sweep of ``length`` cells, by the exact GP.

    SE kernel (signal variance 1), every cell unknown at the start; a measured cell joins the GP only when its
    variance is above ``min_var`` (the tracker's rule); the sweep runs along the middle row from column 5.
    """
    rr, cc = np.mgrid[:shape[0], :shape[1]]
    x = np.c_[rr.ravel(), cc.ravel()].astype(float)
    var, unknown, train = np.ones(x.shape[0]), np.ones(x.shape[0], bool), []
    total0 = var.sum()
    for j in range(length):
        n = (shape[0] // 2) * shape[1] + 5 + j
        unknown[n] = False
        if var[n] > min_var:
            train.append(x[n])
            t = np.array(train)
            k_tt = np.exp(-((t[:, None] - t[None]) ** 2).sum(-1) / (2 * ell * ell)) + noise * np.eye(len(t))
            k_xt = np.exp(-((x[:, None] - t[None]) ** 2).sum(-1) / (2 * ell * ell))
            var = 1.0 - np.einsum("ij,ji->i", k_xt, np.linalg.solve(k_tt, k_xt.T))
    return total0 - (var * unknown).sum()


def test_a_lone_measurement_removes_the_disk_and_a_sweep_cell_the_strip():
    var, unknown = np.ones((41, 41)), np.ones((41, 41), bool)
    s1 = np.exp(-(np.arange(-12, 13) / 4.0) ** 2).sum()          # 7.0898 = sqrt(16 pi)
    assert s1 == pytest.approx(7.0898, abs=1e-4)
    # far from the border the normalised filter of a uniform field is 1: sum_j rho^2 V_j = s1^2 = 50.27
    assert cell_gain(var, unknown, 4.0, 0.05, along=False)[20, 20] == pytest.approx(1 + (s1 ** 2 - 1) / 1.05)  # 47.92
    assert cell_gain(var, unknown, 4.0, 0.05)[20, 20] == pytest.approx(1 + (s1 - 1) / 1.05)                   # 6.800


def test_the_sweep_value_follows_the_exact_gp():
    # the planner's value of a straight sweep of K cells into fresh space: the first cell the disk, every
    # later one its own variance left by its predecessor (1 - rho_1^2 a = 0.105) plus the strip term 5.80
    var, unknown = np.ones((41, 80)), np.ones((41, 80), bool)
    disk = cell_gain(var, unknown, 4.0, 0.05, 0.2, along=False)[20, 40]
    strip = cell_gain(var, unknown, 4.0, 0.05, 0.2)[20, 40] - 1.0
    share = after_previous(var, unknown, 4.0, 0.05, 0.2)[20, 40]
    assert share == pytest.approx(1 - np.exp(-1 / 16) / 1.05)
    for k, exact in ((1, 46.71), (5, 66.97), (20, 170.42)):
        model = disk + (k - 1) * (share + strip)
        assert _exact_sweep_reduction(k) == pytest.approx(exact, abs=0.01)
        assert model == pytest.approx(exact, rel=0.08)           # 47.9 / 71.5 / 160.1
    # the earlier model (every cell the strip value, all but the first scaled by the share): 20.4 for K = 20, 12 %
    assert (strip + 1) * (1 + 19 * share) == pytest.approx(20.41, abs=0.01)


def test_node_weights_add_a_floor_of_the_mean_reachable_variance():
    var = np.array([[0.0, 0.5], [1.0, -0.1]])
    reach = np.array([[True, True], [True, False]])               # mean over reach 0.5
    np.testing.assert_allclose(node_weights(var, reach, 1.0), [[0.5, 1.0], [1.5, 0.5]])
    np.testing.assert_allclose(node_weights(var, reach, 0.0), [[0.0, 0.5], [1.0, 0.0]])


def _banded():
    """20 x 45 map: an unknown pocket (cols 0-5) with the arm, a known free band (cols 6-29, variance 0), and an
    unknown region (cols 30-44, variance 1) beyond the roadmap's 10-cell edge radius."""
    unknown = np.zeros((20, 45), bool)
    unknown[:, :6] = unknown[:, 30:] = True
    unknown[10, 2] = False
    var = np.where(unknown, 1.0, 0.0)
    var[:, :6] = 0.3
    return (10, 2), unknown, np.zeros((20, 45), bool), var


def test_roadmap_nodes_in_known_space_connect_the_arm_to_a_far_region():
    start, unknown, blocked, var = _banded()
    for floor, reaches in ((0.0, False), (1.0, True)):
        planner = InfoGainPlanner(node_floor=floor, n_samples=80)
        planner.plan(start, unknown, blocked, var, np.random.default_rng(3), probability=np.full(var.shape, 0.02))
        rm = planner.last_roadmap
        far = np.isfinite(rm.dist) & (rm.nodes[:, 1] >= 30)
        assert far.any() == reaches


def test_roadmap_edges_avoid_cells_that_would_likely_stop_the_path():
    start, unknown, blocked, var = _banded()
    prob = np.full(var.shape, 0.02)
    prob[5:15, 15:20] = 0.9                                       # a likely hidden object in the band's middle ...
    unknown[5:15, 15:20] = True                                   # ... not yet measured
    for route_below, crosses in ((0.5, False), (1.0, True)):
        planner = InfoGainPlanner(route_below=route_below, n_samples=120)
        path = planner.plan(start, unknown, blocked, var, np.random.default_rng(5), probability=prob)
        cells = planner.last_roadmap.edge_cells
        assert bool((prob[cells[:, 0], cells[:, 1]] > 0.5).any()) == crosses
        assert _valid(path, start, blocked)


def test_auc_weight_counts_each_cell_by_its_share_of_the_occupied_free_pairs():
    # 2 x 5: two known occupied cells, eight unknown ones at P(occ) 0.1 but one at 0.9
    unknown = np.ones((2, 5), bool)
    unknown[0, :2] = False
    blocked = ~unknown
    q = np.full((2, 5), 0.1)
    q[1, 4] = 0.9
    w = auc_weight(q, unknown, blocked)
    # pi = (2 + 7 * 0.1 + 0.9) / 10 = 0.36
    assert w[1, 0] == pytest.approx(0.1 / 0.36 + 0.9 / 0.64)          # 1.684028
    assert w[1, 4] == pytest.approx(0.9 / 0.36 + 0.1 / 0.64)          # 2.656250
    # the weight scales the variance removed cell by cell: a constant weight scales every gain
    var = np.random.default_rng(0).random((2, 5))
    for along in (True, False):
        assert np.allclose(cell_gain(var, unknown, 4.0, 0.05, 0.2, along, weight=np.full((2, 5), 2.5)),
                           2.5 * cell_gain(var, unknown, 4.0, 0.05, 0.2, along))


@pytest.mark.parametrize("mirror", [False, True])
def test_auc_weight_measures_beside_the_cells_the_gp_thinks_occupied(mirror):
    # 3 x 21, arm in the middle of the corridor row 1, the same low P(occ) along the corridor on both sides;
    # beside the corridor the GP puts P(occ) 0.9 on the left half (an object's likely cells) and 0.01 on the
    # right, where the variance is 5 % higher: unweighted, the right pays more
    shape = (3, 21)
    unknown = np.ones(shape, bool)
    unknown[1, 10] = False
    var = np.ones(shape)
    var[:, 11:] = 1.05
    prob = np.full(shape, 0.01)
    prob[[0, 2], :10] = 0.9
    if mirror:
        prob, var = prob[:, ::-1].copy(), var[:, ::-1].copy()
    beside = (lambda p: p[:, 1] > 10) if mirror else (lambda p: p[:, 1] < 10)
    paths = {}
    for weighted in (True, False):
        planner = InfoGainPlanner(plan_cost=3.0, n_samples=10, sweep_length=10, auc_weight=weighted)
        paths[weighted] = planner.plan((1, 10), unknown, np.zeros(shape, bool), var, np.random.default_rng(0),
                                       probability=prob)
        assert _valid(paths[weighted], (1, 10), np.zeros(shape, bool)) and paths[weighted].shape[0] >= 1
    # weighted, it measures beside the likely occupied cells, whichever side they are on ...
    assert np.all(beside(paths[True]))
    # ... and unweighted it takes the side of the higher variance
    assert not np.any(beside(paths[False]))


def test_the_auc_weight_is_on_by_default():
    assert InfoGainPlanner().auc_weight and PlannerConfig().ig_auc_weight
    assert not make_planner(PlannerConfig(strategy="ig", ig_auc_weight=False)).auc_weight
    with pytest.raises(ScenexError, match="ig_auc_weight"):
        PlannerConfig(strategy="ig", ig_auc_weight=1)
