#!/usr/bin/env python
"""How long the hand's turns in place take: the whole arm against the wrist-led IK.

Plans turns in place with ``FingertipIk.plan_move`` (a turn, then the 3 cm
sweep into the neighbour the new heading faces) from a grid of table points
and headings, and times each turn phase as the closed loop does
(``core.motion.cruise_timing`` at the controller's transit share of the joint
limits and its acceleration limits). The same turns are planned twice in this
process: with the yaw shared between the joints at its fastest
(``whole_arm_turns``, the default, ``core.motion.fastest_yaw_step``) and with
every waypoint kept near the last one (the named alternative: least squares,
which leaves most of the turn to joint 7). Prints one row per kind of turn
(quarter turns, half turns, the long way round: the wrist's range forced it)
with medians (and the wall time of planning the move, the price of the linear programs),
and the total and ratio.

Example:
    python scripts/bench_turns.py --points 6
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
from tqdm import tqdm

#: table points (x, y in m, world) the turns start from; the arm's base is at the origin
POINTS = [(0.55, 0.0), (0.65, 0.2), (0.6, -0.25), (0.5, 0.3), (0.7, 0.0), (0.5, -0.35), (0.62, 0.1),
          (0.58, -0.12)]
#: the controller's share of the joint limits and tip speed for the phases before a sweep
TRANSIT_FRACTION, TRANSIT_TIP_SPEED = 0.9, 0.3


def _turns(ik, q0, z: float, points, whole_arm: bool) -> list[tuple[str, float, float]]:
    from scenex_drake.core.motion import cruise_timing

    ik.whole_arm_turns = whole_arm
    out = []
    for x, y in points:
        for yaw in (0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi):
            start = ik.solve([x, y, z], yaw, q0)
            if not start.ok:
                continue
            for turn in (0.5 * math.pi, -0.5 * math.pi, math.pi):
                y1 = yaw + turn
                t0 = time.perf_counter()
                ok, phases, _ = ik.plan_move(start.q, [x + 0.03 * math.cos(y1), y + 0.03 * math.sin(y1), z], y1)
                wall = time.perf_counter() - t0
                if not ok or len(phases) != 2:
                    out.append(("no plan", math.nan, wall))
                    continue
                qs, tips = phases[0]
                T = cruise_timing(qs, ik.v_max, ik.a_limits, TRANSIT_FRACTION, tips, TRANSIT_TIP_SPEED)[0]
                wrist = abs(qs[-1, -1] - qs[0, -1])
                kind = ("half turn" if abs(turn) > 3.0 else "quarter turn") if wrist < 3.0 else "long way round"
                out.append((kind, T, wall))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--points", type=int, default=len(POINTS),
                    help=f"how many of the {len(POINTS)} table points to start from (default all)")
    args = ap.parse_args(argv)
    if not 1 <= args.points <= len(POINTS):
        ap.error(f"--points must be in 1..{len(POINTS)}, got {args.points}")

    from scenex_drake.sim.params import fingertip_ik
    from scenex_drake.sim.scenario import Scenario
    from scenex_drake.sim.station import make_arm_plant

    sc = Scenario()
    ik = fingertip_ik(make_arm_plant(sc), sc)
    z = sc.table.height + sc.exploration.fingertip_height
    q0 = np.asarray(sc.robot.iiwa_q0, dtype=float)
    runs = {}
    for name, whole in tqdm([("whole arm", True), ("wrist-led (least squares)", False)], desc="plans"):
        runs[name] = _turns(ik, q0, z, POINTS[: args.points], whole)
    kinds = ["quarter turn", "half turn", "long way round", "no plan"]
    print("| turns | kind | n | median s | min–max s | planning, median ms |")
    print("|---|---|---:|---:|---|---:|")
    for name, rows in runs.items():
        for kind in kinds:
            ts = np.array([t for k, t, _ in rows if k == kind])
            ms = 1e3 * np.median([w for k, _, w in rows if k == kind]) if ts.size else 0.0
            if ts.size == 0:
                continue
            if kind == "no plan":
                print(f"| {name} | {kind} | {ts.size} | | | {ms:.0f} |")
            else:
                spread = f"{ts.min():.3f}–{ts.max():.3f}"
                print(f"| {name} | {kind} | {ts.size} | {np.median(ts):.3f} | {spread} | {ms:.0f} |")
    fast, slow = (runs[n] for n in runs)
    both = [(a[1], b[1]) for a, b in zip(fast, slow) if math.isfinite(a[1]) and math.isfinite(b[1])]
    tf, ts = sum(a for a, _ in both), sum(b for _, b in both)
    print(f"\n{len(both)} turns planned both ways: whole arm {tf:.1f} s, wrist-led {ts:.1f} s, "
          f"ratio {ts / tf:.3f}x ({100 * (1 - tf / ts):.1f} % less)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
