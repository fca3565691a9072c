"""The exploration loop of Algorithm 1 on a synthetic scene.

Starting from the occupancy grid after the camera views, repeat::

    P_hat = predict(P)                 # GP, only when the planner needs it
    p_j = planNextMeasurements(P, P_hat)
    repeat: t++; z_t = observe(P, p_j); P = update(P, z_t)   until z_t = contact
    j++

until the unknown set is empty, the planner finds nothing reachable, or the
measurement budget is spent. Observing a cell draws a synthetic haptic reading
from the ground truth with :class:`SyntheticTouch`; both outcomes update the
grid by Eq. 2 with that same sensor model. On a contact the finger stays in the
cell it came from and the path is re-planned. Map quality (AUC of the plain OG
and of the GP-predicted map against the ground truth) is recorded every
``record_every`` measurements.

The GP is fitted once, on the camera grid, and afterwards only brought up to
date with :meth:`GridGP.add_measurement` (a rank-one update) for each cell the
finger measures for the first time; it is never refitted.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.ndimage

from scenex_drake.core.grid import OccupancyGrid, log_likelihood_ratio
from scenex_drake.core.metrics import auc
from scenex_drake.errors import ScenexError


@dataclass(frozen=True)
class SyntheticTouch:
    """Binary haptic sensor of the synthetic benchmark.

    Eq. 2 uses P(contact | occ) = p_contact_occ, P(contact | emp) =
    p_contact_emp and their complements for "no contact". 0.95 / 0.05: a
    touch is far more reliable than the camera (a log-odds step of +-2.94,
    against the camera's -0.85 for free space), yet not taken as infallible,
    so one reading moves a cell to 0.95 or 0.05, never to certainty.

    With ``draw_noise=False`` (default) the reading is the ground truth
    (contact iff the cell is occupied), as in a noise-free simulation; with
    True it is drawn: contact with probability ``p_contact_occ`` on an
    occupied cell and ``p_contact_emp`` on an empty one. (Drawn false
    contacts mark free cells as obstacles the planners then avoid; at 5 % per
    reading they soon wall the arm in, which is why noise is off by default.)
    """

    p_contact_occ: float = 0.95
    p_contact_emp: float = 0.05
    draw_noise: bool = False

    def __post_init__(self):
        if not (0.0 <= self.p_contact_emp < self.p_contact_occ <= 1.0):
            raise ScenexError("touch model needs 0 <= p_contact_emp < p_contact_occ <= 1, "
                              f"got {self.p_contact_emp}, {self.p_contact_occ}")

    def read(self, occupied: bool, rng: np.random.Generator) -> bool:
        """One synthetic reading (True = contact) of a cell whose true state is ``occupied``."""
        if not self.draw_noise:
            return bool(occupied)
        return bool(rng.random() < (self.p_contact_occ if occupied else self.p_contact_emp))

    def likelihoods(self, contact: bool) -> tuple[float, float]:
        """(P(z | occ), P(z | emp)) of the reading z."""
        if contact:
            return self.p_contact_occ, self.p_contact_emp
        return 1.0 - self.p_contact_occ, 1.0 - self.p_contact_emp


@dataclass(frozen=True)
class ExplorationConfig:
    """Every parameter of one exploration run.

    Attributes:
        budget: haptic measurements allowed (t stops there).
        record_every: measurements between two map-quality checkpoints; the
            GP is predicted at each (O(N) after incremental updates), so this
            sets the cost of recording. Also at t = 0 and at the budget.
        start: the arm's initial cell ``(row, col)``, or ``"top_left"``: the
            cell nearest to (rows-1, 0), i.e. the top-left corner of the map
            drawn with +y up, where the hand starts in the paper's demo (Sec.
            VIII-B), among the cells of the largest 4-connected free region
            of the ground truth (so the arm is not sealed in a corner pocket).
        gp_min_var: a measured cell that is not yet a GP training cell joins
            the training set only when it is informative: the GP's latent
            variance there exceeds this, or the sign of the GP's mean
            disagrees with the cell's target. A sweep measures neighbouring
            cells one after another; most add nothing the GP does not
            already predict, and every added cell costs an O(M^2) update and,
            once the training cap is reached, evicts a camera cell. 0.2 of
            the default signal variance 1: about the variance one cell away
            from a single training cell (length scale 3). 0 adds every
            measured cell.
        touch: the synthetic haptic sensor.
        gp_map: how the GP-predicted map is formed: ``"fill_unknown"`` keeps
            the OG's value on known cells and uses the GP's P(occ) (Eq. 7)
            on the unknown set (Sec. VIII-A-2 queries the GP for C_i in P_u);
            ``"gp"`` uses the GP's P(occ) everywhere.
        blocked_above: a known cell with P(occ) above this is an obstacle the
            planner must route around.
    """

    budget: int = 10000
    record_every: int = 100
    start: object = "top_left"
    touch: SyntheticTouch = field(default_factory=SyntheticTouch)
    gp_map: str = "fill_unknown"
    blocked_above: float = 0.5
    gp_min_var: float = 0.2

    def __post_init__(self):
        if int(self.budget) < 0:
            raise ScenexError(f"exploration budget must be >= 0 measurements, got {self.budget}")
        if int(self.record_every) < 1:
            raise ScenexError(f"record_every must be >= 1 measurement, got {self.record_every}")
        if self.gp_map not in ("fill_unknown", "gp"):
            raise ScenexError(f"gp_map must be 'fill_unknown' or 'gp', got {self.gp_map!r}")
        if not self.gp_min_var >= 0:
            raise ScenexError(f"gp_min_var must be >= 0 (a latent variance), got {self.gp_min_var}")
        if not (0.0 < self.blocked_above < 1.0):
            raise ScenexError(f"blocked_above must be a probability in (0, 1), got {self.blocked_above}")

    def checkpoints(self) -> np.ndarray:
        """Measurement counts at which map quality is recorded."""
        marks = np.arange(0, int(self.budget) + 1, int(self.record_every))
        if marks[-1] != int(self.budget):
            marks = np.r_[marks, int(self.budget)]
        return marks

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class ExplorationResult:
    """What one run recorded.

    Attributes:
        measurements: checkpoint measurement counts (same for every run of
            one config; after the run stopped the last values are held).
        og_auc, gp_auc: AUC of the OG and of the GP-predicted map there.
        n_measurements: measurements actually made.
        n_plans: paths planned; n_contacts: readings that were contacts.
        stop_reason: "explored" (unknown set empty), "unreachable" (planner
            found no path) or "budget".
        unknown_left: cells still unknown at the end.
        plan_s, gp_s: seconds spent planning / updating and predicting the GP,
            per checkpoint interval (``len(measurements) - 1`` entries).
    """

    measurements: np.ndarray
    og_auc: np.ndarray
    gp_auc: np.ndarray
    n_measurements: int
    n_plans: int
    n_contacts: int
    stop_reason: str
    unknown_left: int
    plan_s: np.ndarray
    gp_s: np.ndarray
    final_grid: OccupancyGrid | None = None


def start_cell(truth: np.ndarray, start="top_left") -> tuple[int, int]:
    """The arm's initial cell (see :attr:`ExplorationConfig.start`)."""
    truth = np.asarray(truth, dtype=bool)
    rows, cols = truth.shape
    if isinstance(start, str):
        if start != "top_left":
            raise ScenexError(f"start must be 'top_left' or a (row, col) cell, got {start!r}")
        if truth.all():
            raise ScenexError("the ground-truth map has no free cell for the arm to start in")
        # a finger moving in the plane cannot leave a pocket sealed by objects:
        # start in the largest 4-connected free region
        labels, n = scipy.ndimage.label(~truth)
        largest = 1 + int(np.argmax(np.bincount(labels.ravel(), minlength=n + 1)[1:]))
        free_r, free_c = np.nonzero(labels == largest)
        i = np.argmin((free_r - (rows - 1)) ** 2 + free_c ** 2)
        return int(free_r[i]), int(free_c[i])
    r, c = int(start[0]), int(start[1])
    if not (0 <= r < rows and 0 <= c < cols):
        raise ScenexError(f"start cell {start} lies outside the map of shape {truth.shape}")
    if truth[r, c]:
        raise ScenexError(f"start cell {start} is occupied in the ground truth; the arm must start in free space")
    return r, c


