#!/usr/bin/env python
"""Acceptance of vision on many tables: seeds of tabletop_random.yaml (vision only, budget 0).

For each seed the station is built, vision runs in the Simulator (the
FixationSequencer drives the head; attention picks the fixations when the
scenario gives none), and the planning grid after vision is scored against the
true object footprints, as ``scenex simulate --budget 0`` scores it
(``vision_og_auc``, ``vision_known_fraction``). ``--forced`` runs the views
by forced updates with the head set in place instead (about 3x faster). Prints one
Markdown row per seed and the summary; writes ``results.json``, ``table.md``
and a picture of every planning grid to ``--out``.

Acceptance (issue 11): no crash; AUC mean >= 0.88, min >= 0.80; known
fraction mean >= 0.6.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scenex_drake.errors import ScenexError  # noqa: E402


def score(run, scenario) -> dict:
    """Planning-grid AUC and known fraction of a VisionRun, plus what vision did."""
    import numpy as np

    from scenex_drake.core.metrics import auc
    from scenex_drake.sim.vision import object_footprints

    spec = scenario.grid.coarse_spec()
    truth = np.zeros(spec.shape, bool)
    for m in object_footprints(scenario, spec, run.station.object_configs).values():
        truth |= m
    prob = run.coarse.prob()
    a = float(auc(prob.ravel(), truth.ravel())) if truth.any() and not truth.all() else float("nan")
    objs = run.station.object_configs
    return {"auc": a, "known_fraction": float(run.coarse.observed.mean()),
            "fixations": len(run.fixations), "objects_found": run.objects_found,
            "visible_objects": sum(o.visible for o in objs), "objects": len(objs),
            "max_height": max((o.height() for o in objs), default=0.0)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", type=Path, default=None,
                        help="scenario YAML with random_objects (default: diagrams/tabletop_random.yaml)")
    parser.add_argument("--seeds", type=str, default="0-19", help="seed range 'a-b' or list 'a,b,c' (default 0-19)")
    parser.add_argument("--out", type=Path, default=Path("out/bench_vision_scenes"), help="output folder")
    parser.add_argument("--forced", action="store_true",
                        help="set the head in place and force the updates (no simulated time; faster)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        import numpy as np
        from tqdm import tqdm

        from scenex_drake import DIAGRAMS_DIR
        from scenex_drake.plots import save_grid_png
        from scenex_drake.sim.scenario import load_scenario
        from scenex_drake.sim.vision import run_vision
        from scenex_drake.sim.vision_sim import simulate_vision

        if "-" in args.seeds:
            a, b = (int(v) for v in args.seeds.split("-"))
            seeds = list(range(a, b + 1))
        else:
            seeds = [int(v) for v in args.seeds.split(",")]
        path = args.scenario or DIAGRAMS_DIR / "tabletop_random.yaml"
        base = load_scenario(Path(path))
        if base.random_objects is None:
            raise ScenexError(f"--scenario {path}: needs a random_objects section")
        args.out.mkdir(parents=True, exist_ok=True)
    except (ScenexError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rows = []
    for seed in tqdm(seeds, desc="seeds", disable=args.no_progress):
        scenario = load_scenario(Path(path))
        scenario.random_objects.seed = seed
        t0 = time.perf_counter()
        try:
            run = run_vision(scenario, progress=False) if args.forced else simulate_vision(scenario, progress=False)
        except ScenexError as e:  # recorded and reported: one seed must not hide the others
            print(f"seed {seed}: error: {e}", file=sys.stderr)
            rows.append({"seed": seed, "error": str(e)})
            continue
        r = {"seed": seed, **score(run, scenario), "sim_s": run.sim_time, "wall_s": time.perf_counter() - t0}
        rows.append(r)
        save_grid_png(args.out / f"seed{seed:02d}_grid.png", run.coarse.prob(), run.coarse.observed,
                      title=f"seed {seed}: planning grid after vision (AUC {r['auc']:.3f})")
    ok_rows = [r for r in rows if "error" not in r]
    aucs = np.array([r["auc"] for r in ok_rows] or [np.nan])
    known = np.array([r["known_fraction"] for r in ok_rows] or [np.nan])
    lines = ["| seed | objects (visible) | fixations | objects found | planning-grid AUC | known fraction "
             "| vision simulated (s) |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['seed']} | failed: {r['error'][:90]} | | | | | |" if "error" in r else
              f"| {r['seed']} | {r['objects']} ({r['visible_objects']}) | {r['fixations']} | {r['objects_found']} "
              f"| {r['auc']:.3f} | {r['known_fraction']:.3f} | {r['sim_s']:.2f} |" for r in rows]
    lines.append(f"| **mean** | | | | **{np.nanmean(aucs):.3f}** (min {np.nanmin(aucs):.3f}) "
                 f"| **{known.mean():.3f}** (min {known.min():.3f}) | |")
    table = "\n".join(lines)
    print(table)
    ok = len(ok_rows) == len(rows) and np.nanmean(aucs) >= 0.88 and np.nanmin(aucs) >= 0.80 and known.mean() >= 0.6
    print(f"acceptance (no failure, AUC mean >= 0.88, min >= 0.80, known mean >= 0.6): {'PASS' if ok else 'FAIL'} "
          f"({len(rows) - len(ok_rows)} of {len(rows)} seeds failed)")
    (args.out / "table.md").write_text(table + "\n")
    (args.out / "results.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
