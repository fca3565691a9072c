"""``scenex sweep``: the closed loop over many seeds and strategies, on local processes or Ray."""

from __future__ import annotations

import sys
from pathlib import Path

from scenex_drake import DIAGRAMS_DIR
from scenex_drake.core.planners import STRATEGIES
from scenex_drake.errors import ScenexError
from scenex_drake.parallel import add_backend_arguments
from scenex_drake.sim.scenario_checks import add_set_argument

HELP = ("Run the closed-loop exploration for every (seed, strategy): the seed sets the scenario's "
        "random_objects.seed; each run builds its own diagram in its own process (or Ray task), "
        "headless, and writes OUT/runs/seed_SSSS_STRATEGY/. As runs finish, OUT/results.json, "
        "OUT/runs.csv, OUT/summary.md, OUT/per_seed.md, OUT/final_auc.png and OUT/auc_vs_measurements.png are "
        "rewritten; a failed run is recorded with its error and the sweep goes on (exit status 1 "
        "at the end); --resume skips finished runs; Ctrl-C keeps what is done.")

DEFAULT_SCENARIO = DIAGRAMS_DIR / "tabletop_random.yaml"


def add_arguments(parser) -> None:
    parser.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                        help="scenario YAML file with a random_objects section (see diagrams/)")
    parser.add_argument("--seeds", default="0-1", help="seeds: A-B, or a comma list of seeds and ranges")
    parser.add_argument("--strategies", default="stc,u3", help="comma list from " + ",".join(STRATEGIES))
    parser.add_argument("--budget", type=int, default=None,
                        help="haptic measurements per run (default: the scenario's)")
    add_set_argument(parser)
    add_backend_arguments(parser, "runs at once (local processes, or the CPUs of a local Ray)")
    parser.add_argument("--record", action="store_true", help="write each run's recording.html (slower)")
    parser.add_argument("--max-sim-time", type=float, default=None,
                        help="simulated seconds allowed per run (default: from the budget)")
    parser.add_argument("--out", default="out/sweep", help="output folder")
    parser.add_argument("--resume", action="store_true",
                        help="keep the runs already finished in --out (same scenario, budget, --set) "
                             "and run the rest (failed runs are run again)")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: rewrite --out's results.json, tables and plots from the runs "
                             "already finished there (same scenario, budget, --set), e.g. after the report "
                             "gained columns or run folders were copied in from other machines")


def _strategies(text: str) -> tuple:
    items = tuple(dict.fromkeys(s.strip().lower() for s in text.split(",") if s.strip()))
    bad = [s for s in items if s not in STRATEGIES]
    if not items or bad:
        raise ScenexError(f"--strategies: {'unknown entry ' + repr(bad[0]) if bad else 'empty'}; "
                          f"expected a comma list from {','.join(STRATEGIES)}")
    return items


def run(args) -> int:
    from scenex_drake.sim.sweep import SweepSpec, parse_seeds, run_sweep

    if args.max_sim_time is not None and not args.max_sim_time > 0:
        raise ScenexError(f"--max-sim-time must be > 0 s, got {args.max_sim_time}")
    spec = SweepSpec(scenario=args.scenario, seeds=parse_seeds(args.seeds), strategies=_strategies(args.strategies),
                     budget=args.budget, overrides=tuple(args.overrides or ()), out=args.out, workers=args.workers,
                     backend=args.backend, ray_address=args.ray_address, record=args.record,
                     resume=args.resume, max_sim_time=args.max_sim_time, report_only=args.report_only)
    n = len(spec.seeds) * len(spec.strategies)
    print(f"scenex sweep: {n} runs ({len(spec.seeds)} seeds x {','.join(spec.strategies)}), "
          f"{spec.workers} worker(s) on {spec.backend} -> {spec.out}", file=sys.stderr)
    res = run_sweep(spec)
    for strategy, s in res["summary"].items():
        og, gp = s["final_og_auc"], s["final_gp_auc"]
        def fmt(d, f=".3f"):
            return "n/a" if d["mean"] is None else f"{d['mean']:{f}} ± {d['std']:{f}}"
        print(f"[sweep] {strategy}: {s['n_ok']} ok, {s['n_failed']} failed; final grid AUC {fmt(og)}, "
              f"GP AUC {fmt(gp)}; wall {fmt(s['wall_time_s'], '.0f')} s per run", file=sys.stderr)
    wall = res["config"]["wall_time_s"]
    print(f"[sweep] {'n/a' if wall is None else f'{wall:.1f}'} s; results in {Path(args.out).resolve()}",
          file=sys.stderr)
    return 1 if any(s["n_failed"] for s in res["summary"].values()) else 0
