"""Measure how often a contact is charged to a cell whose centre no object covers (``touch.p_misplaced``).

Reads finished runs (each folder's ``grids.npz`` and ``measurements.jsonl``,
as ``scenex simulate`` or ``scenex sweep`` write them) and prints:

* the contacts, by what vision had said of their cell (unknown, occupied,
  empty), with how many of those cells are occupied by their centre (the truth
  the grid AUC is scored against) and by cover (any object reaching into them).
  The share of contacts on cells whose centre is free is the misplaced-charge
  probability of ``core.haptic.charged_contact_logodds``;
* how well vision's own probabilities hold on the cells touch never measured:
  per bin of P(occ) after vision, the share that is occupied.

Runs made with ``p_misplaced`` or without give the same contacts (only the
map's numbers differ), so either can calibrate it. Example:

    python scripts/calibrate_contact_charge.py diagrams/tabletop_random.yaml out/sweep/runs/*_stc
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

BINS = (0.0, 0.01, 0.1, 0.3, 0.5, 0.7, 0.85, 0.95, 0.99, 1.0 + 1e-9)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", help="the scenario YAML the runs were made with")
    parser.add_argument("runs", nargs="+", help="run folders holding grids.npz and measurements.jsonl")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="scenario override the runs were made with (repeatable)")
    args = parser.parse_args(argv)

    from scenex_drake.core.grid import expit
    from scenex_drake.errors import ScenexError
    from scenex_drake.sim.vision import finished_runs

    classes = {}           # what vision said -> [contacts, centre occupied, covered]
    p_vision, occupied = [], []
    try:
        runs = list(finished_runs(args.scenario, args.runs, args.set, ("grids.npz", "measurements.jsonl")))
    except ScenexError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for folder, d, centre, cover in runs:
        log = folder / "measurements.jsonl"
        lo, known = d["vision_coarse_logodds"], d["vision_coarse_known"]
        measured = np.zeros(known.shape, bool)
        for line in log.read_text().splitlines():
            m = json.loads(line)
            r, c = m["cell"]
            measured[r, c] = True
            if not m["contact"]:
                continue
            said = "unknown" if not known[r, c] else ("occupied" if lo[r, c] > 0 else "empty")
            row = classes.setdefault(said, [0, 0, 0])
            row[0] += 1
            row[1] += int(centre[r, c])
            row[2] += int(cover[r, c])
        keep = known & ~measured
        p_vision.append(expit(lo[keep]))
        occupied.append(centre[keep])
    if not runs:
        print("error: no finished run among the folders given", file=sys.stderr)
        return 2

    total = np.sum([v for v in classes.values()], axis=0) if classes else np.zeros(3, int)
    print(f"{len(runs)} runs, {int(total[0])} contacts")
    print(f"{'vision said':<12} {'contacts':>9} {'centre occ.':>12} {'covered':>8}")
    for said in ("unknown", "occupied", "empty"):
        n, occ, cov = classes.get(said, (0, 0, 0))
        print(f"{said:<12} {n:9d} {occ:12d} {cov:8d}")
    if total[0]:
        misplaced = 1.0 - total[1] / total[0]
        print(f"contacts on cells whose centre is free: {int(total[0] - total[1])} of {int(total[0])} "
              f"= {misplaced:.3f} (touch.p_misplaced)")
    p, occ = np.concatenate(p_vision), np.concatenate(occupied)
    print("\nvision's P(occ) on cells touch never measured: share occupied (by centre)")
    for lo_b, hi_b in zip(BINS[:-1], BINS[1:]):
        sel = (p >= lo_b) & (p < hi_b)
        if sel.any():
            print(f"  [{lo_b:.2f}, {min(hi_b, 1.0):.2f}): {int(sel.sum()):5d} cells, {occ[sel].mean():.3f} occupied")
    return 0


if __name__ == "__main__":
    sys.exit(main())
