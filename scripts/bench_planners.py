#!/usr/bin/env python
"""Median planning times of the exploration planners on 70x70 maps.

Two maps: ``full`` (every cell unknown, nothing blocked) and ``camera`` (the
synthetic protocol's scene after its three camera views: unknown = never seen,
blocked = seen occupied). The predictive variance for U1-U3 is a stand-in for
the GP's (this script does not depend on the GP): 1 - exp(-(d / 3)^2), d the
distance in cells to the nearest known cell, which like a GP variance is ~0 on
known cells and saturates a few length scales away from them.

STC is timed with Prim's algorithm (heap, the paper's choice) against scipy's
``minimum_spanning_tree`` in the same process, both for the whole plan and for
the spanning forest alone.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
from scipy.ndimage import distance_transform_edt

from scenex_drake.core.coverage import SpanningTreeCoverage, block_graph, prim_spanning_forest, scipy_spanning_forest
from scenex_drake.core.planners import PlannerConfig, make_planner
from scenex_drake.core.scenes import SceneConfig, make_scene


def median_s(fn, repeats):
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def maps(size, seed):
    full_u = np.ones((size, size), bool)
    scene = make_scene(seed, SceneConfig(shape=(size, size)))
    known = scene.camera_grid.known_mask()
    blocked = known & (scene.camera_grid.prob() > 0.5)
    out = {"full": (full_u, np.zeros_like(full_u)), "camera": (~known & ~blocked, blocked)}
    return out


def proxy_variance(unknown):
    if unknown.all():
        return np.ones(unknown.shape)
    d = distance_transform_edt(unknown)
    return 1.0 - np.exp(-(d / 3.0) ** 2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=70, help="grid side in cells (default 70, the paper's)")
    ap.add_argument("--repeats", type=int, default=30, help="timed runs per case; the median is printed (default 30)")
    ap.add_argument("--n-samples", default="100,150,200",
                    help="comma-separated PRM sizes for U1-U3 and ig (default 100,150,200)")
    ap.add_argument("--seed", type=int, default=0, help="scene and sampling seed (default 0)")
    ap.add_argument("--json", action="store_true", help="print one JSON object per case instead of text")
    args = ap.parse_args(argv)
    n_samples = [int(x) for x in args.n_samples.split(",") if x]
    rows = []

    def report(case, map_name, seconds, **extra):
        rows.append({"case": case, "map": map_name, "median_ms": 1e3 * seconds, **extra})
        if not args.json:
            more = "  ".join(f"{k}={v}" for k, v in extra.items())
            print(f"{case:<22} {map_name:<7} {1e3 * seconds:8.2f} ms  {more}", flush=True)

    def ratio(case, map_name, value):
        rows.append({"case": case, "map": map_name, "ratio": value})
        if not args.json:
            print(f"{case:<22} {map_name:<7} ratio {value:.2f}", flush=True)

    start = (args.size // 2, 0)  # the arm on the left edge, by the camera
    for map_name, (unknown, blocked) in maps(args.size, args.seed).items():
        blocked = blocked.copy()
        blocked[start] = False
        var = proxy_variance(unknown)
        if not args.json:
            print(f"-- map {map_name}: {unknown.sum()} unknown, {blocked.sum()} blocked cells", flush=True)
        times = {}
        for mst in ("prim", "scipy"):
            stc = SpanningTreeCoverage(mst)
            path = stc.plan(start, unknown, blocked)
            times[mst] = median_s(lambda: stc.plan(start, unknown, blocked), args.repeats)
            report(f"stc[{mst}] plan", map_name, times[mst], path_len=len(path))
        ratio("stc plan prim/scipy", map_name, times["prim"] / times["scipy"])
        targets = unknown & ~blocked
        vertex, h_ok, v_ok = block_graph(targets, ~blocked)
        root = (start[0] // 2, start[1] // 2)
        tp = median_s(lambda: prim_spanning_forest(vertex, h_ok, v_ok, root), args.repeats)
        ts = median_s(lambda: scipy_spanning_forest(vertex, h_ok, v_ok, root), args.repeats)
        report("forest prim", map_name, tp, blocks=int(vertex.sum()))
        report("forest scipy", map_name, ts)
        ratio("forest prim/scipy", map_name, tp / ts)
        for strategy in ("u1", "u2", "u3", "ig"):
            for n in n_samples:
                # ig has its own roadmap size (ig_n_samples); vary that one for it
                size = {"ig_n_samples": n} if strategy == "ig" else {"n_samples": n}
                planner = make_planner(PlannerConfig(strategy=strategy, **size))
                seeds = iter(range(10 ** 9))
                path = planner.plan(start, unknown, blocked, var, np.random.default_rng(args.seed))
                n_edges = len(planner.last_roadmap.edges)
                t = median_s(lambda: planner.plan(start, unknown, blocked, var,
                                                  np.random.default_rng(next(seeds))), args.repeats)
                report(f"{strategy} plan n={n}", map_name, t, path_len=len(path), edges=n_edges)
        rw = make_planner(PlannerConfig(strategy="random"))
        t = median_s(lambda: rw.plan(start, unknown, blocked, None, np.random.default_rng(1)), args.repeats)
        report("random plan", map_name, t, path_len=rw.length)
    if args.json:
        for r in rows:
            print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
