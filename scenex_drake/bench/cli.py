"""``scenex benchmark``: the paper's synthetic experiment (Sec. VIII-A)."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from scenex_drake.core.planners import STRATEGIES
from scenex_drake.errors import ScenexError
from scenex_drake.outdir import make_out_dir
from scenex_drake.parallel import add_backend_arguments

HELP = (
    "Run the synthetic benchmark of Sec. VIII-A: scenes of random objects (or your own maps), "
    "three camera views from the left, then haptic exploration with each strategy. Writes "
    "results.json, CSV curves, Fig. 5(a-c) and Fig. 6 plots and a markdown AUC table to --out; "
    "each scene is saved as it finishes, and --resume continues an interrupted run."
)

#: default budget, in measurements per map cell. STC covers the unknown cells
#: about once plus the detours of re-plans after contacts: on the 50 synthetic
#: scenes of seed 0 it needed 3462 measurements on average, 5320 at most
#: (1.09 per cell), so 1.2 per cell lets it finish with a margin.
BUDGET_PER_CELL = 1.2
#: default upper bound of --record-every: the curves resolve touches-to-AUC to this many measurements
RECORD_EVERY_MAX = 20


def add_arguments(parser) -> None:
    parser.add_argument("--maps", metavar="DIR", default=None,
                        help="folder of ground-truth maps (*.png: non-zero = occupied, *.npy: bool arrays, "
                             "any size) used instead of synthetic scenes; one scene per map")
    parser.add_argument("--strategies", default=",".join(STRATEGIES),
                        help="comma list of exploration strategies from " + ",".join(STRATEGIES))
    parser.add_argument("--kernels", default="se,nn",
                        help="comma list of GP kernels compared after the camera (Fig. 6), from se,nn; "
                             "exploration uses se when listed, else the first")
    parser.add_argument("--scenes", type=int, default=50, help="number of synthetic scenes (ignored with --maps)")
    parser.add_argument("--budget", type=int, default=None,
                        help=f"haptic measurements per scene; when not given, {BUDGET_PER_CELL:g} x the number "
                             "of map cells (enough for STC to finish)")
    parser.add_argument("--record-every", type=int, default=None,
                        help="measurements between two AUC checkpoints; when not given, budget/50, "
                             f"at most {RECORD_EVERY_MAX} (fine enough to read the touches to an AUC level)")
    parser.add_argument("--seed", type=int, default=0, help="master seed; same seed, same numbers")
    add_backend_arguments(parser, "parallel worker processes, or CPUs of a local Ray (one scene each at a time)")
    parser.add_argument("--out", default="benchmark_out", help="output folder")
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="BLAS threads per process; the GP's matrices are small, and on shared "
                             "cores extra BLAS threads made the run several times slower")
    parser.add_argument("--resume", action="store_true",
                        help="keep the scenes already finished in --out (same settings) and run the rest")


def _parse_list(text: str, allowed, what: str) -> tuple:
    items = tuple(s.strip().lower() for s in text.split(",") if s.strip())
    if not items:
        raise ScenexError(f"--{what} is empty; expected a comma list from {','.join(allowed)}")
    bad = [s for s in items if s not in allowed]
    if bad:
        raise ScenexError(f"unknown entry {bad[0]!r} in --{what}; expected a comma list from {','.join(allowed)}")
    return tuple(dict.fromkeys(items))


def _job(payload):
    from threadpoolctl import threadpool_limits

    from scenex_drake.bench.runner import run_scene

    config, index, truth, name, blas_threads = payload
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        return run_scene(config, index, truth, name)


def build_config(args):
    """BenchmarkConfig and the list of (index, truth or None, name) jobs from the arguments."""
    from scenex_drake.bench.runner import KERNELS, BenchmarkConfig, with_budget
    from scenex_drake.core.scenes import load_maps

    strategies = _parse_list(args.strategies, STRATEGIES, "strategies")
    kernels = _parse_list(args.kernels, KERNELS, "kernels")
    if args.workers < 1:
        raise ScenexError(f"--workers must be >= 1, got {args.workers}")
    if args.blas_threads < 1:
        raise ScenexError(f"--blas-threads must be >= 1, got {args.blas_threads}")
    if args.budget is not None and args.budget < 0:
        raise ScenexError(f"--budget must be >= 0 measurements, got {args.budget}")
    if args.record_every is not None and args.record_every < 1:
        raise ScenexError(f"--record-every must be >= 1, got {args.record_every}")
    config = BenchmarkConfig(seed=args.seed, strategies=strategies, kernels=kernels,
                             exploration_kernel="se" if "se" in kernels else kernels[0])
    if args.maps is not None:
        maps = load_maps(args.maps)
        jobs = [(i, truth, name) for i, (name, truth) in enumerate(maps)]
        config = replace(config, n_scenes=len(maps), maps_dir=str(Path(args.maps).resolve()))
        n_cells = max(t.size for _, t in maps)
    else:
        if args.scenes < 1:
            raise ScenexError(f"--scenes must be >= 1, got {args.scenes}")
        config = replace(config, n_scenes=args.scenes)
        jobs = [(i, None, "") for i in range(args.scenes)]
        n_cells = config.scene.shape[0] * config.scene.shape[1]
    budget = args.budget if args.budget is not None else int(math.ceil(BUDGET_PER_CELL * n_cells))
    record_every = args.record_every or max(1, min(RECORD_EVERY_MAX, int(math.ceil(budget / 50))))
    return with_budget(config, budget, record_every), jobs


def run(args) -> int:
    from tqdm import tqdm

    from scenex_drake.bench.report import write_all
    from scenex_drake.bench.runner import aggregate, done_scenes, write_scene
    from scenex_drake.parallel import check_backend, run_unordered

    config, jobs = build_config(args)
    check_backend(args.backend, args.workers, args.ray_address)
    out = make_out_dir(args.out)
    digest = config.digest()
    if args.resume:
        done = done_scenes(out, digest)
    else:
        # a fresh run: drop the scene results of any earlier run in this folder
        for stale in (out / "scenes").glob("scene_*.json"):
            stale.unlink()
        done = {}
    done = {i: s for i, s in done.items() if i < len(jobs)}
    todo = [(config, i, truth, name, args.blas_threads) for i, truth, name in jobs if i not in done]
    print(f"scenex benchmark: {len(jobs)} scenes ({len(done)} already done), strategies {','.join(config.strategies)}, "
          f"kernels {','.join(config.kernels)}, budget {config.exploration.budget} measurements, "
          f"{args.workers} worker(s) -> {out}", file=sys.stderr)
    results = dict(done)
    t0 = time.perf_counter()
    with tqdm(total=len(jobs), initial=len(done), unit="scene", desc="benchmark") as bar:
        for r in run_unordered(_job, todo, args.workers if len(todo) > 1 else 1, args.backend, args.ray_address,
                               blas_threads=args.blas_threads):
            write_scene(out, digest, r)
            results[r["index"]] = r
            bar.update(1)
    wall = time.perf_counter() - t0
    scenes = [results[i] for i in sorted(results)]
    res = aggregate(config, scenes, wall_s=wall)
    res["config"]["run"] = {"workers": args.workers, "backend": args.backend, "ray_address": args.ray_address,
                            "blas_threads": args.blas_threads, "out": str(out.resolve()), "resume": bool(args.resume),
                            "scenes_resumed": len(done)}
    paths = write_all(out, res, scenes)
    cam = res["camera_only"]
    print(f"after the camera: OG AUC {cam['og_auc']['mean']:.4f} (paper 0.7697), "
          f"GP AUC {cam['gp_auc'].get('mean', float('nan')):.4f} (paper 0.9058); "
          + ", ".join(f"{k.upper()} {v['auc']:.4f}" for k, v in res["kernels"].items()), file=sys.stderr)
    print(f"wrote {len(paths)} files to {out} in {wall:.1f} s", file=sys.stderr)
    return 0
