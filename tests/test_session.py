import numpy as np
import pytest

from scenex_drake.core.planners import PlannerConfig, make_planner
from scenex_drake.core.session import ExplorationSession
from scenex_drake.errors import ScenexError


def _grid(shape):
    return np.full(shape, 0.5), np.zeros(shape, bool)


def test_stc_walk_without_contacts_measures_every_cell_once_and_returns():
    shape = (4, 6)
    s = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    prob, known = _grid(shape)
    path = s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    assert s.n_replans == 1 and len(path) == 24
    seen = []
    while s.moving():
        m = s.on_measured(False, 0.1, 0.9)
        seen.append((m.row, m.col))
    assert len(set(seen)) == 24 and s.needs_plan == 1
    assert (s.row, s.col) == (0, 0)          # the tour ends where it started
    assert s.n_measurements == 24 and s.seq == 24


def test_contact_keeps_the_arm_in_its_cell_and_asks_for_a_plan():
    shape = (4, 4)
    s = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    prob, known = _grid(shape)
    s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    first = s.target_cell()
    s.on_measured(False, 0.1, 0.9)
    second = s.target_cell()
    m = s.on_measured(True, 0.99, 0.01)
    assert (m.row, m.col) == second and m.contact and m.seq == 2
    assert (s.row, s.col) == first and s.needs_plan == 1 and not s.moving()
    assert s.target_cell() == first and s.n_contacts == 1
    # the contact cell is now known occupied: the next plan avoids it
    prob[second], known[second] = 0.99, True
    known[first] = True
    prob[first] = 0.1
    path = s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    assert len(path) > 0 and not any(tuple(c) == second for c in path)


def test_state_vector_round_trip():
    shape = (3, 5)
    s = ExplorationSession(shape, (1, 2), np.ones(shape, bool), budget=7)
    prob, known = _grid(shape)
    s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    s.on_measured(False, 0.2, 0.8)
    s.on_unreachable()
    v = s.to_vector()
    t = ExplorationSession(shape, (0, 0), np.ones(shape, bool), budget=7).from_vector(v)
    np.testing.assert_array_equal(t.to_vector(), v)
    assert (t.row, t.col, t.n_measurements, t.n_unreachable) == (s.row, s.col, 1, 1)


def test_budget_and_unreachable_own_cell():
    shape = (3, 3)
    s = ExplorationSession(shape, (0, 0), np.ones(shape, bool), budget=2)
    prob, known = _grid(shape)
    s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    s.on_measured(False, 0.2, 0.8)
    s.on_measured(False, 0.2, 0.8)
    assert s.done == 1 and not s.moving()
    # IK cannot reach the arm's own start cell: it moves to the nearest other one
    s2 = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    s2.on_unreachable()
    assert s2.unreachable[0, 0] and (s2.row, s2.col) in {(0, 1), (1, 0)} and s2.needs_plan == 1
    with pytest.raises(ScenexError, match="budget"):
        ExplorationSession(shape, (0, 0), np.ones(shape, bool), budget=-1)
    with pytest.raises(ScenexError, match="outside"):
        ExplorationSession(shape, (5, 0), np.ones(shape, bool))


def test_unreachable_cells_are_blocked_and_nothing_left_means_done():
    shape = (2, 2)
    reach = np.array([[True, False], [False, False]])
    s = ExplorationSession(shape, (0, 0), reach)
    prob, known = _grid(shape)
    known[0, 0] = True
    prob[0, 0] = 0.1
    path = s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    assert len(path) == 0 and s.done == 1


