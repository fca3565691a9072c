"""Re-observation during touch: object hypotheses tracked between views, and the
cell bookkeeping that keeps the fine grid consistent with the scene as it is now
(the paper's future work, Sec. VIII-B / IX: "constant visual tracking of the
scene during the hand interaction is necessary to keep the scene estimate up to
date").

An object hypothesis is a connected blob of occupied fine cells: for the new
view, the segmented object's voxels projected to the grid (the view's
``occupied`` evidence, ``vision.projection.view_evidence``); for the map, the
blobs of known cells with P(occ) > 0.5 (vision and touch evidence alike, so an
object found only by touch is tracked too). Hypotheses are matched by centroid
and extent with ``scipy.optimize.linear_sum_assignment`` under a gate on the
centroid distance (:func:`match_hypotheses`); :func:`relook_cells` turns the
matches into which cells to reset, and :func:`apply_relook` applies them.

No double counting of static evidence: a re-look's evidence is applied only to
cells that changed (the cells a moved object left and where the view now sees
the table, and the cells it entered, which are reset to the prior first, touch
evidence included) and to cells still unknown. The known cells of an object
that did not move keep their belief unchanged, so looking again at it never
sharpens it.

A moved object's old cells that the view does not see as table keep their
belief: the view says nothing about them (the arm's shadow, the fovea's edge,
occlusion). The two errors cost differently: a free cell left occupied is
never touched, but an occupied cell reset to unknown is swept into, and a
light object there is pushed. On random seed 4 (STC) a partial view of an
ellipsoid (41 -> 23 cells, shifted 14 mm, no table seen where it was, three
cells of segmentation spill on known-free cells) counted as a move and reset
its 18 unseen cells to unknown; the coarse cells over them were then swept
through, and the 50 g ellipsoid, felt by neither the pads nor the joint
torques, was pushed 152 mm. Resetting them was the rule until then.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.optimize import linear_sum_assignment

from scenex_drake.core.grid import GridSpec, OccupancyGrid, expit, logit
from scenex_drake.errors import ScenexError

_log = logging.getLogger("scenex_drake.tracking")


@dataclass(frozen=True)
class Hypothesis:
    """One object hypothesis on the fine grid.

    Attributes:
        centroid: (x, y) of its cell centres in the grid's frame (m).
        extent: (width along x, depth along y) of its cells' bounding box (m).
        cells: bool mask of the grid's shape, its cells.
    """

    centroid: np.ndarray
    extent: np.ndarray
    cells: np.ndarray


@dataclass(frozen=True)
class TrackingParams:
    """How hypotheses are matched and when an object counts as moved.

    Attributes:
        gate: largest centroid distance of a match (m); farther pairs are
            different objects.
        extent_weight: weight of the extent difference in the matching cost
            (cost = centroid distance + weight * |extent difference|, m).
        move_threshold: a matched object moved when its centroid shifted more
            than this (m) and the view confirms it (see ``min_cells``). The
            shift is taken between the view's blob and the old hypothesis's
            cells *this view has evidence about* (seen as an object or as
            table), not all of them: a view that sees only part of an object
            (the fovea's edge, occlusion) halves its blob and moved the
            whole-blob centroid 14-56 mm in re-runs of random seeds 0, 2 and 4
            whose objects moved at most 9 mm, and a few cells of segmentation
            spill on known-free cells then "confirmed" a move. Against the
            seen part those shifts were 2.3-7.9 mm, while the hard table's
            spheroid, which had rolled away, still showed 33 mm (every match
            is logged at DEBUG on ``scenex_drake.tracking``). 15 mm on the
            whole blob had been tried before and was not kept (random seed
            0, U3: 0.986 against 0.990).
        fragment_fraction: a view blob with fewer cells than this share of the
            old hypothesis's seen cells is a fragment of the segmentation
            (random seed 0: 6 cells against 47 seen), no evidence of a move,
            unless the table is seen on at least ``vacated_fraction`` of
            them.
        min_cells: blobs smaller than this (fine cells) are no hypothesis, and
            a move must be confirmed by at least this many cells (left cells
            now seen as table, or entered cells known free before).
        vacated_fraction: an unmatched map hypothesis whose cells the new view
            sees as table for at least this share is gone (it moved away).
            Either way only the cells seen as table are reset (from
            ``min_cells`` of them), and it counts as moved when they reach
            this share or ``2 * min_cells``.
    """

    gate: float = 0.08
    extent_weight: float = 0.5
    move_threshold: float = 0.008
    min_cells: int = 3
    vacated_fraction: float = 0.5
    fragment_fraction: float = 0.5

    def __post_init__(self):
        if not (self.gate > 0 and self.move_threshold > 0 and self.extent_weight >= 0):
            raise ScenexError("tracking needs gate > 0 m, move_threshold > 0 m and extent_weight >= 0")
        if self.min_cells < 1 or not 0 < self.vacated_fraction <= 1 or not 0 <= self.fragment_fraction <= 1:
            raise ScenexError("tracking needs min_cells >= 1, vacated_fraction in (0, 1] and "
                              "fragment_fraction in [0, 1]")


@dataclass(frozen=True)
class Match:
    """A map hypothesis ``old`` seen again as view hypothesis ``new``.

    ``shift`` (m) is between the whole blobs' centroids and ``moved`` says it
    exceeds the move threshold; :func:`relook_cells` decides on the part of
    ``old`` the view sees instead.
    """

    old: int
    new: int
    shift: float
    moved: bool


def hypotheses_from_mask(mask: np.ndarray, spec: GridSpec, min_cells: int = 1) -> list[Hypothesis]:
    """The 8-connected blobs of ``mask`` (bool, ``spec.shape``) with at least ``min_cells`` cells."""
    mask = np.asarray(mask, bool)
    if mask.shape != spec.shape:
        raise ScenexError(f"hypothesis mask has shape {mask.shape}, the grid {spec.shape}")
    lab, n = ndimage.label(mask, structure=np.ones((3, 3), int))
    out = []
    for k in range(1, n + 1):
        cells = lab == k
        if cells.sum() < min_cells:
            continue
        r, c = np.nonzero(cells)
        x, y = spec.cell_center(r, c)
        res = spec.resolution
        out.append(Hypothesis(np.array([x.mean(), y.mean()]),
                              np.array([x.max() - x.min() + res, y.max() - y.min() + res]), cells))
    return out


def _centroid(cells: np.ndarray, spec: GridSpec) -> np.ndarray:
    r, c = np.nonzero(cells)
    x, y = spec.cell_center(r, c)
    return np.array([x.mean(), y.mean()])


def match_hypotheses(old: list, new: list, params: TrackingParams = TrackingParams()) -> list[Match]:
    """One-to-one matches of ``old`` to ``new`` hypotheses (least total cost, gated).

    Returns:
        the matches whose centroid distance is within ``params.gate``;
        ``moved`` when it exceeds ``params.move_threshold``.
    """
    if not old or not new:
        return []
    c_old = np.array([h.centroid for h in old])
    c_new = np.array([h.centroid for h in new])
    e_old = np.array([h.extent for h in old])
    e_new = np.array([h.extent for h in new])
    dist = np.linalg.norm(c_old[:, None, :] - c_new[None, :, :], axis=2)
    cost = dist + params.extent_weight * np.linalg.norm(e_old[:, None, :] - e_new[None, :, :], axis=2)
    cost = np.where(dist <= params.gate, cost, 1e6)  # out of the gate: never chosen over an in-gate pair
    rows, cols = linear_sum_assignment(cost)
    return [Match(int(i), int(j), float(dist[i, j]), bool(dist[i, j] > params.move_threshold))
            for i, j in zip(rows, cols) if dist[i, j] <= params.gate]


@dataclass
class RelookCells:
    """What one re-look view does to the fine grid.

    Attributes:
        reset: cells set back to the prior (log-odds 0, unknown) first: the
            cells a moved object left where the view sees the table, and the
            cells it entered (touch evidence included).
        apply: cells that then take this view's evidence: the reset ones and
            the ones unknown before (the rest keep their belief).
        moved: number of objects found moved (matched and shifted, or gone).
        matches: the matches, for logs.
    """

    reset: np.ndarray
    apply: np.ndarray
    moved: int = 0
    matches: list = field(default_factory=list)


def relook_cells(logodds: np.ndarray, known: np.ndarray, occupied: np.ndarray, empty: np.ndarray,
                 spec: GridSpec, params: TrackingParams = TrackingParams()) -> RelookCells:
    """Decides which cells of the fine grid a re-look view changes.

    Args:
        logodds, known: the fine grid's belief before the view (``spec.shape``).
        occupied, empty: the view's evidence (``view_evidence``), bool.
        spec: the fine grid.
        params: matching and move thresholds.
    """
    known = np.asarray(known, bool)
    occupied, empty = np.asarray(occupied, bool), np.asarray(empty, bool)
    prob = expit(logodds)
    free_before = known & (prob < 0.5)
    old = hypotheses_from_mask(known & (prob > 0.5), spec, params.min_cells)
    new = hypotheses_from_mask(occupied, spec, params.min_cells)
    matches = match_hypotheses(old, new, params)
    reset = np.zeros(spec.shape, bool)
    moved = 0
    for m in matches:
        o, n = old[m.old].cells, new[m.new].cells
        seen = o & (occupied | empty)
        left, entered = o & ~n, n & ~o
        # a move shows as table now seen where it was, or as the object now where the map knew free space
        vacated, arrived = int((left & empty).sum()), int((entered & free_before).sum())
        n_seen = int(seen.sum())
        shift = (float(np.linalg.norm(_centroid(seen, spec) - new[m.new].centroid))
                 if n_seen >= params.min_cells else 0.0)
        if n_seen < params.min_cells:
            verdict = "static (not seen)"
        elif vacated >= params.vacated_fraction * n_seen:
            verdict = "moved (table seen where it was)"
        elif n.sum() < params.fragment_fraction * n_seen:
            verdict = "static (a fragment)"
        elif shift > params.move_threshold and vacated + arrived >= params.min_cells:
            verdict = "moved"
        else:
            verdict = "static"
        _log.debug("match at (%.3f, %.3f): shift %.1f mm (%.1f mm against its %d seen cells), %d -> %d cells, "
                   "left-and-seen-empty %d, entered-known-free %d: %s", *old[m.old].centroid, 1e3 * m.shift,
                   1e3 * shift, n_seen, o.sum(), n.sum(), vacated, arrived, verdict)
        if verdict.startswith("moved"):
            # only where the view contradicts the map: the old cells it does not see as table keep
            # their belief (occluded, outside the fovea, or a partial view of an object that never moved)
            reset |= (left & empty) | entered
            moved += 1
    matched_old = {m.old for m in matches}
    for i, h in enumerate(old):
        if i in matched_old:
            continue
        # not segmented in this view, but the table is seen where the map had it: it moved off those
        # cells (gone, when they are most of it); its cells the view does not see keep their belief
        seen_free = h.cells & empty
        n_free = int(seen_free.sum())
        if n_free >= params.min_cells:
            reset |= seen_free
            moved += int(n_free >= params.vacated_fraction * h.cells.sum() or n_free >= 2 * params.min_cells)
    matched_new = {m.new for m in matches}
    for j, h in enumerate(new):
        if j not in matched_new:
            reset |= h.cells & free_before  # something arrived where the map knew free space
    return RelookCells(reset, reset | ~known, moved, matches)


def apply_relook(grid: OccupancyGrid, cells: RelookCells, occupied: np.ndarray, empty: np.ndarray,
                 p_occ_object: float = 0.9, p_occ_surface: float = 0.2) -> np.ndarray:
    """Applies :func:`relook_cells`' decision to ``grid`` (in place).

    Reset cells go back to log-odds 0 and unknown; then, in ``cells.apply``,
    occupied evidence adds ``logit(p_occ_object)`` and empty evidence
    ``logit(p_occ_surface)`` (the inverse sensor model of the projection).
    Reset cells the view does not see stay unknown, to be explored again.

    Returns:
        bool mask of the cells whose belief or known flag changed.
    """
    before_l, before_k = grid.logodds.copy(), grid.observed.copy()
    grid.logodds[cells.reset] = 0.0
    grid.observed[cells.reset] = False
    occ = np.asarray(occupied, bool) & cells.apply
    emp = np.asarray(empty, bool) & cells.apply & ~occ
    grid.add_logodds(occ, float(logit(p_occ_object)))
    grid.add_logodds(emp, float(logit(p_occ_surface)))
    return (grid.logodds != before_l) | (grid.observed != before_k)


def refresh_coarse(grids, changed_fine: np.ndarray, rule) -> np.ndarray:
    """Re-derives the coarse cells whose fine block changed (``TwoLevelGrid``, in place).

    The fine grid carries the touch evidence too (every haptic measurement
    updates the coarse cell and its fine block), so a changed block's coarse
    cell is set from its fine cells by ``rule`` (``CoarseFromFine``); the
    other coarse cells keep their touch-refined belief.

    Returns:
        bool mask of the coarse cells re-derived.
    """
    k = grids.factor
    rows, cols = grids.coarse.spec.shape
    blocks = np.asarray(changed_fine, bool).reshape(rows, k, cols, k).any(axis=(1, 3))
    if blocks.any():
        keep_l, keep_k = grids.coarse.logodds.copy(), grids.coarse.observed.copy()
        grids.coarse_from_fine(rule)
        grids.coarse.logodds = np.where(blocks, grids.coarse.logodds, keep_l)
        grids.coarse.observed = np.where(blocks, grids.coarse.observed, keep_k)
    return blocks
