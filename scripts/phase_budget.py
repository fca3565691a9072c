"""Where a run's simulated time went, phase by phase of the arm's moves.

Reads the ``debug.log`` of ``scenex simulate --debug scenex_drake.motion``
(one ``phase`` line per timed phase of every planned move:
``planning.trajectory.phase_record``) and prints a Markdown table of the
phases by kind, with their count, their seconds and each kind's share of the
planned time, next to the run's simulated time when its ``metrics.json`` is
beside the log:

* ``sweep``: the move's last phase, the horizontal sweep into the target (the
  measurement, minimum jerk at the sweep speed) or a back-off;
* ``descent``: a last phase that goes down more than 5 cm (a move from above
  puts the finger down at the sweep's timing);
* ``turn``: the hand turning in place (joint 7 over 0.05 rad, the tip still);
* ``touch-up``: a phase that neither moves the tip nor turns the hand
  (a yaw correction under 3 degrees before a straight sweep);
* ``rise``: up or down over 5 cm with the tip over one place;
* ``across``: the tip moving sideways outside a sweep (a hop's crossing, a
  slide away from a contact).

A move cut short by a contact still counts in full here: the sum can exceed
the simulated time the moves used.

Example:
    scenex simulate --no-record --debug scenex_drake.motion --out out/trace
    python scripts/phase_budget.py out/trace/debug.log
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

KINDS = ("turn", "sweep", "descent", "rise", "across", "touch-up")
PHASE = re.compile(r"phase t=(?P<t>\S+) T=(?P<T>\S+) timing=(?P<timing>\S+) sweep=(?P<sweep>[01]) "
                   r"xy=(?P<xy>\S+) z=(?P<z>\S+) q7=(?P<q7>\S+) dq=(?P<dq>\S+)")


def phase_kind(sweep: bool, xy: float, z: float, q7: float) -> str:
    """The kind of one phase (see the module docstring)."""
    if sweep:
        return "descent" if z > 0.05 else "sweep"
    if z > 0.05 and xy < 0.01:
        return "rise"
    if xy > 0.01:
        return "across"
    return "turn" if q7 > 0.05 else "touch-up"


def read_phases(path: Path) -> list[dict]:
    """The phase records of a debug log; ValueError when it holds none."""
    rows = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        m = PHASE.search(line)
        if m:
            g = {k: (v if k == "timing" else float(v)) for k, v in m.groupdict().items()}
            g["kind"] = phase_kind(bool(g["sweep"]), g["xy"], g["z"], g["q7"])
            rows.append(g)
    if not rows:
        raise ValueError("no 'phase' lines: run scenex simulate with --debug scenex_drake.motion")
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("logs", nargs="+", help="debug.log files of scenex simulate --debug scenex_drake.motion")
    args = parser.parse_args(argv)
    print("| run | planned s | simulated s | " + " | ".join(f"{k}: n, s (share)" for k in KINDS) + " |")
    print("|---|---:|---:|" + "---|" * len(KINDS))
    for name in args.logs:
        path = Path(name)
        try:
            rows = read_phases(path)
        except (OSError, ValueError) as exc:
            print(f"phase_budget: error: {path}: {exc}", file=sys.stderr)
            return 2
        total = sum(r["T"] for r in rows)
        metrics = path.parent / "metrics.json"
        try:
            sim = f"{float(json.loads(metrics.read_text())['sim_time_s']):.1f}"
        except (OSError, ValueError, KeyError, TypeError):
            sim = "–"
        cols = []
        for kind in KINDS:
            ts = [r["T"] for r in rows if r["kind"] == kind]
            cols.append(f"{len(ts)}, {sum(ts):.1f} ({100 * sum(ts) / total:.0f} %)")
        print(f"| {path} | {total:.1f} | {sim} | " + " | ".join(cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
