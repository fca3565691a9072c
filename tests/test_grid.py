import numpy as np
import pytest

from scenex_drake.core.grid import (
    L_MAX,
    CoarseFromFine,
    GridSpec,
    OccupancyGrid,
    TwoLevelGrid,
    expit,
    log_likelihood_ratio,
    logit,
)
from scenex_drake.errors import ScenexError


def test_prior_is_half_and_everything_unknown():
    g = OccupancyGrid(GridSpec((3, 4), 0.05))
    np.testing.assert_allclose(g.prob(), 0.5)
    assert g.unknown_mask().all() and not g.known_mask().any()


def test_bayes_update_matches_eq2():
    g = OccupancyGrid(GridSpec((2, 2)))
    cell = (np.array([0]), np.array([1]))
    g.update(cell, 0.8, 0.3)
    # Eq. 2 with prior 0.5: 0.8*0.5 / (0.8*0.5 + 0.3*0.5)
    assert g.prob()[0, 1] == pytest.approx(0.8 / 1.1, abs=1e-12)
    g.update(cell, 0.8, 0.3)
    p1 = 0.8 / 1.1
    assert g.prob()[0, 1] == pytest.approx(0.8 * p1 / (0.8 * p1 + 0.3 * (1 - p1)), abs=1e-12)
    assert g.known_mask().sum() == 1 and g.prob()[1, 1] == 0.5


def test_update_cell_is_eq2_on_one_cell():
    spec = GridSpec((3, 4), 0.1)
    a, b = OccupancyGrid(spec), OccupancyGrid(spec)
    step = log_likelihood_ratio(0.95, 0.05)
    assert step == pytest.approx(np.log(19.0), abs=1e-12)
    for _ in range(3):  # the third contact hits the clamp
        a.update((np.array([1]), np.array([2])), 0.95, 0.05)
        b.update_cell(1, 2, step)
    np.testing.assert_array_equal(a.logodds, b.logodds)
    np.testing.assert_array_equal(a.observed, b.observed)
    assert b.prob()[1, 2] == pytest.approx(expit(min(3 * np.log(19.0), L_MAX)))
    assert b.observed.sum() == 1


def test_clamping_keeps_cells_revisable():
    g = OccupancyGrid(GridSpec((1, 1)), l_max=np.log(99.0))
    for _ in range(50):
        g.update(np.array([0]), 0.99, 0.01)
    assert g.prob()[0, 0] == pytest.approx(0.99, abs=1e-12)
    g.update(np.array([0]), 0.01, 0.99)
    assert g.prob()[0, 0] == pytest.approx(0.5, abs=1e-12)


def test_logit_expit_inverse_and_default_clamp():
    p = np.array([1e-3, 0.2, 0.5, 0.9])
    np.testing.assert_allclose(expit(logit(p)), p, atol=1e-12)
    assert expit(L_MAX) == pytest.approx(0.999)


def test_cell_of_and_centres_are_consistent():
    spec = GridSpec((4, 6), 0.03, origin=(0.2, -0.1))
    centres = spec.cell_centers()
    r, c, inside = spec.cell_of(centres)
    assert inside.all()
    np.testing.assert_array_equal(r * spec.cols + c, np.arange(spec.size))
    assert spec.cell_center(0, 0) == pytest.approx((0.215, -0.085))
    _, _, inside = spec.cell_of([[0.19, 0.0], [0.2 + 6 * 0.03 + 1e-9, 0.0]])
    assert not inside.any()


@pytest.mark.parametrize("kwargs, field", [
    (dict(shape=(0, 3)), "shape"), (dict(shape=(3,)), "shape"),
    (dict(shape=(3, 3), resolution=-0.1), "resolution"),
    (dict(shape=(3, 3), origin=(np.nan, 0)), "origin"),
])
def test_bad_grid_specs_name_the_field(kwargs, field):
    with pytest.raises(ScenexError, match=field):
        GridSpec(**kwargs)


def test_two_level_update_touches_one_coarse_cell_and_its_block():
    g = TwoLevelGrid(GridSpec((3, 4), 0.03), factor=3)
    assert g.fine.spec.shape == (9, 12) and g.fine.spec.resolution == pytest.approx(0.01)
    g.update_cell(1, 2, 0.9, 0.1)
    assert g.coarse.known_mask().sum() == 1 and g.coarse.prob()[1, 2] == pytest.approx(0.9)
    fine_known = g.fine.known_mask()
    assert fine_known.sum() == 9 and fine_known[3:6, 6:9].all()
    np.testing.assert_allclose(g.fine.prob()[3:6, 6:9], 0.9)


def test_coarse_from_fine_rules():
    g = TwoLevelGrid(GridSpec((2, 2), 0.02), factor=2)
    f = g.fine
    # block (0,0): all four fine cells seen empty at p=0.2
    f.update_inverse((slice(0, 2), slice(0, 2)), 0.2)
    # block (0,1): three empty, one occupied -> occupied wins
    f.update_inverse((slice(0, 2), slice(2, 4)), 0.2)
    f.update_inverse((np.array([1]), np.array([3])), 0.95 / 0.2 / (0.95 / 0.2 + 0.05 / 0.8))
    # block (1,0): one fine cell seen -> below the known fraction
    f.update_inverse((np.array([2]), np.array([0])), 0.2)
    g.coarse_from_fine(CoarseFromFine(known_fraction=0.5, mode="peak"))
    P = g.coarse.prob()
    assert P[0, 0] == pytest.approx(0.2) and P[0, 1] == pytest.approx(0.95)
    np.testing.assert_array_equal(g.coarse.known_mask(), [[True, True], [False, False]])
    assert P[1, 0] == 0.5 and P[1, 1] == 0.5
    g.coarse_from_fine(CoarseFromFine(known_fraction=0.5, mode="mean"))
    P = g.coarse.prob()
    # mean log-odds of three cells at 0.2 and one at 0.95
    assert P[0, 1] == pytest.approx(expit((3 * logit(0.2) + logit(0.95)) / 4))
    assert P[0, 0] == pytest.approx(0.2) and P[1, 0] == 0.5
    np.testing.assert_array_equal(g.coarse.known_mask(), [[True, True], [False, False]])
    with pytest.raises(ScenexError, match="mode"):
        CoarseFromFine(mode="max")
