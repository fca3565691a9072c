"""Taxel binning of contact-surface faces (pure numpy)."""

import numpy as np
import pytest

from scenex_drake.core.tactile import (
    TaxelGrid,
    bin_faces,
    fan_triangulate,
    pressure_image,
    subdivide_triangles,
)
from scenex_drake.errors import ScenexError

PITCH = 3.4e-3
GRID = TaxelGrid(rows=14, cols=6, pitch=PITCH)  # SDH-2 proximal pad


def test_grid_is_centred_by_default():
    assert GRID.origin == pytest.approx((-3 * PITCH, -7 * PITCH))
    np.testing.assert_allclose(GRID.taxel_center(0, 0), [-2.5 * PITCH, -6.5 * PITCH])
    row, col, inside = GRID.locate([[0.0, 0.0, 0.1], [0.011, 0.0, 0.0]])
    assert (row[0], col[0], inside[0]) == (7, 3, True)
    assert not inside[1]  # x beyond +3 pitches = 10.2 mm


def test_single_face_lands_in_its_taxel():
    xy = GRID.taxel_center(9, 4)
    img = bin_faces([[xy[0] + 1e-3, xy[1] - 1e-3, 0.0]], [2e-6], [5000.0], GRID)
    assert img.shape == (14, 6)
    assert img[9, 4] == pytest.approx(5000.0 * 2e-6 / PITCH**2)  # 865.05 Pa
    assert np.count_nonzero(img) == 1


def test_force_conserved_and_outside_faces_ignored():
    rng = np.random.default_rng(0)
    n = 400
    inside = np.column_stack([rng.uniform(-0.0101, 0.0101, n), rng.uniform(-0.0237, 0.0237, n), rng.normal(0, 1e-3, n)])
    areas = rng.uniform(1e-7, 1e-6, n)
    press = rng.uniform(0.0, 3e4, n)
    img = bin_faces(inside, areas, press, GRID)
    total_in = float((press * areas).sum())
    assert img.sum() * PITCH**2 == pytest.approx(total_in, rel=0.02)
    assert img.sum() * PITCH**2 == pytest.approx(total_in, rel=1e-12)
    outside = np.array([[0.0, 0.03, 0.0], [-0.02, 0.0, 0.0], [0.0103, 0.0, 0.0]])
    img2 = bin_faces(np.vstack([inside, outside]), np.r_[areas, [1e-6] * 3], np.r_[press, [1e5] * 3], GRID)
    np.testing.assert_array_equal(img2, img)
    assert np.all(bin_faces(np.zeros((0, 3)), [], [], GRID) == 0)


def test_fan_triangulation_of_a_square():
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float) * 0.01
    tris, prs = fan_triangulate(verts, [1.0, 2.0, 3.0, 4.0], [[0, 1, 2, 3]], [[0.005, 0.005, 0.0]], [2.5])
    assert tris.shape == (4, 3, 3) and prs.shape == (4, 3)
    areas = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    np.testing.assert_allclose(areas, 0.25e-4)
    np.testing.assert_array_equal(prs[3], [2.5, 4.0, 1.0])  # last edge wraps to vertex 0


def test_subdivision_integrates_a_linear_field_exactly():
    tri = np.array([[[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.0, 0.03, 0.0]]])
    corner_p = 1000.0 + 1e5 * tri[0, :, 0] + 2e5 * tri[0, :, 1]
    c, a, p = subdivide_triangles(tri, corner_p[None], max_edge=0.004)
    n = int(np.ceil(np.hypot(0.02, 0.03) / 0.004))  # 10
    assert c.shape == (n * n, 3)
    area = 0.5 * 0.02 * 0.03
    assert a.sum() == pytest.approx(area)
    # exact integral of a linear field = area * value at the centroid
    assert (a * p).sum() == pytest.approx(area * corner_p.mean(), rel=1e-12)
    np.testing.assert_allclose(p, 1000.0 + 1e5 * c[:, 0] + 2e5 * c[:, 1])


def test_uniform_pressure_over_the_whole_pad_reads_uniform():
    x0, y0 = GRID.origin
    x1, y1 = x0 + 6 * PITCH, y0 + 14 * PITCH
    sq = np.array([[[x0, y0, 0], [x1, y0, 0], [x1, y1, 0]], [[x0, y0, 0], [x1, y1, 0], [x0, y1, 0]]])
    img = pressure_image(sq, np.full((2, 3), 2.0e4), GRID)
    assert img.mean() == pytest.approx(2.0e4, rel=1e-9)
    assert np.abs(img / 2.0e4 - 1).max() < 0.12
    # coarse faces binned by centroid only put everything into two taxels
    coarse = pressure_image(sq, np.full((2, 3), 2.0e4), GRID, max_edge=1.0)
    assert np.count_nonzero(coarse) == 2


def test_bad_inputs():
    with pytest.raises(ScenexError, match="pitch"):
        TaxelGrid(6, 13, 0.0)
    with pytest.raises(ScenexError, match="centroids"):
        bin_faces(np.zeros((3, 3)), np.zeros(2), np.zeros(3), GRID)
