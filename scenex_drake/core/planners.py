"""The measurement-path planners behind one interface, their settings and a factory.

``planNextMeasurements`` of Algorithm 1 is :meth:`Planner.plan`:

* ``start``: the arm's current cell (row, col) of the planning grid;
* ``unknown``: bool [rows, cols], the unknown set P_u;
* ``blocked``: bool [rows, cols], cells the finger may not enter (known
  occupied or unreachable); the start cell is treated as free;
* ``variance``: GP predictive variance per cell (needed when
  ``needs_variance``; ignored otherwise, may be None);
* ``rng``: the seeded generator for every random choice.

It returns the measurement path, an (K, 2) int array of (row, col) cells
*excluding* the start, each 4-adjacent to the previous one (the first to the
start), never entering ``blocked``; shape (0, 2) when no unknown cell is
reachable any more. The finger sweeps it cell by cell, each cell is measured,
and after a contact the loop simply calls ``plan`` again from the arm's cell.

A planner with ``needs_probability = True`` (``ig``) also takes the keyword
``probability``: the GP's P(occ) per cell (Eq. 7); without it it falls back
to an estimate of its own, so the positional call above works for every planner.

Strategies: ``stc`` (:class:`~scenex_drake.core.coverage.SpanningTreeCoverage`),
``u1``/``u2``/``u3`` (:class:`~scenex_drake.core.roadmap.RoadmapPlanner`),
``random`` (:class:`RandomWalkPlanner`, the baseline) and ``ig``
(:class:`~scenex_drake.core.infogain.InfoGainPlanner`). :data:`REGISTRY` is the
one list of them (name -> label, plot colour, factory); everything else
(benchmark, reports, CLIs) takes names and labels from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from scenex_drake.core.coverage import MST_METHODS, SpanningTreeCoverage
from scenex_drake.core.gridpaths import EMPTY_PATH, NEIGHBOURS, check_plan_inputs, grid_graph, reachable_from
from scenex_drake.core.infogain import InfoGainPlanner
from scenex_drake.core.roadmap import RoadmapPlanner
from scenex_drake.errors import ScenexError


class Planner(Protocol):
    """What the exploration loop needs from a planner."""

    name: str
    needs_variance: bool

    def plan(self, start: tuple[int, int], unknown: np.ndarray, blocked: np.ndarray,
             variance: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
        ...


@dataclass(frozen=True)
class PlannerConfig:
    """Every planner setting in one place (the paper leaves all values open).

    Attributes:
        strategy: a name of :data:`REGISTRY`: ``"stc"``, ``"u1"``, ``"u2"``,
            ``"u3"``, ``"random"`` or ``"ig"``.
        alpha: U2 weight of the normalised variance against the normalised
            path length (Eq. 9), 0 < alpha < 1; 0.5 weighs them equally.
        delta: U3 discount per measurement (Eq. 10), 0 < delta < 1; 0.9 halves
            a cell's weight about every 6.6 cells.
        n_samples: U1-U3's PRM nodes (``ig``: ``ig_n_samples``), drawn in
            proportion to predictive variance (150: about one node per 33
            cells of a 70x70 grid, ~5.7 cells apart).
        connect_radius: PRM edge radius in cells (10: ~10 neighbours per node
            at the default density).
        random_walk_length: steps of one random-walk path.
        random_unknown_weight: relative weight of an unknown, not yet visited
            neighbour against any other free neighbour in the random walk (>= 1;
            1 is an unbiased walk).
        stc_mst: spanning-tree algorithm for STC, ``"prim"`` or ``"scipy"``.
        ig_length_scale: ``ig``'s SE length scale in cells (GpConfig's default 4).
        ig_noise_var: ``ig``'s GP noise variance (GpConfig's default 0.05).
        ig_min_var: variance at or below which a measured cell does not join the
            GP (ExplorationConfig.gp_min_var's default 0.2).
        ig_sweep_length: longest straight sweep from the start ``ig`` considers, cells
            (25: on tuning seeds 7 and 11 it reached GP AUC 0.97 sooner than 12).
        ig_plan_cost: ``ig``'s fixed cost of one plan, in measurements.
        ig_prior_occ: occupied fraction ``ig`` assumes where the GP knows nothing
            when it calibrates the GP's P(occ) for its survival weights; 0.5
            leaves P(occ) as it is. Default 0.05: with ``ig_given_previous``
            it brings the chance that a sweep stops at its next cell near the
            measured one (0.007 against a true 0.023 where the GP is at its
            prior; 0.5 gives 0.18; see core/infogain.py).
        ig_given_previous: ``ig`` takes each path cell's stopping probability
            from the GP updated for the cell before it found free
            (``occupancy_after_free``), as the path only gets there then; False:
            the GP's marginal P(occ).
        ig_auc_weight: ``ig`` weighs each cell's variance by the share of the
            AUC's pairs it is in (an occupied cell 1 / N_occ, a free one 1 /
            N_free, by its calibrated P(occ); ``auc_weight`` in core/infogain.py);
            False: every cell alike, the plain integrated variance.
        ig_n_samples: ``ig``'s PRM nodes (200; ``n_samples`` is U1-U3's): with
            its paths' finer scoring more candidates paid on the tuning seeds
            (150 -> 200: 8 / 5 % fewer touches to GP AUC 0.95), at about 1.2x
            the plan time.
        ig_node_floor: ``ig`` draws its roadmap nodes in proportion to the variance
            plus this times the mean variance of the reachable cells, so that
            nodes also fall in known space and the roadmap spans it (1; 0: by
            variance alone, as U1-U3; see core/infogain.py).
        ig_route_below: ``ig``'s roadmap edges avoid unknown cells whose chance
            to stop the path is above this (1: none avoided, the default; 0.5
            helped on the synthetic tuning seeds' crossings but doubled the
            touches to 0.95 on the user maps; see core/infogain.py).
    """

    strategy: str = "stc"
    alpha: float = 0.5
    delta: float = 0.9
    n_samples: int = 150
    connect_radius: float = 10.0
    random_walk_length: int = 30
    random_unknown_weight: float = 4.0
    stc_mst: str = "prim"
    ig_length_scale: float = 4.0
    ig_noise_var: float = 0.05
    ig_min_var: float = 0.2
    ig_sweep_length: int = 25
    ig_plan_cost: float = 3.0
    ig_prior_occ: float = 0.05
    ig_given_previous: bool = True
    ig_auc_weight: bool = True
    ig_n_samples: int = 200
    ig_node_floor: float = 1.0
    ig_route_below: float = 1.0

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise ScenexError(f"strategy must be one of {', '.join(STRATEGIES)}, got {self.strategy!r}")

        def number(field, value):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(value):
                raise ScenexError(f"{field} must be a finite number, got {value!r}")

        for f in ("alpha", "delta", "connect_radius", "random_unknown_weight", "ig_length_scale", "ig_noise_var",
                  "ig_min_var", "ig_plan_cost", "ig_prior_occ", "ig_node_floor", "ig_route_below"):
            number(f, getattr(self, f))
        if not 0.0 < self.alpha < 1.0:
            raise ScenexError(f"alpha must lie strictly between 0 and 1 (Eq. 9), got {self.alpha!r}")
        if not 0.0 < self.delta < 1.0:
            raise ScenexError(f"delta must lie strictly between 0 and 1 (Eq. 10), got {self.delta!r}")
        for f in ("n_samples", "random_walk_length", "ig_sweep_length", "ig_n_samples"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ScenexError(f"{f} must be a positive integer, got {v!r}")
        if self.connect_radius < 1.0:
            raise ScenexError(f"connect_radius must be at least 1 cell, got {self.connect_radius!r}")
        if self.random_unknown_weight < 1.0:
            raise ScenexError(f"random_unknown_weight must be >= 1, got {self.random_unknown_weight!r}")
        if self.stc_mst not in MST_METHODS:
            raise ScenexError(f"stc_mst must be one of {', '.join(MST_METHODS)}, got {self.stc_mst!r}")
        for f in ("ig_length_scale", "ig_noise_var"):
            if not getattr(self, f) > 0:
                raise ScenexError(f"{f} must be > 0, got {getattr(self, f)!r}")
        for f in ("ig_min_var", "ig_plan_cost", "ig_node_floor"):
            if not getattr(self, f) >= 0:
                raise ScenexError(f"{f} must be >= 0, got {getattr(self, f)!r}")
        if not 0.0 < self.ig_prior_occ < 1.0:
            raise ScenexError(f"ig_prior_occ must lie strictly between 0 and 1, got {self.ig_prior_occ!r}")
        if not 0.0 < self.ig_route_below <= 1.0:
            raise ScenexError(f"ig_route_below must lie in (0, 1], got {self.ig_route_below!r}")
        for f in ("ig_given_previous", "ig_auc_weight"):
            if not isinstance(getattr(self, f), (bool, np.bool_)):
                raise ScenexError(f"{f} must be true or false, got {getattr(self, f)!r}")


class RandomWalkPlanner:
    """Baseline: a seeded random walk over free cells, biased towards the unknown.

    Each step goes to a 4-neighbour that is inside the grid and not blocked,
    drawn with weight ``unknown_weight`` if it is unknown and not yet visited by
    this walk, else 1. The walk has ``length`` steps (it may revisit cells).

    Args:
        length: number of steps of one path.
        unknown_weight: bias towards unknown unvisited neighbours (>= 1).
    """

    name = "random"
    needs_variance = False

    def __init__(self, length: int = 30, unknown_weight: float = 4.0):
        if int(length) < 1:
            raise ScenexError(f"random_walk_length must be a positive integer, got {length!r}")
        if not unknown_weight >= 1.0:
            raise ScenexError(f"random_unknown_weight must be >= 1, got {unknown_weight!r}")
        self.length, self.unknown_weight = int(length), float(unknown_weight)

    def plan(self, start, unknown, blocked, variance, rng) -> np.ndarray:
        """A random walk of ``length`` steps; shape (0, 2) when no unknown cell is reachable."""
        start, unknown, free, _ = check_plan_inputs(start, unknown, blocked)
        rows, cols = unknown.shape
        reach = reachable_from(grid_graph(free), unknown.shape, start)
        targets = unknown & reach
        targets[start] = False
        if not targets.any():
            return EMPTY_PATH.copy()
        fresh = targets.copy()
        out = np.empty((self.length, 2), dtype=np.int64)
        here = np.array(start, dtype=np.int64)
        u = rng.random(self.length)
        for k in range(self.length):
            nb = here + NEIGHBOURS
            inside = (nb[:, 0] >= 0) & (nb[:, 0] < rows) & (nb[:, 1] >= 0) & (nb[:, 1] < cols)
            nb = nb[inside]
            nb = nb[free[nb[:, 0], nb[:, 1]]]
            if nb.shape[0] == 0:  # a lone free cell: nowhere to go
                return out[:k]
            w = np.where(fresh[nb[:, 0], nb[:, 1]], self.unknown_weight, 1.0)
            cdf = np.cumsum(w)
            here = nb[min(int(np.searchsorted(cdf, u[k] * cdf[-1], side="right")), nb.shape[0] - 1)]
            fresh[here[0], here[1]] = False
            out[k] = here
        return out


@dataclass(frozen=True)
class Strategy:
    """One exploration strategy: its display label, plot colour and planner factory."""

    label: str
    colour: str
    factory: Callable[[PlannerConfig], Planner]


def _roadmap(utility):
    return lambda c: RoadmapPlanner(utility, alpha=c.alpha, delta=c.delta, n_samples=c.n_samples,
                                    connect_radius=c.connect_radius)


#: every strategy, by name (the order fixes each strategy's seed stream in the benchmark: append only)
REGISTRY: dict[str, Strategy] = {
    "stc": Strategy("STC", "tab:blue", lambda c: SpanningTreeCoverage(mst=c.stc_mst)),
    "u1": Strategy("U1 (variance, Eq. 8)", "tab:orange", _roadmap("u1")),
    "u2": Strategy("U2 (variance - distance, Eq. 9)", "tab:green", _roadmap("u2")),
    "u3": Strategy("U3 (discounted variance, Eq. 10)", "tab:red", _roadmap("u3")),
    "random": Strategy("random walk", "tab:gray", lambda c: RandomWalkPlanner(c.random_walk_length,
                                                                             c.random_unknown_weight)),
    "ig": Strategy("IG (information per travel, stops at contact)", "tab:purple",
                   lambda c: InfoGainPlanner(c.ig_length_scale, c.ig_noise_var, c.ig_min_var, c.ig_n_samples,
                                             c.connect_radius, c.ig_sweep_length, c.ig_plan_cost,
                                             c.ig_prior_occ, c.ig_given_previous, c.ig_node_floor,
                                             c.ig_route_below, c.ig_auc_weight)),
}
#: the strategy names, in registry order
STRATEGIES = tuple(REGISTRY)


def strategy_label(name: str) -> str:
    """Display label of a strategy (the name itself for one not registered)."""
    return REGISTRY[name].label if name in REGISTRY else name


def make_planner(config: PlannerConfig) -> Planner:
    """The planner for ``config.strategy`` with the config's settings."""
    if not isinstance(config, PlannerConfig):
        raise ScenexError(f"make_planner expects a PlannerConfig, got {type(config).__name__}")
    return REGISTRY[config.strategy].factory(config)