def gp_map_probability(gp_prob: np.ndarray, grid: OccupancyGrid, mode: str) -> np.ndarray:
    """The GP-predicted map scored against the ground truth (see ExplorationConfig.gp_map)."""
    return gp_map_from(gp_prob, grid.prob(), grid.observed, mode)


def gp_map_from(gp_prob, og_prob, known, mode: str = "fill_unknown") -> np.ndarray:
    """The GP-predicted map from the GP's P(occ) and the OG's P(occ) and known
    mask: the one definition both the benchmark and the Drake run score."""
    if mode == "gp":
        return np.asarray(gp_prob)
    return np.where(np.asarray(known, bool), og_prob, gp_prob)


class GpTracker:
    """Keeps a ``GridGP`` fitted on the camera grid up to date, measurement by measurement.

    After each haptic measurement the cell's GP target is handed to
    ``GridGP.add_measurement`` (a rank-one update for a new training cell, a
    mean-only update for a new target of a training cell) when it is news:
    for a cell the tracker already gave the GP, only a changed target; for
    any other cell, only when it is informative (``min_var``, see
    ``ExplorationConfig.gp_min_var``). The GP is never refitted.

    Args:
        gp: an unfitted ``GridGP``.
        grid: the camera grid it is fitted on (``fit_grid``).
        rng: draws the training cells.
        targets: maps an array of P(occ) to GP targets
            (``gp.targets_from_probabilities`` with the GP's config).
        min_var: latent variance above which a new cell is informative.
    """

    def __init__(self, gp, grid: OccupancyGrid, rng: np.random.Generator, targets, min_var: float = 0.0):
        self.gp = gp
        self._targets = targets
        self.min_var = float(min_var)
        self.given = np.full(grid.spec.size, np.nan)
        train_idx = np.asarray(gp.fit_grid(grid.prob(), grid.known_mask(), rng), dtype=np.int64).ravel()
        self.given[train_idx] = targets(grid.prob().ravel()[train_idx])
        self.n_updates = 0
        self._cache = None

    def measured(self, flat_idx: int, p_occ: float) -> None:
        """Cell ``flat_idx`` was measured and now has P(occ) = ``p_occ``."""
        y = float(self._targets(np.array([p_occ]))[0])
        last = self.given[flat_idx]
        if last == y:
            return
        if np.isnan(last) and self.min_var > 0:
            mean, var, _ = self.predict()
            if var[flat_idx] <= self.min_var and np.sign(mean[flat_idx]) == np.sign(y):
                return
        self.given[flat_idx] = y
        self.gp.add_measurement(int(flat_idx), y)
        self.n_updates += 1
        self._cache = None

    def predict(self):
        """(mean, var, prob) of every cell, flat, recomputed only after a change."""
        if self._cache is None:
            mean, var = self.gp.predict()
            self._cache = (mean.ravel(), var.ravel(), self.gp.prob().ravel())
        return self._cache


