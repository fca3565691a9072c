"""The measurement sequencing of Algorithm 1 for a robot that moves cell by cell.

The synthetic benchmark (``core.exploration``) observes a cell instantly; a
real arm needs time to reach each cell, may fail to reach it (IK), and feels a
contact while moving into a cell. :class:`ExplorationSession` holds that
book-keeping as plain arrays so that a Drake LeafSystem can store it in a
discrete state vector (``to_vector`` / ``from_vector``) and stay thin.

One step of Algorithm 1 maps onto the methods as follows:

* ``plan(...)``: ``p_j = planNextMeasurements(P, P_hat)``, from the arm's cell;
* ``target_cell()``: the next cell of p_j the finger must sweep into;
* ``on_measured(contact, ...)``: ``z_t = observe(P, p_j)``; returns the
  measurement for ``P = update(P, z_t)``. On contact the arm stays in (falls
  back to) the cell it came from and a re-plan is requested (``until z_t = occ``);
* ``on_unreachable()``: IK could not reach the target: the cell is excluded and
  a re-plan is requested. The way in that failed is kept: when nothing else is
  left, the cell is tried once more from each other known-free side (a hop to
  that neighbour, then the sweep in), because a hand turned one way can be the
  only thing in the way (a tall box ahead of the other fingers);
* ``on_blocked()``: the arm was stopped on its way into the target by an
  object the pads do not face (the finger's side or back): no measurement,
  the cell is excluded as unreachable, and the arm stays in its cell.

A real finger can also be lifted: ``choose_start`` puts the arm's first cell
where vision saw free space, and when objects wall the arm's part of the
table off from the unknown cells left, ``plan`` hops to a free cell beside
them (``hop``) instead of ending. Unknown cells with no known-free cell
beside them (a pocket walled in by cells found occupied, typically the
inside of an object touched from all sides) are probed from above: the arm's
cell becomes the unknown cell itself, the finger is lowered into it, and
``on_probe`` records what the descent met (a contact: occupied; the sweep
height reached: free).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation, generate_binary_structure

from scenex_drake.core.gridpaths import NEIGHBOURS, grid_graph, reachable_from
from scenex_drake.errors import ScenexError

# scalar slots of the state vector, in order
_SCALARS = ("row", "col", "path_len", "path_idx", "seq", "n_measurements", "n_contacts",
            "n_replans", "n_unreachable", "needs_plan", "done", "n_blocked", "n_hops", "probing",
            "retry_row", "retry_col", "n_retries")

# bit k of ``ways`` (k = index in gridpaths.NEIGHBOURS): the sweep into the cell in that
# direction has been tried and failed or is being tried; RETRY: the cell was given up by IK
# alone, so another way in may still work
_WAYS = tuple(tuple(int(v) for v in d) for d in NEIGHBOURS)
RETRY = 16


@dataclass
class Measurement:
    """One haptic measurement z_t of one planning cell with its sensor model."""

    seq: int
    row: int
    col: int
    contact: bool
    p_z_given_occ: float
    p_z_given_emp: float


class ExplorationSession:
    """Path following, measurement counting and re-planning state.

    Args:
        shape: planning grid (rows, cols).
        start: the arm's initial cell (row, col).
        reachable: bool mask of cells the finger may be sent to (workspace).
        budget: maximum number of haptic measurements (None: unlimited).
        max_path: capacity of the stored path (cells).
    """

    def __init__(self, shape, start, reachable, budget=None, max_path=None):
        self.shape = (int(shape[0]), int(shape[1]))
        n = self.shape[0] * self.shape[1]
        self.max_path = int(max_path or 4 * n + 4)
        self.reachable = np.asarray(reachable, dtype=bool).reshape(self.shape)
        if budget is not None and budget < 0:
            raise ScenexError(f"measurement budget must be >= 0, got {budget}")
        self.budget = budget
        r, c = int(start[0]), int(start[1])
        if not (0 <= r < self.shape[0] and 0 <= c < self.shape[1]):
            raise ScenexError(f"start cell {start} lies outside the planning grid of shape {self.shape}")
        self.path = np.zeros((self.max_path, 2), dtype=np.int64)
        self.unreachable = ~self.reachable.copy()
        self.row, self.col = r, c
        self.path_len = self.path_idx = 0
        self.seq = self.n_measurements = self.n_contacts = self.n_replans = self.n_unreachable = 0
        self.n_blocked = self.n_hops = 0
        self.probing = 0   # the arm's cell is an unknown cell the finger is being lowered into
        # cells given up because a contact on the way in lay beside them: no sweep reaches them,
        # a probe from above may
        self.sidestepped = np.zeros(self.shape, dtype=bool)
        self.ways = np.zeros(self.shape, dtype=np.int64)
        self.retry_row = self.retry_col = -1   # the cell being tried again (-1: none)
        self.n_retries = 0
        self.needs_plan = 1
        self.done = 0

    # --- state vector ------------------------------------------------------------
    def vector_size(self) -> int:
        return len(_SCALARS) + 2 * self.max_path + 3 * self.unreachable.size

    def to_vector(self) -> np.ndarray:
        scalars = np.array([getattr(self, k) for k in _SCALARS], dtype=float)
        return np.concatenate([scalars, self.path.ravel().astype(float), self.unreachable.ravel().astype(float),
                               self.sidestepped.ravel().astype(float), self.ways.ravel().astype(float)])

    def from_vector(self, v) -> ExplorationSession:
        v = np.asarray(v, dtype=float)
        ns = len(_SCALARS)
        for k, x in zip(_SCALARS, v[:ns]):
            setattr(self, k, int(round(x)))
        self.path = v[ns:ns + 2 * self.max_path].reshape(self.max_path, 2).round().astype(np.int64)
        n = self.shape[0] * self.shape[1]
        o = ns + 2 * self.max_path
        self.unreachable = v[o:o + n].reshape(self.shape) > 0.5
        self.sidestepped = v[o + n:o + 2 * n].reshape(self.shape) > 0.5
        self.ways = v[o + 2 * n:o + 3 * n].reshape(self.shape).round().astype(np.int64)
        return self

    # --- Algorithm 1 ---------------------------------------------------------------
    def blocked(self, prob, known, occupied_threshold=0.5) -> np.ndarray:
        """Cells the finger may not enter: known occupied, or unreachable."""
        return (np.asarray(known, bool) & (np.asarray(prob) > occupied_threshold)) | self.unreachable

    def budget_left(self) -> bool:
        return self.budget is None or self.n_measurements < self.budget

    def plan(self, planner, prob, known, variance, rng, probability=None) -> np.ndarray:
        """Plan the next measurement path from the arm's cell; sets ``done`` when none is left.

        ``probability``: the GP's P(occ) per cell, passed on to planners that
        take it (``needs_probability``, e.g. ``ig``).
        """
        known = np.asarray(known, bool).reshape(self.shape)
        blocked = self.blocked(np.asarray(prob).reshape(self.shape), known)
        unknown = ~known & ~blocked
        self.needs_plan = 0
        if not self.budget_left():
            self.done, self.path_len, self.path_idx = 1, 0, 0
            return np.zeros((0, 2), dtype=np.int64)
        if blocked[self.row, self.col] or not unknown.any():
            # the arm's cell was found occupied (a probe met an object), or no cell is left to
            # sweep into: no path starts there; a hop or a probe may still be made
            return self._hop_or_end(prob, known)
        if self.retry_row >= 0 and unknown[self.retry_row, self.retry_col] and \
                abs(self.retry_row - self.row) + abs(self.retry_col - self.col) == 1:
            # a retry is a sweep into that cell from this side, not whatever way a planner takes
            return self._set_path(np.array([[self.retry_row, self.retry_col]], dtype=np.int64))
        var = None if variance is None else np.asarray(variance).reshape(self.shape)
        extra = {}
        if probability is not None and getattr(planner, "needs_probability", False):
            extra["probability"] = np.asarray(probability, dtype=float).reshape(self.shape)
        path = np.asarray(planner.plan((self.row, self.col), unknown, blocked, var, rng, **extra), dtype=np.int64)
        path = path.reshape(-1, 2)[: self.max_path]
        self.n_replans += 1
        if len(path) == 0:
            return self._hop_or_end(prob, known)
        return self._set_path(path)

    def _set_path(self, path: np.ndarray) -> np.ndarray:
        self.path[: len(path)] = path
        self.path_len, self.path_idx = len(path), 0
        return path

    def _hop_or_end(self, prob, known) -> np.ndarray:
        """No path from the arm's cell: hop (or probe) elsewhere and plan again, else done."""
        self.path_len, self.path_idx = 0, 0
        prob = np.asarray(prob).reshape(self.shape)
        if self.hop(prob, known) or self.retry(prob, known):
            self.needs_plan = 1
        else:
            self.done = 1
        return np.zeros((0, 2), dtype=np.int64)

    def current_path(self) -> np.ndarray:
        return self.path[self.path_idx: self.path_len].copy()

    def target_cell(self) -> tuple[int, int]:
        """Where the finger should be now: the next path cell, or its own cell."""
        if self.done or self.needs_plan or self.path_idx >= self.path_len:
            return self.row, self.col
        r, c = self.path[self.path_idx]
        return int(r), int(c)

    def moving(self) -> bool:
        return not (self.done or self.needs_plan or self.path_idx >= self.path_len)

    def on_measured(self, contact: bool, p_z_given_occ: float, p_z_given_emp: float, cell=None) -> Measurement:
        """The finger swept into the target cell and the detector gave z_t.

        ``cell`` is where a contact was located (the cell holding the contact
        point), when that is known and is not the arm's own cell; default the
        target cell. A contact located beside the target leaves the target
        unmeasured and excluded (the same way in would meet it again).
        """
        if not self.moving():
            raise RuntimeError("on_measured called with no target cell")
        r, c = self.target_cell()
        self._end_retry(r, c)
        if contact and cell is not None:
            cr, cc = int(cell[0]), int(cell[1])
            if 0 <= cr < self.shape[0] and 0 <= cc < self.shape[1] and (cr, cc) not in ((self.row, self.col), (r, c)):
                # the obstacle is beside the way into the target, not in it: the target stays
                # unmeasured and is given up, or the same path would meet the same obstacle again
                self.unreachable[r, c] = True
                self.sidestepped[r, c] = True
                self.ways[r, c] &= ~RETRY
                r, c = cr, cc
        self.seq += 1
        self.n_measurements += 1
        m = Measurement(self.seq, r, c, bool(contact), float(p_z_given_occ), float(p_z_given_emp))
        if contact:
            # the finger stays in the cell it came from; the path is void
            self.n_contacts += 1
            self.needs_plan = 1
        else:
            self.row, self.col = r, c
            self.path_idx += 1
            if self.path_idx >= self.path_len:
                self.needs_plan = 1
        if not self.budget_left():
            self.done = 1
        return m

    def on_blocked(self) -> None:
        """The arm was stopped on its way into the target cell, by contact
        the tactile pads cannot feel: exclude the cell, stay, re-plan. When
        the target was the arm's own cell, its cell moves as in
        :meth:`on_unreachable`."""
        r, c = self.target_cell()
        self._end_retry(r, c)
        self.unreachable[r, c] = True
        self.ways[r, c] &= ~RETRY   # something is in the way: not tried again, it would be pushed
        self.n_blocked += 1
        self.needs_plan = 1
        if (r, c) == (self.row, self.col):
            # stopped on the way to its own cell (the first move): no plan can start from there
            self._move_off(r, c)

    def hop(self, prob, known, occupied_threshold=0.5) -> bool:
        """No path from the arm's cell reaches an unknown cell, but unknown
        cells are left in another part of the free space (walled off by
        objects): the arm's cell moves to a known-free cell beside the
        nearest of them, which the finger is lifted over to and lowered into
        (see :meth:`choose_start`). Returns False when there is none."""
        prob = np.asarray(prob, dtype=float).reshape(self.shape)
        known = np.asarray(known, bool).reshape(self.shape)
        blocked = self.blocked(prob, known, occupied_threshold)
        reach = reachable_from(grid_graph(~blocked), self.shape, (self.row, self.col))
        left = ~known & ~blocked & ~reach
        # cells no sweep reaches, a probe from above may: given up beside a contact and walled
        # in, with no known-free cell beside them (the inside of an object touched from all
        # sides). Beside a free cell, the contact was the neighbour's, and a finger lowered
        # there would meet it with the rest of the hand (demo: 3 such probes, all wrong)
        cross = generate_binary_structure(2, 1)
        known_free = known & ~(prob > occupied_threshold)
        pocket = left | (~known & self.sidestepped & ~binary_dilation(known_free, structure=cross))
        if not pocket.any():
            return False
        beside = binary_dilation(left, structure=cross)  # left's 4-neighbours
        here = (self.row, self.col)
        if not left.any() or self._nearest_clear(prob, known, beside & ~reach, occupied_threshold) == here:
            # no known-free cell beside any of them: lower the finger into the nearest one itself
            cells = np.argwhere(pocket)
            if here != (self.row, self.col) or len(cells) == 0:
                return False
            d = np.hypot(*(cells - np.array(here)).T)
            self.row, self.col = (int(v) for v in cells[np.argmin(d)])
            self.probing = 1
        self.n_hops += 1
        return True

    def on_probe(self, contact: bool, p_z_given_occ: float, p_z_given_emp: float) -> Measurement:
        """The finger was lowered into the arm's (unknown) cell from above and met something
        (``contact``) or reached the sweep height: a measurement of that cell. After a
        contact the arm's cell is occupied and the next :meth:`plan` hops away from it."""
        if not self.probing:
            raise RuntimeError("on_probe called with no probe under way")
        self.probing = 0
        self.sidestepped[self.row, self.col] = False
        self.unreachable[self.row, self.col] = False   # measured now: known, free or occupied
        self.seq += 1
        self.n_measurements += 1
        if contact:
            self.n_contacts += 1
        self.needs_plan = 1
        if not self.budget_left():
            self.done = 1
        return Measurement(self.seq, self.row, self.col, bool(contact), float(p_z_given_occ), float(p_z_given_emp))

    def _nearest_clear(self, prob, known, allowed, occupied_threshold) -> tuple[int, int]:
        """Sets the arm's cell to the nearest ``allowed`` known-free cell, by
        the preference of :meth:`choose_start`; unchanged when there is none."""
        occupied = known & (prob > occupied_threshold)
        free = self._free(prob, known, occupied_threshold)
        ring = np.ones((3, 3), bool)  # a cell and its eight neighbours; off the grid counts as not free
        ring_not_free = binary_dilation(~free, structure=ring, border_value=1)
        ring_occupied = binary_dilation(occupied, structure=ring)
        here = np.array([self.row, self.col])
        free &= allowed
        for candidates in (free & ~ring_not_free, free & ~ring_occupied, free):
            cells = np.argwhere(candidates)
            if len(cells):
                d = np.hypot(*(cells - here).T)
                self.row, self.col = (int(v) for v in cells[np.argmin(d)])
                break
        return self.row, self.col

    def choose_start(self, prob, known, occupied_threshold=0.5) -> tuple[int, int]:
        """Moves the arm's cell, before its first move, to a cell it can be put down in.

        The finger is lowered into its first cell from above, where vision
        alone says what is there: the cell chosen is the one nearest the
        current cell (the start posture's) that is reachable and known free,
        preferring one whose eight neighbours are known free too (the hand is
        wider than a cell), then one with no known-occupied neighbour, then
        any known-free cell; with none, the cell stays. Returns the cell.
        """
        prob = np.asarray(prob, dtype=float).reshape(self.shape)
        known = np.asarray(known, bool).reshape(self.shape)
        return self._nearest_clear(prob, known, np.ones(self.shape, bool), occupied_threshold)

    def _move_off(self, r: int, c: int) -> None:
        """The arm's own cell (r, c) cannot be reached: its cell becomes the
        nearest cell not yet found unreachable; with none left the session is done."""
        self.probing = 0
        free = np.argwhere(~self.unreachable)
        if len(free) == 0:
            self.done = 1
            return
        d = np.abs(free - np.array([r, c])).sum(axis=1)
        self.row, self.col = (int(v) for v in free[np.argmin(d)])

    def on_unreachable(self) -> None:
        """IK failed for the target cell: exclude it and re-plan.

        When the failing target is the arm's own cell (its start cell, or the
        cell it falls back to), the arm's cell moves to the nearest cell not
        yet found unreachable; with none left the session is done.
        """
        r, c = self.target_cell()
        self._end_retry(r, c)
        self.unreachable[r, c] = True
        self.sidestepped[r, c] = False   # not even from above
        way = (r - self.row, c - self.col)
        if way in _WAYS:
            self.ways[r, c] |= RETRY | (1 << _WAYS.index(way))
        self.n_unreachable += 1
        self.needs_plan = 1
        if (r, c) == (self.row, self.col):
            self._move_off(r, c)

    def retry(self, prob, known, occupied_threshold=0.5) -> bool:
        """Nothing is left to sweep into: a cell given up because IK found no
        plan into it (``on_unreachable``) is tried again from a known-free
        4-neighbour whose way in (that neighbour to the cell) has not been
        tried. The nearest such neighbour becomes the arm's cell (a hop, unless
        the arm is there) and the cell is no longer excluded, so the next plan
        sweeps into it. Each way into a cell is tried once. Returns False when
        no cell is left to try."""
        prob = np.asarray(prob, dtype=float).reshape(self.shape)
        known = np.asarray(known, bool).reshape(self.shape)
        free = self._free(prob, known, occupied_threshold)
        wanted = ((self.ways & RETRY) > 0) & ~known & self.unreachable & self.reachable
        best = None
        for r, c in np.argwhere(wanted):
            for k, (dr, dc) in enumerate(_WAYS):
                nr, nc = int(r) - dr, int(c) - dc   # a sweep in direction k starts there
                if (self.ways[r, c] >> k) & 1 or not (0 <= nr < self.shape[0] and 0 <= nc < self.shape[1]):
                    continue
                if free[nr, nc]:
                    key = (math.hypot(nr - self.row, nc - self.col), int(r), int(c), k, nr, nc)
                    best = key if best is None or key < best else best
        if best is None:
            return False
        _, r, c, k, nr, nc = best
        self.ways[r, c] |= 1 << k
        self.unreachable[r, c] = False
        self.retry_row, self.retry_col = r, c
        self.n_retries += 1
        if (nr, nc) != (self.row, self.col):
            self.row, self.col = nr, nc
            self.n_hops += 1
        return True

    def _free(self, prob, known, occupied_threshold) -> np.ndarray:
        """Cells the finger may be put down in: known free and not given up."""
        return known & ~(prob > occupied_threshold) & ~self.unreachable

    def _end_retry(self, r: int, c: int) -> None:
        """A target (r, c) was measured, blocked or found unreachable: a retry of that
        cell is over. When the target was the arm's own cell (the hop of a retry failed),
        the cell being tried is excluded again."""
        if self.retry_row < 0:
            return
        if (r, c) == (self.row, self.col) and (r, c) != (self.retry_row, self.retry_col):
            self.unreachable[self.retry_row, self.retry_col] = True
        elif (r, c) != (self.retry_row, self.retry_col):
            return
        self.retry_row = self.retry_col = -1