def test_a_contact_beside_the_target_is_charged_there_and_gives_the_target_up():
    import numpy as np

    from scenex_drake.core.planners import PlannerConfig, make_planner
    from scenex_drake.core.session import ExplorationSession

    s = ExplorationSession((3, 3), (0, 0), np.ones((3, 3), bool), budget=20)
    s.plan(make_planner(PlannerConfig("stc")), np.full((3, 3), 0.5), np.zeros((3, 3), bool), None,
           np.random.default_rng(0))
    target = s.target_cell()
    beside = (1, 1) if target != (1, 1) else (1, 0)
    m = s.on_measured(True, 0.9, 0.1, cell=beside)
    assert (m.row, m.col) == beside and m.contact
    assert s.unreachable[target] and not s.unreachable[beside]
    assert (s.row, s.col) == (0, 0) and s.needs_plan
    # located in the target itself: the target is the occupied one, nothing given up
    s2 = ExplorationSession((3, 3), (0, 0), np.ones((3, 3), bool), budget=20)
    s2.plan(make_planner(PlannerConfig("stc")), np.full((3, 3), 0.5), np.zeros((3, 3), bool), None,
            np.random.default_rng(0))
    m2 = s2.on_measured(True, 0.9, 0.1, cell=s2.target_cell())
    assert not s2.unreachable[m2.row, m2.col]


def test_choose_start_prefers_a_cell_inside_known_free_space():
    s = ExplorationSession((6, 6), (0, 0), np.ones((6, 6), bool))
    prob, known = np.full((6, 6), 0.2), np.ones((6, 6), bool)
    prob[0, 1] = 0.9                 # an object beside the start posture's cell
    known[4:, 4:] = False
    # the nearest cell whose eight neighbours are all on the grid and known free
    assert s.choose_start(prob, known) == (2, 1)  # (1, 1) and (1, 2) neighbour the object
    s2 = ExplorationSession((6, 6), (0, 0), np.ones((6, 6), bool))
    assert s2.choose_start(np.full((6, 6), 0.5), np.zeros((6, 6), bool)) == (0, 0)  # nothing known: stay


def test_blocked_on_the_way_to_its_own_cell_moves_the_arm_cell():
    s = ExplorationSession((3, 3), (1, 1), np.ones((3, 3), bool))
    s.on_blocked()                   # the first move, to its own cell, was stopped
    assert s.unreachable[1, 1] and s.n_blocked == 1 and (s.row, s.col) != (1, 1)
    assert abs(s.row - 1) + abs(s.col - 1) == 1 and not s.done


def test_a_walled_off_unknown_region_is_reached_by_a_hop_not_the_end():
    # a wall of known-occupied cells across the grid; unknown cells only beyond it
    shape = (5, 7)
    prob, known = np.full(shape, 0.2), np.ones(shape, bool)
    prob[:, 3] = 0.9
    known[:, 5:] = False
    s = ExplorationSession(shape, (2, 0), np.ones(shape, bool))
    path = s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    assert len(path) == 0 and not s.done and s.needs_plan and s.n_hops == 1
    assert (s.row, s.col) == (2, 4)  # the free cell beside the unknown ones nearest the arm
    path = s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))
    assert len(path) > 0 and {tuple(c) for c in path} >= {(r, c) for r in range(5) for c in (5, 6)}
    # nothing unknown left anywhere: the end
    s2 = ExplorationSession(shape, (2, 0), np.ones(shape, bool))
    s2.plan(make_planner(PlannerConfig("stc")), prob, np.ones(shape, bool), None, np.random.default_rng(0))
    assert s2.done and s2.n_hops == 0


def test_plan_passes_the_gp_probability_to_planners_that_take_it():
    shape = (6, 6)
    prob, known = _grid(shape)
    var = np.ones(shape)
    p_occ = np.full(shape, 0.5)
    p_occ[:, 1] = 0.999                      # a wall of likely contacts right of the start column
    ig = make_planner(PlannerConfig("ig"))
    s = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    got = s.plan(ig, prob, known, var, np.random.default_rng(3), probability=p_occ)
    want = ig.plan((0, 0), ~known, np.zeros(shape, bool), var, np.random.default_rng(3), probability=p_occ)
    np.testing.assert_array_equal(got, want)
    # the first step goes down the free column, not into the likely contact
    assert tuple(got[0]) == (1, 0)
    # a planner that takes no probability is called without it
    s2 = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    assert len(s2.plan(make_planner(PlannerConfig("u3")), prob, known, var, np.random.default_rng(3),
                       probability=p_occ)) > 0


