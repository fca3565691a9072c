"""Wall time and real-time factor of the full closed-loop simulation.

Runs, in one process, (a) the closed loop of ``scenex simulate`` (vision, then
touch) for a measurement budget and (b) the named alternative: the bare
station holding its posture for the same simulated time (plant, controllers,
no perception, planning or touch). Prints wall time, simulated time and
real-time factor of each, and the cost ratio per simulated second, i.e. what
the exploration systems add to the physics.

Example:
    python scripts/bench_simulate.py --budget 30
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from scenex_drake import DIAGRAMS_DIR


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", nargs="?", default=str(DIAGRAMS_DIR / "tabletop_paper_demo.yaml"),
                        help="scenario YAML")
    parser.add_argument("--strategy", default="stc", help="exploration strategy")
    parser.add_argument("--budget", type=int, default=30, help="haptic measurements of the closed-loop run")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    if args.budget < 1:
        parser.error(f"--budget must be >= 1, got {args.budget}")

    from pydrake.systems.analysis import Simulator

    from scenex_drake.errors import ScenexError
    from scenex_drake.sim.exploration_run import run_exploration
    from scenex_drake.sim.scenario import load_scenario
    from scenex_drake.sim.station import build_station

    try:
        scenario = load_scenario(Path(args.scenario))
        with tempfile.TemporaryDirectory() as tmp:
            print(f"[bench] closed loop, {args.strategy}, budget {args.budget}", file=sys.stderr, flush=True)
            m = run_exploration(scenario, tmp, strategy=args.strategy, budget=args.budget, meshcat=None,
                                record=False, progress=False)
    except ScenexError as exc:
        print(f"bench_simulate: error: {exc}", file=sys.stderr)
        return 2
    sim_s = m["sim_time_s"]
    print(f"[bench] station alone, {sim_s:.1f} s simulated", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    station = build_station(scenario)
    context = station.diagram.CreateDefaultContext()
    station.fix_default_inputs(context)
    simulator = Simulator(station.diagram, context)
    simulator.Initialize()
    t1 = time.perf_counter()
    simulator.AdvanceTo(sim_s)
    station_wall = time.perf_counter() - t1
    rows = {
        "closed_loop": {"wall_s": m["wall_time_s"], "sim_s": sim_s, "rtf": m["real_time_factor"],
                        "measurements": m["final"]["measurements"], "contacts": m["final"]["contacts"]},
        "station_only": {"wall_s": station_wall, "build_s": t1 - t0, "sim_s": sim_s,
                         "rtf": sim_s / station_wall if station_wall > 0 else float("nan")},
    }
    ratio = (m["wall_time_s"] / sim_s) / (station_wall / sim_s) if sim_s > 0 and station_wall > 0 else float("nan")
    if args.json:
        print(json.dumps({**rows, "cost_ratio": ratio}))
        return 0
    print(f"{'case':<14}{'wall [s]':>10}{'sim [s]':>10}{'RTF':>8}")
    for name, r in rows.items():
        print(f"{name:<14}{r['wall_s']:>10.1f}{r['sim_s']:>10.1f}{r['rtf']:>8.2f}")
    print(f"closed loop / station-only wall time per simulated second: {ratio:.2f}x "
          f"({rows['closed_loop']['measurements']} measurements, {rows['closed_loop']['contacts']} contacts; "
          "the closed loop's wall time includes building and vision)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
