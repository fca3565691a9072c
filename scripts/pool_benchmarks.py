"""Pool several `scenex benchmark` output folders into one strategy comparison.

One 20-scene seed swings the touches a strategy needs to reach an AUC level
by tens of per cent; this pools the scenes of many folders (one benchmark
per seed, same --budget and --record-every) and prints, for each strategy
against the reference: the pooled mean curve's touches to each GP-map AUC
threshold (interpolated), per cent fewer than the reference, the spread of
that figure over folders (mean +- standard error), the paired per-scene
difference of the AUC averaged over the run, the scenes it is ahead on, and
its largest lag behind the reference at any checkpoint in standard errors
(scenex_drake/bench/pool.py).

Example:
    for s in 3 4 5; do scenex benchmark --seed $s --scenes 20 --strategies ig,u3 \\
        --kernels se --budget 800 --record-every 10 --out out/s$s; done
    python scripts/pool_benchmarks.py out/s3 out/s4 out/s5 --strategies ig --reference u3 --out out/pooled.md \\
        --plot out/pooled.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", help="`scenex benchmark` output folders (each with scenes/)")
    parser.add_argument("--strategies", default="ig", help="comma list of strategies to compare (default: ig)")
    parser.add_argument("--reference", default="u3", help="the strategy compared against (default: u3)")
    parser.add_argument("--thresholds", default="0.90,0.95,0.97", help="comma list of AUC levels")
    parser.add_argument("--map", choices=("gp", "og"), default="gp", help="score the GP map or the OG map")
    parser.add_argument("--out", type=Path, help="also write the report as markdown here (and .json beside it)")
    parser.add_argument("--plot", type=Path, help="also draw the pooled mean curves (PNG) here")
    args = parser.parse_args(argv)

    from scenex_drake.bench.pool import compare, load_scene_curves, markdown, plot
    from scenex_drake.errors import ScenexError

    try:
        strategies = [s for s in args.strategies.split(",") if s]
        thresholds = [float(t) for t in args.thresholds.split(",") if t]
    except ValueError:
        print(f"error: --thresholds must be a comma list of numbers, got {args.thresholds!r}", file=sys.stderr)
        return 2
    try:
        pc = load_scene_curves(args.folders, [args.reference, *strategies], key=f"{args.map}_auc")
        results = {s: compare(pc, s, args.reference, thresholds) for s in strategies}
    except ScenexError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    text = markdown(pc, results, args.reference)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        args.out.with_suffix(".json").write_text(json.dumps({"folders": list(pc.folders), "reference": args.reference,
                                                             "map": args.map, "results": results}, indent=1))
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot(pc, args.plot, "GP-map AUC" if args.map == "gp" else "OG-map AUC")
    return 0


if __name__ == "__main__":
    sys.exit(main())