def explore(truth, camera_grid: OccupancyGrid, planner, gp_tracker: GpTracker | None,
            config: ExplorationConfig, rng: np.random.Generator, keep_grid: bool = False) -> ExplorationResult:
    """Run Algorithm 1 on one scene from its camera grid.

    Args:
        truth: ground-truth map, bool ``(rows, cols)``.
        camera_grid: the grid after the camera views (not modified).
        planner: object from ``core.planners.make_planner``.
        gp_tracker: the GP fitted on ``camera_grid``; None records no GP AUC
            (then a planner that needs variance is an error).
        config: run parameters.
        rng: source of every random choice (touch noise, planner sampling).
        keep_grid: also return the final grid.
    """
    truth = np.asarray(truth, dtype=bool)
    if truth.shape != camera_grid.spec.shape:
        raise ScenexError(f"ground truth shape {truth.shape} does not match grid shape {camera_grid.spec.shape}")
    if planner.needs_variance and gp_tracker is None:
        raise ScenexError(f"planner {planner.name!r} needs the GP's variance but no GP was given")
    grid = camera_grid.copy()
    cols = truth.shape[1]
    touch = config.touch
    pos = np.array(start_cell(truth, config.start), dtype=np.int64)
    marks = config.checkpoints()
    og_auc = np.full(marks.size, np.nan)
    gp_auc = np.full(marks.size, np.nan)
    plan_s = np.zeros(max(marks.size - 1, 0))
    gp_s = np.zeros(max(marks.size - 1, 0))
    next_mark = 0

    def record():
        nonlocal next_mark
        og_auc[next_mark] = auc(grid.prob(), truth)
        if gp_tracker is not None:
            t0 = time.perf_counter()
            _, _, prob = gp_tracker.predict()
            if next_mark > 0:
                gp_s[next_mark - 1] += time.perf_counter() - t0
            gp_auc[next_mark] = auc(gp_map_probability(prob.reshape(truth.shape), grid, config.gp_map), truth)
        next_mark += 1

    record()
    # Eq. 2's log-odds step of each reading, for update_cell
    step = {z: float(log_likelihood_ratio(*touch.likelihoods(z))) for z in (False, True)}
    t = n_plans = n_contacts = 0
    budget = int(config.budget)
    stop = "budget"
    while t < budget:
        unknown = grid.unknown_mask()
        if not unknown.any():
            stop = "explored"
            break
        interval = min(next_mark - 1, plan_s.size - 1)
        variance, extra = None, {}
        if planner.needs_variance:
            t0 = time.perf_counter()
            _, var_flat, prob_flat = gp_tracker.predict()
            variance = var_flat.reshape(truth.shape)
            if getattr(planner, "needs_probability", False):
                extra["probability"] = prob_flat.reshape(truth.shape)
            gp_s[interval] += time.perf_counter() - t0
        blocked = grid.known_mask() & (grid.prob() > config.blocked_above)
        t0 = time.perf_counter()
        path = planner.plan((int(pos[0]), int(pos[1])), unknown, blocked, variance, rng, **extra)
        plan_s[interval] += time.perf_counter() - t0
        n_plans += 1
        path = np.asarray(path, dtype=np.int64).reshape(-1, 2)
        if path.shape[0] == 0:
            stop = "unreachable"
            break
        for r, c in path.tolist():
            contact = touch.read(truth[r, c], rng)
            grid.update_cell(r, c, step[contact])
            t += 1
            if gp_tracker is not None:
                t0 = time.perf_counter()
                gp_tracker.measured(r * cols + c, _cell_prob(grid, r, c))
                gp_s[min(next_mark - 1, gp_s.size - 1)] += time.perf_counter() - t0
            while next_mark < marks.size and marks[next_mark] == t:
                record()
            if contact:
                n_contacts += 1
                break
            pos[:] = (r, c)
            if t >= budget:
                break
    # the map no longer changes: its final quality holds at every later checkpoint
    if next_mark < marks.size:
        record()
    while next_mark < marks.size:
        og_auc[next_mark] = og_auc[next_mark - 1]
        gp_auc[next_mark] = gp_auc[next_mark - 1]
        next_mark += 1
    return ExplorationResult(marks, og_auc, gp_auc, t, n_plans, n_contacts, stop,
                             int(grid.unknown_mask().sum()), plan_s, gp_s, grid if keep_grid else None)


def _cell_prob(grid: OccupancyGrid, r: int, c: int) -> float:
    return float(0.5 * (1.0 + np.tanh(0.5 * grid.logodds[r, c])))
