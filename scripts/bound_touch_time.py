"""How fast could the finger have measured these cells? A kinematic floor.

Reads the measured cells of one or more runs (``metrics.json`` of ``scenex
simulate``, or the run folders of ``scenex sweep``) and prints, next to the
simulated seconds per measurement the run took, the least it could have taken
in a model of the paper's rule that the pads face the direction of motion (Sec. VIII-B):
every change of direction turns the hand, at most at joint 7's velocity and
acceleration limits (read from ``models/iiwa14.sdf``: the wrist turns the
finger-down hand), a sweep takes a cell at the tip speed with no speeding up,
a hop to a cell that is not a neighbour crosses at twice that speed, and
nothing else costs time: no settling, no contact, no re-look
(``core.motion.touch_time_bound``). ``--yaw-rate-deg`` asks what a faster
turn would give (e.g. 220: joint 1's 85 deg/s added to joint 7's, were the
whole arm to help). ``--faithful`` keeps the closed loop's touch rules: the
hand turns before the sweep, not during it, and every sweep is the loop's
minimum-jerk move peaking at the tip speed (1.875x a sweep at that speed).

Example:
    python scripts/bound_touch_time.py docs/demo/stc_metrics.json docs/demo/u3_metrics.json

Prints a Markdown row per run: the simulated seconds per measurement it took
(the run's simulated time over its N measurements), the floor for touch alone
(over the N - 1 intervals between measurements) and with the time the run took
before its first measurement (vision and the first move; over N), and per kind
of interval (straight on; turning; the sweep right after a hop, whose turn the
model ignores; the hop itself) how many there were and the seconds they took
against their floor. Seconds after a contact (the stop, the back-off, the
re-plan) count in the interval they fall in. It is a floor for the model, not a
proof: an interval can beat it where a contact was met before the cell was
swept, or a turn was made in the move before.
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


KINDS = ("straight", "turn", "after hop", "hop")


def interval_kinds(cells: np.ndarray) -> np.ndarray:
    """The kind (``KINDS``) of each interval between consecutive measured cells: a hop
    (not into a neighbour), the sweep right after one, a turn (the way changed), or
    straight on (the way kept, or the run's first sweep)."""
    steps = np.diff(cells, axis=0)
    out = []
    for k, step in enumerate(steps):
        if np.abs(step).sum() != 1:
            out.append("hop")
        elif k > 0 and np.abs(steps[k - 1]).sum() != 1:
            out.append("after hop")
        elif k > 0 and not np.array_equal(step, steps[k - 1]):
            out.append("turn")
        else:
            out.append("straight")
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
    parser.add_argument("--faithful", action="store_true",
                        help="the loop's touch rules: turn, then a minimum-jerk sweep peaking at the tip speed")
    args = parser.parse_args(argv)
    if not args.tip_speed > 0:
        parser.error(f"--tip-speed must be > 0 m/s, got {args.tip_speed}")

    from scenex_drake.core.motion import touch_time_bound

    rate, accel = joint7_limits()
    if args.yaw_rate_deg is not None:
        if not args.yaw_rate_deg > 0:
            parser.error(f"--yaw-rate-deg must be > 0, got {args.yaw_rate_deg}")
        rate = math.radians(args.yaw_rate_deg)
    if args.yaw_accel is not None:
        if not args.yaw_accel > 0:
            parser.error(f"--yaw-accel must be > 0 rad/s^2, got {args.yaw_accel}")
        accel = args.yaw_accel
    try:
        files = metrics_files(args.runs)
    except FileNotFoundError as exc:
        print(f"bound_touch_time: error: {exc}", file=sys.stderr)
        return 2
    sweeps = "minimum-jerk sweeps after the turn, peaking at" if args.faithful else "sweeps at"
    print(f"hand turning at {math.degrees(rate):.0f} deg/s and {accel:.3g} rad/s^2, {sweeps} "
          f"{args.tip_speed:.3g} m/s, hops at {2 * args.tip_speed:.3g} m/s")
    print("| run | measurements | simulated s / measurement | floor, touch only | floor, with the run's start | "
          + " | ".join(f"{k}: n, taken / floor (s)" for k in KINDS) + " |")
    print("|---|---|---|---|---|" + "---|" * len(KINDS))
    for f in files:
        try:
            m = json.loads(f.read_text())
            rows, cell, sim_s = m["measurements"], float(m["grid"]["cell"]), float(m["sim_time_s"])
            cells = np.array([r["cell"] for r in rows], dtype=float).reshape(len(rows), -1)
            times = np.array([r["sim_time"] for r in rows], dtype=float)
            if rows and cells.shape[1] != 2:
                raise ValueError(f"cells of {cells.shape[1]} indices, expected [row, col]")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"bound_touch_time: error: {f}: not a run's metrics.json ({exc})", file=sys.stderr)
            return 2
        n = len(rows)
        if n < 2:
            print(f"| {f} | {n} | |" + " |" * (2 + len(KINDS)))
            continue
        bound = touch_time_bound(cells, cell, args.tip_speed, rate, accel, faithful=args.faithful)
        taken = np.diff(times)
        kinds = interval_kinds(cells)
        cols = []
        for kind in KINDS:
            k = kinds == kind
            cols.append(f"{int(k.sum())}, {taken[k].sum():.1f} / {bound[k].sum():.1f}")
        print(f"| {f} | {n} | {sim_s / n:.2f} | {bound.sum() / (n - 1):.2f} | "
              f"{(times[0] + bound.sum()) / n:.2f} | " + " | ".join(cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
