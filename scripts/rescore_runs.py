"""Score finished runs' planning grids again against the cell-centre and the cover truth.

For run folders written before ``metrics.json`` had ``og_auc_cover`` (or to
compare the two truths): reads each folder's ``grids.npz`` (the planning grid
after vision and at the end) and prints the grid AUC against the true
footprints by cell centre (``final.og_auc``) and by cover (a cell is occupied
when any object reaches into it; ``sim.vision.object_cover``). A sweep folder
(``runs/seed_SSSS_STRATEGY``) gets its seed from the folder name.

Example:
    python scripts/rescore_runs.py diagrams/tabletop_random.yaml out/sweep/runs/*
    python scripts/rescore_runs.py diagrams/tabletop_paper_demo.yaml out/simulate
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", help="the scenario YAML the runs were made with")
    parser.add_argument("runs", nargs="+", help="run folders holding grids.npz")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="scenario override the runs were made with (repeatable)")
    args = parser.parse_args(argv)

    from scenex_drake.core.grid import expit
    from scenex_drake.core.metrics import auc
    from scenex_drake.errors import ScenexError
    from scenex_drake.sim.vision import finished_runs

    print(f"{'run':<28} {'vision':>8} {'final':>8} {'gain':>7} | {'vision':>8} {'final':>8} {'gain':>7}")
    print(f"{'':<28} {'centre truth':^25} | {'cover truth':^25}")
    try:
        runs = list(finished_runs(args.scenario, args.runs, args.set))
    except ScenexError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for folder, d, centre, cover in runs:
        row = []
        for truth in (centre, cover):
            v, f = (auc(expit(d[f"{k}_coarse_logodds"]).ravel(), truth.ravel()) for k in ("vision", "final"))
            row += [v, f, f - v]
        print(f"{folder.name:<28} {row[0]:8.3f} {row[1]:8.3f} {row[2]:+7.3f} | "
              f"{row[3]:8.3f} {row[4]:8.3f} {row[5]:+7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
