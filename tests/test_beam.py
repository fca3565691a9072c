"""Camera beam model: exact cells and probabilities of single rays on hand-made maps."""

import numpy as np
import pytest

from scenex_drake.core.beam import BeamModel, CameraPose
from scenex_drake.core.grid import GridSpec, OccupancyGrid, expit, logit
from scenex_drake.errors import ScenexError


def _ray_along_row(row, direction=0.0, col=-0.5, max_range=50.0):
    return CameraPose((row + 0.5, col), direction, fov=0.1, n_rays=1, max_range=max_range)


def test_single_ray_cells_and_probabilities():
    truth = np.zeros((5, 10), dtype=bool)
    truth[2, 4] = True
    truth[2, 7] = True  # behind the first hit: never seen
    model = BeamModel(p_occ=0.9, p_emp=0.3, sigma=0.5)
    grid = OccupancyGrid(GridSpec((5, 10)))
    seen = model.observe(grid, truth, _ray_along_row(2))

    expected_seen = np.zeros((5, 10), dtype=bool)
    expected_seen[2, :5] = True
    np.testing.assert_array_equal(seen, expected_seen)
    np.testing.assert_array_equal(grid.known_mask(), expected_seen)

    # ranges of cells 0..4 are 1..5 cells, the hit at 5: G(u) = exp(-2 u^2)
    p = grid.prob()
    for col, u in zip(range(4), (4, 3, 2, 1)):
        g = np.exp(-2.0 * u * u)
        assert p[2, col] == pytest.approx(0.5 + 0.4 * g - 0.2 * (1 - g), abs=1e-12)
    assert p[2, 3] == pytest.approx(0.5 + 0.4 * np.exp(-2) - 0.2 * (1 - np.exp(-2)), abs=1e-12)
    assert p[2, 3] == pytest.approx(0.38120, abs=1e-5)
    assert p[2, 0] == pytest.approx(0.3, abs=1e-12)
    assert p[2, 4] == pytest.approx(0.9, abs=1e-12)
    # behind the hit, and every other row: prior and unknown
    assert np.all(p[2, 5:] == 0.5)
    assert not grid.known_mask()[2, 5:].any()
    assert np.all(p[[0, 1, 3, 4]] == 0.5)


def test_max_range_reading_is_all_empty_and_stops_at_range():
    truth = np.zeros((3, 10), dtype=bool)
    grid = OccupancyGrid(GridSpec((3, 10)))
    BeamModel().observe(grid, truth, _ray_along_row(1, max_range=6.05))
    # samples reach col 5.55: cells 0..5 seen as empty, nothing beyond
    np.testing.assert_allclose(grid.prob()[1, :6], 0.3, atol=1e-12)
    assert not grid.known_mask()[1, 6:].any()


def test_ray_against_minus_col_and_second_view_adds_evidence():
    truth = np.zeros((4, 8), dtype=bool)
    truth[1, 2] = True
    grid = OccupancyGrid(GridSpec((4, 8)))
    pose = _ray_along_row(1, direction=np.pi, col=8.5)
    model = BeamModel()
    model.observe(grid, truth, pose)
    model.observe(grid, truth, pose)
    p = grid.prob()
    assert p[1, 2] == pytest.approx(expit(2 * logit(0.9)), abs=1e-12)  # Eq. 2 twice: 0.98780
    assert p[1, 7] == pytest.approx(expit(2 * logit(0.3)), abs=1e-12)
    assert np.all(p[1, :2] == 0.5)


def test_cell_crossed_by_many_rays_gets_one_update_per_view():
    truth = np.zeros((20, 20), dtype=bool)
    grid = OccupancyGrid(GridSpec((20, 20)))
    pose = CameraPose((10.0, -0.5), 0.0, fov=np.deg2rad(20), n_rays=200, max_range=40)
    BeamModel().observe(grid, truth, pose)
    # no hits: every seen cell is exactly one 0.3 update despite many rays
    known = grid.known_mask()
    assert known[10, :].all()
    np.testing.assert_allclose(grid.prob()[known], 0.3, atol=1e-12)


def test_fan_angles_and_bad_values():
    pose = CameraPose((0, 0), 0.5, fov=1.0, n_rays=3)
    np.testing.assert_allclose(pose.ray_angles(), [0.0, 0.5, 1.0])
    with pytest.raises(ScenexError, match="p_occ"):
        BeamModel(p_occ=0.4)
    with pytest.raises(ScenexError, match="n_rays"):
        CameraPose((0, 0), 0.0, n_rays=0)
    with pytest.raises(ScenexError, match="shape"):
        BeamModel().observe(OccupancyGrid(GridSpec((3, 3))), np.zeros((3, 4), bool), pose)
