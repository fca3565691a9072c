#!/usr/bin/env python
"""How many turns joint 7's range forces the long way round, by the hand's mount.

Reads the measured cells of runs (``measurements.jsonl`` of ``scenex simulate``
or of a ``scenex sweep``'s run folders), takes the headings between
neighbouring cells as the path (a hop or a contact is skipped: the wrist stays
where it was), and counts, in a model of the wrist, the quarter turns that
must go the long way round: joint 7 moves ``--quarter`` degrees for a quarter
turn the short way and ``--long`` the long way, a half turn either way, within
+-``--limit`` degrees; joint 7 starts at minus the first heading plus the mount
offset. For every mount offset (``--step`` degrees
apart) it prints the long turns of taking the short way whenever it fits (what
the closed loop does) and, with ``--lookahead``, the fewest any choice of short
or long for every turn could make (a dynamic program over the whole path).
It is a model, not a simulation: the arm's own share of a turn and its drift
between turns are folded into ``--quarter``.

Example:
    python scripts/wrist_winding.py docs/random_tables/sweep0_19_r15 --lookahead
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
from pathlib import Path


def headings(cells) -> list:
    """Heading (deg, world yaw; row = +y, col = +x) of each step between consecutive
    cells, None where the two are not neighbours."""
    out = []
    for a, b in zip(cells[:-1], cells[1:]):
        d = (b[0] - a[0], b[1] - a[1])
        out.append(math.degrees(math.atan2(d[0], d[1])) if abs(d[0]) + abs(d[1]) == 1 else None)
    return out


def _turns(hs: list) -> tuple[float | None, list]:
    """(first heading, [turns (deg, -180..180)]) along the headings; an unknown heading (a hop,
    a contact) is skipped, the wrist keeping where it was."""
    known = [h for h in hs if h is not None]
    turns = [(b - a + 180.0) % 360.0 - 180.0 for a, b in zip(known[:-1], known[1:])]
    return (known[0] if known else None), [d for d in turns if abs(d) > 1.0]


def long_turns(hs: list, offset: float, quarter: float, long: float, limit: float, lookahead: bool) -> int:
    """Long turns along the headings ``hs`` for one mount ``offset`` (deg)."""
    start, turns = _turns(hs)
    if start is None:
        return 0
    q0 = max(-limit, min(limit, (-start + offset + 180.0) % 360.0 - 180.0))
    return _fewest(tuple(turns), q0, quarter, long, limit) if lookahead else _greedy(turns, q0, quarter, long, limit)


def _ways(d: float, quarter: float, long: float) -> list[tuple[float, int]]:
    """The ways joint 7 can make the turn ``d`` (deg): (its move, 1 if the long way round),
    the loop's first choice first."""
    if abs(abs(d) - 180.0) < 1.0:  # a half turn, either way
        return [(-2 * quarter, 0), (2 * quarter, 0)]
    step = -math.copysign(quarter, d)
    return [(step, 0), (-math.copysign(long, step), 1)]


def _greedy(turns, q, quarter, long, limit) -> int:
    """The loop's rule: the first way that keeps joint 7 in range, else the last."""
    n = 0
    for d in turns:
        ways = _ways(d, quarter, long)
        dq, is_long = next(((w, k) for w, k in ways if abs(q + w) <= limit), ways[-1])
        q, n = q + dq, n + is_long
    return n


def _fewest(turns: tuple, q0: float, quarter, long, limit) -> int:
    @functools.cache
    def best(i: int, q2: int) -> float:
        if i == len(turns):
            return 0.0
        q = q2 / 2.0
        found = math.inf
        for dq, cost in _ways(turns[i], quarter, long):
            if abs(q + dq) <= limit:
                found = min(found, cost + best(i + 1, round(2 * (q + dq))))
        return found

    n = best(0, round(2 * q0))
    return int(n) if math.isfinite(n) else len(turns)


def _files(paths) -> list[Path]:
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(p.rglob("measurements.jsonl"))
        elif p.is_file():
            out.append(p)
        else:
            raise SystemExit(f"wrist_winding.py: {p}: no such file or folder")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("runs", nargs="+", help="measurements.jsonl files, or folders searched for them")
    ap.add_argument("--quarter", type=float, default=70.0, help="joint 7 per quarter turn the short way (deg)")
    ap.add_argument("--long", type=float, default=200.0, help="joint 7 per quarter turn the long way (deg)")
    ap.add_argument("--limit", type=float, default=173.0, help="joint 7's range, +- (deg)")
    ap.add_argument("--step", type=float, default=15.0, help="mount offsets this far apart (deg)")
    ap.add_argument("--lookahead", action="store_true", help="also the fewest long turns any choice gives")
    args = ap.parse_args(argv)
    for name in ("quarter", "long", "limit", "step"):
        if not getattr(args, name) > 0:
            ap.error(f"--{name} must be > 0, got {getattr(args, name)}")
    files = _files(args.runs)
    if not files:
        print("wrist_winding.py: no measurements.jsonl in " + " ".join(args.runs), file=sys.stderr)
        return 2
    paths = []
    for f in files:
        try:
            paths.append(headings([json.loads(line)["cell"] for line in f.read_text().splitlines() if line]))
        except (ValueError, KeyError, TypeError) as exc:
            print(f"wrist_winding.py: {f}: not a run's measurements.jsonl ({exc})", file=sys.stderr)
            return 2
    offsets = [-180.0 + k * args.step for k in range(int(math.ceil(360.0 / args.step - 1e-9)))]
    print(f"{len(files)} runs; long turns in the model by mount offset (deg; 0 = the present mount)\n")
    print("| mount offset | short way when it fits |" + (" fewest with lookahead |" if args.lookahead else ""))
    print("|---:|---:|" + ("---:|" if args.lookahead else ""))
    for off in offsets:
        greedy = sum(long_turns(hs, off, args.quarter, args.long, args.limit, False) for hs in paths)
        row = f"| {off:+.0f} | {greedy} |"
        if args.lookahead:
            row += f" {sum(long_turns(hs, off, args.quarter, args.long, args.limit, True) for hs in paths)} |"
        print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
