"""Re-observation bookkeeping (vision.tracking): matching hypotheses between views and the cells a re-look changes."""

import numpy as np

from scenex_drake.core.grid import CoarseFromFine, GridSpec, OccupancyGrid, TwoLevelGrid, logit
from scenex_drake.vision.tracking import (
    Hypothesis,
    TrackingParams,
    apply_relook,
    hypotheses_from_mask,
    match_hypotheses,
    refresh_coarse,
    relook_cells,
)

SPEC = GridSpec((12, 12), 0.01, (0.0, 0.0))


def _hyp(x, y, w=0.05, d=0.04):
    return Hypothesis(np.array([x, y]), np.array([w, d]), np.zeros(SPEC.shape, bool))


def test_tracker_matches_shifted_hypotheses_and_flags_only_the_real_move():
    old = [_hyp(0.10, 0.10), _hyp(0.30, 0.10), _hyp(0.20, 0.40, 0.08, 0.08)]
    # the new view lists them in another order: one moved 3 cm, one 2 mm, one not at all
    new = [_hyp(0.20, 0.40, 0.08, 0.08), _hyp(0.10 + 0.03, 0.10), _hyp(0.30, 0.10 + 0.002)]
    m = {x.old: x for x in match_hypotheses(old, new)}
    assert sorted(m) == [0, 1, 2]
    assert (m[0].new, m[1].new, m[2].new) == (1, 2, 0)
    assert abs(m[0].shift - 0.03) < 1e-9 and m[0].moved
    assert abs(m[1].shift - 0.002) < 1e-9 and not m[1].moved
    assert m[2].shift == 0.0 and not m[2].moved


def test_tracker_gate_leaves_far_hypotheses_unmatched():
    m = match_hypotheses([_hyp(0.1, 0.1)], [_hyp(0.1 + 0.09, 0.1)], TrackingParams(gate=0.08))
    assert m == []
    assert len(match_hypotheses([_hyp(0.1, 0.1)], [_hyp(0.1 + 0.07, 0.1)], TrackingParams(gate=0.08))) == 1


def test_hypotheses_are_blobs_with_centroid_and_extent():
    mask = np.zeros(SPEC.shape, bool)
    mask[2:5, 3:7] = True          # 3 rows (y) x 4 cols (x)
    mask[9, 9] = True              # a speck, below min_cells
    hs = hypotheses_from_mask(mask, SPEC, min_cells=3)
    assert len(hs) == 1
    np.testing.assert_allclose(hs[0].centroid, [0.05, 0.035])
    np.testing.assert_allclose(hs[0].extent, [0.04, 0.03])
    assert hs[0].cells.sum() == 12


def _scene():
    """A map with an object on cols 2..4, rows 2..4 (vision + touch evidence), the rest known free."""
    g = OccupancyGrid(SPEC)
    g.observed[:] = True
    g.logodds[:] = logit(0.2)
    g.logodds[2:5, 2:5] = logit(0.9) + 2.0    # vision plus a pad contact
    return g


def test_a_moved_object_vacates_its_cells_and_occupies_the_new_ones():
    g = _scene()
    occupied = np.zeros(SPEC.shape, bool)
    occupied[2:5, 6:9] = True                 # the view sees it 4 cm further along +x
    empty = ~occupied
    empty[:, 10:] = False                     # a shadow: no evidence there
    cells = relook_cells(g.logodds, g.observed, occupied, empty, SPEC)
    assert cells.moved == 1
    before = g.logodds.copy()
    changed = apply_relook(g, cells, occupied, empty)
    p = g.prob()
    # the cells it left: touch evidence reset, the table now seen there is free
    assert np.all(p[2:5, 2:5] < 0.5)
    np.testing.assert_allclose(g.logodds[2:5, 2:5], logit(0.2))
    # its new cells: occupied (they were known free)
    assert np.all(p[2:5, 6:9] > 0.5)
    np.testing.assert_allclose(g.logodds[2:5, 6:9], logit(0.9))
    # every other known cell keeps its belief: the static evidence is not counted twice
    other = np.ones(SPEC.shape, bool)
    other[2:5, 2:9] = False
    np.testing.assert_array_equal(g.logodds[other], before[other])
    assert changed.sum() == 18


def test_a_static_object_seen_again_is_not_sharpened():
    g = _scene()
    occupied = np.zeros(SPEC.shape, bool)
    occupied[2:5, 2:5] = True
    occupied[2, 5] = True                      # one noisy cell at the edge
    cells = relook_cells(g.logodds, g.observed, occupied, ~occupied, SPEC)
    assert cells.moved == 0
    before = g.logodds.copy()
    changed = apply_relook(g, cells, occupied, ~occupied)
    assert not changed.any()
    np.testing.assert_array_equal(g.logodds, before)


def test_unknown_cells_take_the_view_and_a_vanished_object_is_reset():
    g = _scene()
    g.observed[8:, :] = False
    g.logodds[8:, :] = 0.0
    occupied = np.zeros(SPEC.shape, bool)
    empty = np.ones(SPEC.shape, bool)          # the object is gone (pushed out of view): table seen
    cells = relook_cells(g.logodds, g.observed, occupied, empty, SPEC)
    assert cells.moved == 1
    apply_relook(g, cells, occupied, empty)
    assert np.all(g.prob()[2:5, 2:5] < 0.5)
    assert g.observed[8:, :].all() and np.all(g.prob()[8:, :] < 0.5)