def test_an_unknown_pocket_walled_in_by_occupied_cells_is_probed_from_above():
    # a 5 x 5 table, all seen free but a ring of occupied cells around two unknown ones
    shape = (5, 5)
    prob = np.full(shape, 0.1)
    known = np.ones(shape, bool)
    ring = [(1, 1), (1, 2), (1, 3), (2, 1), (2, 4), (3, 1), (3, 2), (3, 3), (2, 0)]
    for rc in ring:
        prob[rc] = 0.9
    known[2, 2] = known[2, 3] = False   # the pocket: (2, 2), (2, 3); (2, 4) closes it on the right
    prob[2, 2] = prob[2, 3] = 0.5
    s = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    stc = make_planner(PlannerConfig("stc"))
    path = s.plan(stc, prob, known, None, np.random.default_rng(0))
    # nothing reachable by sliding, no free cell beside the pocket: the arm's cell becomes the nearest
    # pocket cell, to be lowered into
    assert len(path) == 0 and s.needs_plan == 1 and not s.done
    assert (s.row, s.col) == (2, 2) and s.probing == 1 and s.n_hops == 1
    m = s.on_probe(True, 0.9, 0.1)
    assert (m.row, m.col, m.contact, m.seq) == (2, 2, True, 1) and s.n_contacts == 1 and s.probing == 0
    prob[2, 2], known[2, 2] = 0.9, True          # the grid took the contact
    # the arm's cell is occupied now: the next plan hops again, into the other pocket cell
    assert len(s.plan(stc, prob, known, None, np.random.default_rng(0))) == 0
    assert (s.row, s.col) == (2, 3) and s.probing == 1 and s.n_hops == 2
    m = s.on_probe(False, 0.1, 0.9)
    assert (m.row, m.col, m.contact) == (2, 3, False) and s.n_measurements == 2
    prob[2, 3], known[2, 3] = 0.1, True
    assert len(s.plan(stc, prob, known, None, np.random.default_rng(0))) == 0 and s.done
    with pytest.raises(RuntimeError):
        s.on_probe(False, 0.1, 0.9)


def test_a_cell_given_up_beside_a_contact_is_probed_from_above_when_walled_in():
    shape = (1, 4)
    prob, known = np.full(shape, 0.5), np.zeros(shape, bool)
    prob[0, 0], known[0, 0] = 0.1, True
    s = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    stc = make_planner(PlannerConfig("stc"))
    assert [tuple(c) for c in s.plan(stc, prob, known, None, np.random.default_rng(0))][0] == (0, 1)
    # on the way into (0, 1) the finger met something it places in (0, 2): (0, 1) is given up
    m = s.on_measured(True, 0.9, 0.1, cell=(0, 2))
    assert (m.row, m.col) == (0, 2) and s.sidestepped[0, 1] and s.unreachable[0, 1]
    prob[0, 2], known[0, 2] = 0.9, True
    # (0, 3), walled off by the occupied (0, 2) with no free cell beside it, is probed; (0, 1) is
    # not: beside the free (0, 0), the contact was (0, 2)'s
    assert len(s.plan(stc, prob, known, None, np.random.default_rng(0))) == 0
    assert (s.row, s.col) == (0, 3) and s.probing == 1
    s.on_probe(True, 0.9, 0.1)
    prob[0, 3], known[0, 3] = 0.9, True
    s.plan(stc, prob, known, None, np.random.default_rng(0))
    assert s.done and s.sidestepped[0, 1]


