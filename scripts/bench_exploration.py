#!/usr/bin/env python
"""Does the per-measurement cost of predict + plan stay flat during an exploration run?

Runs Algorithm 1 (``core.exploration.explore``) on synthetic scenes with each
strategy and the benchmark's settings, and splits the run into checkpoint
intervals. For every interval it takes the time spent on the GP (incremental
``add_measurement`` updates and predictions) plus planning, divided by the
measurements made in it. It prints, per strategy, the median of that cost over
the first and over the last quarter of the intervals and their ratio (flat
cost: ratio ~1).

As the named alternative it times, at the end of each run and in the same
process, a refit of the GP from scratch on the run's final training set (what
a loop without incremental updates would pay after every measurement) against
the median incremental update.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from scenex_drake.bench.runner import BenchmarkConfig, with_budget
from scenex_drake.core.exploration import GpTracker, explore
from scenex_drake.core.gp import GpConfig, GridGP, targets_from_probabilities
from scenex_drake.core.planners import STRATEGIES, PlannerConfig, make_planner
from scenex_drake.core.scenes import make_scene


def _tracker(shape, config: BenchmarkConfig, grid, rng) -> GpTracker:
    """The benchmark's GP (squared-exponential kernel) tracking ``grid``."""
    gp_config = GpConfig(**{**config.gp, "kernel": "se"})
    return GpTracker(GridGP(shape, gp_config), grid, rng, lambda p: targets_from_probabilities(p, gp_config),
                     config.exploration.gp_min_var)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=2, help="synthetic scenes per strategy")
    parser.add_argument("--strategies", default=",".join(STRATEGIES), help="comma list from " + ",".join(STRATEGIES))
    parser.add_argument("--budget", type=int, default=5880, help="measurements per run (benchmark default)")
    parser.add_argument("--intervals", type=int, default=20, help="checkpoint intervals per run")
    parser.add_argument("--seed", type=int, default=0, help="master seed")
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (the benchmark's default is 1)")
    args = parser.parse_args(argv)
    with threadpool_limits(limits=args.threads, user_api="blas"):
        return _run(args)


def _run(args) -> int:
    config = BenchmarkConfig(seed=args.seed)
    config = with_budget(config, args.budget, max(1, args.budget // args.intervals))
    print(f"budget {args.budget}, record every {config.exploration.record_every} measurements, "
          f"GP {config.gp}, {args.scenes} scene(s)")
    print(f"{'strategy':8s} {'first quarter ms/meas':>22s} {'last quarter ms/meas':>21s} {'last/first':>10s} "
          f"{'made':>6s} {'incr. update ms':>16s} {'refit ms':>9s} {'refit/incr':>10s}")
    for strategy in args.strategies.split(","):
        first, last, made_total, incr, refit = [], [], 0, [], []
        for i in range(args.scenes):
            scene = make_scene(np.random.SeedSequence([args.seed, i, 0]), config.scene)
            tracker = _tracker(scene.truth.shape, config, scene.camera_grid, np.random.default_rng([args.seed, i, 1]))
            planner = make_planner(PlannerConfig(**{**config.planner, "strategy": strategy}))
            res = explore(scene.truth, scene.camera_grid, planner, tracker, config.exploration,
                          np.random.default_rng([args.seed, i, 2]))
            marks = res.measurements
            made = np.diff(np.minimum(marks, res.n_measurements))
            ok = made > 0
            per = (res.plan_s + res.gp_s)[ok] / made[ok] * 1e3
            q = max(1, per.size // 4)
            first += per[:q].tolist()
            last += per[-q:].tolist()
            made_total += res.n_measurements
            # incremental update vs refit on the final training set, same process
            gp = tracker.gp
            probe = copy.deepcopy(gp)
            cand = np.setdiff1d(np.arange(gp.size), gp.train_idx)[:20]
            for c in cand:
                t0 = time.perf_counter()
                probe.add_measurement(int(c), 1.0)
                incr.append(time.perf_counter() - t0)
            fresh = GridGP(gp.shape, gp.config)
            for _ in range(3):
                t0 = time.perf_counter()
                fresh.fit(gp.train_idx, gp.train_y)
                fresh.predict()
                refit.append(time.perf_counter() - t0)
        f, l_ = statistics.median(first), statistics.median(last)
        mi, mr = statistics.median(incr) * 1e3, statistics.median(refit) * 1e3
        print(f"{strategy:8s} {f:22.3f} {l_:21.3f} {l_ / f:10.2f} {made_total // args.scenes:6d} "
              f"{mi:16.3f} {mr:9.1f} {mr / mi:10.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