def test_a_vanished_object_keeps_the_cells_the_view_does_not_see():
    # the hard table's rolling spheroid: gone from most of its cells, part of it behind the arm
    g = _scene()
    before = g.logodds.copy()
    occupied = np.zeros(SPEC.shape, bool)
    empty = np.ones(SPEC.shape, bool)
    empty[2, 2:5] = False                      # its first row is not seen
    cells = relook_cells(g.logodds, g.observed, occupied, empty, SPEC)
    assert cells.moved == 1
    apply_relook(g, cells, occupied, empty)
    np.testing.assert_allclose(g.logodds[3:5, 2:5], logit(0.2))
    np.testing.assert_array_equal(g.logodds[2, 2:5], before[2, 2:5])


def test_a_moved_object_keeps_its_old_cells_that_the_view_does_not_see():
    g = _scene()
    before = g.logodds.copy()
    occupied = np.zeros(SPEC.shape, bool)
    occupied[2:5, 6:9] = True
    empty = ~occupied
    empty[2:5, 2:4] = False                    # the arm's shadow over part of where it was
    cells = relook_cells(g.logodds, g.observed, occupied, empty, SPEC)
    assert cells.moved == 1
    apply_relook(g, cells, occupied, empty)
    # no evidence about the shadowed cells: vision and touch evidence kept, not reset to unknown
    assert g.observed[2:5, 2:4].all()
    np.testing.assert_array_equal(g.logodds[2:5, 2:4], before[2:5, 2:4])
    np.testing.assert_allclose(g.logodds[2:5, 4], logit(0.2))     # seen as table: free
    np.testing.assert_allclose(g.logodds[2:5, 6:9], logit(0.9))   # its new cells


def test_a_partial_view_of_an_unmoved_object_resets_none_of_its_cells():
    # random seed 4's false move: a 6 x 7 object seen half (the fovea's edge cuts it), its centroid
    # 14 mm off, and spill on three known-free cells beside it confirms a "move"
    g = _scene()
    g.logodds[2:8, 2:9] = logit(0.9) + 2.0
    before = g.logodds.copy()
    occupied = np.zeros(SPEC.shape, bool)
    occupied[2:8, 2:5] = True                  # the half the view sees
    occupied[8, 2:5] = True                    # spill on known-free cells
    empty = np.zeros(SPEC.shape, bool)
    empty[9:, :] = True                        # the table in front; the rest of the object unseen
    cells = relook_cells(g.logodds, g.observed, occupied, empty, SPEC)
    # the whole blobs' centroids are 21 mm apart; against the half the view sees, 5 mm: not moved
    assert cells.matches[0].shift > 0.02 and cells.moved == 0
    changed = apply_relook(g, cells, occupied, empty)
    assert not cells.reset.any() and not changed.any()
    np.testing.assert_array_equal(g.logodds, before)


def test_a_fragment_of_an_object_in_the_view_is_no_move():
    # random seed 0: the view segments 6 cells of an object whose 47 cells it sees
    g = _scene()
    g.logodds[2:8, 2:9] = logit(0.9) + 2.0
    before = g.logodds.copy()
    occupied = np.zeros(SPEC.shape, bool)
    occupied[6:8, 7:10] = True                 # a corner of it and one column of spill
    empty = np.zeros(SPEC.shape, bool)
    empty[8:, :] = True
    cells = relook_cells(g.logodds, g.observed, occupied, empty, SPEC)
    assert len(cells.matches) == 1 and cells.moved == 0
    apply_relook(g, cells, occupied, empty)
    np.testing.assert_array_equal(g.logodds, before)
    # the same blob with the table seen on most of the object: it did move
    empty2 = empty.copy()
    empty2[2:6, 2:9] = True
    cells2 = relook_cells(g.logodds, g.observed, occupied, empty2, SPEC)
    assert cells2.moved == 1 and cells2.reset[2:6, 2:9].all()


def test_refresh_coarse_rederives_only_the_changed_blocks():
    two = TwoLevelGrid(GridSpec((4, 4), 0.03), 3)
    two.fine.observed[:] = True
    two.fine.logodds[:] = -1.0
    two.coarse_from_fine()
    two.coarse.logodds[0, 0] = 3.0             # touch evidence on two coarse cells
    two.coarse.logodds[3, 3] = 3.0
    changed = np.zeros(two.fine.spec.shape, bool)
    changed[1, 1] = True
    two.fine.logodds[1, 1] = 2.0
    blocks = refresh_coarse(two, changed, CoarseFromFine())
    assert blocks.sum() == 1 and blocks[0, 0]
    np.testing.assert_allclose(two.coarse.logodds[0, 0], (8 * -1.0 + 2.0) / 9)
    assert two.coarse.logodds[3, 3] == 3.0


def test_an_object_outside_the_fovea_that_moved_frees_the_cells_where_the_table_is_seen():
    g = _scene()
    g.logodds[2:6, 2:6] = logit(0.9)             # a 4 x 4 cell object
    occupied = np.zeros(SPEC.shape, bool)       # not segmented in this view
    empty = np.zeros(SPEC.shape, bool)
    empty[2:5, 2:4] = True                       # the table is seen on 6 of its 16 cells
    before = g.logodds.copy()
    cells = relook_cells(g.logodds, g.observed, occupied, empty, SPEC)
    assert cells.moved == 1
    apply_relook(g, cells, occupied, empty)
    np.testing.assert_allclose(g.logodds[2:5, 2:4], logit(0.2))
    np.testing.assert_array_equal(g.logodds[2:6, 4:6], before[2:6, 4:6])   # not seen: kept
    # two cells seen as table (below min_cells) are noise at an edge: kept
    g2 = _scene()
    e2 = np.zeros(SPEC.shape, bool)
    e2[2, 2:4] = True
    c2 = relook_cells(g2.logodds, g2.observed, occupied, e2, SPEC)
    assert c2.moved == 0 and not c2.reset.any()