def test_the_inside_of_an_object_touched_from_every_side_is_probed_from_above():
    shape = (3, 3)
    prob, known = np.full(shape, 0.1), np.ones(shape, bool)
    for rc in ((0, 1), (1, 0), (1, 2), (2, 1)):
        prob[rc] = 0.9                             # found occupied on every side of (1, 1)
    prob[1, 1], known[1, 1] = 0.5, False
    s = ExplorationSession(shape, (0, 0), np.ones(shape, bool))
    s.sidestepped[1, 1] = s.unreachable[1, 1] = True   # given up when a contact was charged beside it
    assert len(s.plan(make_planner(PlannerConfig("stc")), prob, known, None, np.random.default_rng(0))) == 0
    assert (s.row, s.col) == (1, 1) and s.probing == 1
    v = s.to_vector()                                  # the state vector keeps the mask
    t = ExplorationSession(shape, (0, 0), np.ones(shape, bool)).from_vector(v)
    assert t.sidestepped[1, 1] and t.probing == 1 and (t.row, t.col) == (1, 1)
    m = s.on_probe(True, 0.9, 0.1)
    assert (m.row, m.col, m.contact) == (1, 1, True) and not s.sidestepped.any() and not s.unreachable[1, 1]
    s2 = ExplorationSession(shape, (0, 0), np.ones(shape, bool)).from_vector(v)
    s2.on_unreachable()                                # IK cannot lower the finger there
    assert not s2.sidestepped.any() and s2.probing == 0 and s2.unreachable[1, 1]


def _walk_to(s, cell):
    """Measures the path's cells free until the target is ``cell``; returns the way in (d_row, d_col)."""
    while s.moving() and s.target_cell() != cell:
        s.on_measured(False, 0.1, 0.9)
    assert s.target_cell() == cell
    return cell[0] - s.row, cell[1] - s.col


def _one_unknown_in_the_middle():
    """A 3 x 3 grid known free but its centre, the arm at (1, 0) with its path walked up to the
    sweep into the centre: (session, prob, known, planner, rng, the way in)."""
    prob, known = np.full((3, 3), 0.2), np.ones((3, 3), bool)
    known[1, 1] = False
    stc, rng = make_planner(PlannerConfig("stc")), np.random.default_rng(0)
    s = ExplorationSession((3, 3), (1, 0), np.ones((3, 3), bool))
    s.plan(stc, prob, known, None, rng)
    return s, prob, known, stc, rng, _walk_to(s, (1, 1))


def test_a_cell_ik_gave_up_from_one_side_is_tried_from_each_other_free_side_once():
    # IK finds no sweep into the unknown cell from any side
    s, prob, known, stc, rng, way = _one_unknown_in_the_middle()
    ways = {way}
    s.on_unreachable()
    assert s.unreachable[1, 1] and s.needs_plan
    for _ in range(5):
        hops = s.n_hops
        s.plan(stc, prob, known, None, rng)
        if s.done:
            break
        # put down beside it on a side not tried yet, and the cell is a target again
        assert s.needs_plan and s.n_hops == hops + 1 and (s.retry_row, s.retry_col) == (1, 1)
        way = (1 - s.row, 1 - s.col)
        assert abs(way[0]) + abs(way[1]) == 1 and way not in ways and not s.unreachable[1, 1]
        s.plan(stc, prob, known, None, rng)
        ways.add(_walk_to(s, (1, 1)))
        s.on_unreachable()
        assert s.unreachable[1, 1] and s.retry_row == -1
    assert s.done and ways == {(1, 0), (-1, 0), (0, 1), (0, -1)} and 1 <= s.n_retries <= 3


def test_a_retried_cell_is_measured_once_reached_and_a_blocked_cell_is_never_retried():
    s, prob, known, stc, rng, _ = _one_unknown_in_the_middle()
    s.on_unreachable()
    s.plan(stc, prob, known, None, rng)          # the retry's hop
    s.plan(stc, prob, known, None, rng)
    _walk_to(s, (1, 1))
    m = s.on_measured(True, 0.9, 0.1)            # reached from another side: a contact
    assert (m.row, m.col) == (1, 1) and s.retry_row == -1 and not s.unreachable[1, 1]
    # stopped by the arm on the way in: something is there, and a retry would push it
    s2, *_ = _one_unknown_in_the_middle()
    s2.on_blocked()
    s2.plan(stc, prob, known, None, rng)
    assert s2.done and s2.n_retries == 0
    # the hop of a retry fails (the finger cannot be put down there): the cell is given up again
    s3, *_ = _one_unknown_in_the_middle()
    s3.on_unreachable()
    s3.plan(stc, prob, known, None, rng)
    assert s3.retry_row == 1
    s3.on_unreachable()
    assert s3.unreachable[1, 1] and s3.retry_row == -1
