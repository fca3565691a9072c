"""How fast could the finger have measured these cells? A kinematic lower bound.

Reads the measured cells of one or more runs (``metrics.json`` of ``scenex
simulate``, or the run folders of ``scenex sweep``) and prints, next to the
simulated seconds per measurement the run took, the least it could have taken
under the paper's rule that the pads face the direction of motion (Sec. VIII-B):
every change of direction turns the hand, at most at joint 7's velocity and
acceleration limits (read from ``models/iiwa14.sdf``: the wrist turns the
finger-down hand), a sweep takes a cell at the tip speed with no speeding up,
a hop to a cell that is not a neighbour crosses at twice that speed, and
nothing else costs time: no settling, no contact, no re-look
(``core.motion.touch_time_bound``). ``--yaw-rate-deg`` asks what a faster
turn would give (e.g. 220: joint 1's 85 deg/s added to joint 7's, were the
whole arm to help).

Example:
    python scripts/bound_touch_time.py docs/demo/stc_metrics.json docs/demo/u3_metrics.json

Prints a Markdown row per run: the simulated seconds per measurement it took, the
bound (touch alone, and with the time the run took before its first
measurement: vision and the first move), and per kind of move (straight on,
turning, hopping) how many there were and the seconds they took against their
bound. Seconds after a contact (the stop, the back-off, the re-plan) count in
the interval they fall in.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np


def joint7_limits() -> tuple[float, float]:
    """(velocity rad/s, acceleration rad/s^2) of iiwa_joint_7 in the project's model."""
    from pydrake.multibody.plant import MultibodyPlant

    from scenex_drake.sim import models as M

    plant = MultibodyPlant(0.0)
    M.make_parser(plant).AddModels(url=M.IIWA_URL)
    plant.Finalize()
    joint = plant.GetJointByName("iiwa_joint_7")
    return float(joint.velocity_upper_limits()[0]), float(joint.acceleration_upper_limits()[0])


def metrics_files(paths) -> list[Path]:
    out = []
    for p in map(Path, paths):
        found = [p] if p.is_file() else sorted(p.rglob("metrics.json"))
        if not found:
            raise FileNotFoundError(f"{p}: no metrics.json there")
        out += found
    return out


def interval_kinds(cells: np.ndarray) -> np.ndarray:
    """'straight', 'turn' or 'hop' for each interval between consecutive measured cells."""
    steps = np.diff(cells, axis=0)
    out = []
    for k, step in enumerate(steps):
        if np.abs(step).sum() != 1:
            out.append("hop")
        elif k > 0 and np.abs(steps[k - 1]).sum() == 1 and not np.array_equal(step, steps[k - 1]):
            out.append("turn")
        else:
            out.append("straight")  # the first sweep of a run, or one that keeps its way
    return np.asarray(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="metrics.json files, or folders searched for them")
    parser.add_argument("--tip-speed", type=float, default=0.15,
                        help="sweep speed (m/s; the scenarios' exploration.speed, default 0.15)")
    parser.add_argument("--yaw-rate-deg", type=float, default=None,
                        help="turning rate of the hand (deg/s; default joint 7's limit)")
    parser.add_argument("--yaw-accel", type=float, default=None,
                        help="turning acceleration (rad/s^2; default joint 7's limit)")
    args = parser.parse_args(argv)
    if args.tip_speed <= 0:
        parser.error(f"--tip-speed must be > 0 m/s, got {args.tip_speed}")

    from scenex_drake.core.motion import touch_time_bound

    rate, accel = joint7_limits()
    if args.yaw_rate_deg is not None:
        if args.yaw_rate_deg <= 0:
            parser.error(f"--yaw-rate-deg must be > 0, got {args.yaw_rate_deg}")
        rate = math.radians(args.yaw_rate_deg)
    if args.yaw_accel is not None:
        accel = args.yaw_accel
    try:
        files = metrics_files(args.runs)
    except FileNotFoundError as exc:
        print(f"bound_touch_time: error: {exc}", file=sys.stderr)
        return 2
    print(f"hand turning at {math.degrees(rate):.0f} deg/s and {accel:.2f} rad/s^2, sweeps at "
          f"{args.tip_speed} m/s, hops at {2 * args.tip_speed} m/s")
    print("| run | measurements | simulated s / measurement | bound, touch only | bound, with the run's start "
          "| straight: n, taken / bound (s) | turn: n, taken / bound (s) | hop: n, taken / bound (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for f in files:
        try:
            m = json.loads(f.read_text())
            rows, cell = m["measurements"], float(m["grid"]["cell"])
            cells = np.array([r["cell"] for r in rows], dtype=float).reshape(-1, 2)
            times = np.array([r["sim_time"] for r in rows], dtype=float)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"bound_touch_time: error: {f}: not a run's metrics.json ({exc})", file=sys.stderr)
            return 2
        n = len(rows)
        if n < 2:
            print(f"| {f} | {n} | | | | | | |")
            continue
        bound = touch_time_bound(cells, cell, args.tip_speed, rate, accel)
        taken = np.diff(times)
        kinds = interval_kinds(cells)
        cols = []
        for kind in ("straight", "turn", "hop"):
            k = kinds == kind
            cols.append(f"{int(k.sum())}, {taken[k].sum():.1f} / {bound[k].sum():.1f}")
        print(f"| {f} | {n} | {m['sim_time_s'] / n:.2f} | {bound.sum() / (n - 1):.2f} | "
              f"{(times[0] + bound.sum()) / n:.2f} | " + " | ".join(cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
