"""Wall time and real-time factor of the full closed-loop simulation.

Runs, in one process, (a) the closed loop of ``scenex simulate`` (vision, then
touch) for a measurement budget and (b) the named alternative: the bare
station holding its posture for the same simulated time (plant, controllers,
no perception, planning or touch). Prints wall time, simulated time and
real-time factor of each, and the cost ratio per simulated second, i.e. what
the exploration systems add to the physics.

With ``--record`` the closed loop runs as ``scenex simulate`` does by
default (headless, a localhost Meshcat recording the replay) and the size of
``recording.html`` is reported; ``--profile FILE`` writes a cProfile of the
closed loop (view it with ``python -m pstats FILE`` or snakeviz) and prints
its top entries; ``--repeat N`` times the bare station N times and quotes the
median (the machine may be shared).

Example:
    python scripts/bench_simulate.py --budget 30
    python scripts/bench_simulate.py --budget 20 --record --profile out/loop.prof
"""

import argparse
import cProfile
import json
import pstats
import statistics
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
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, as in `scenex simulate` (repeatable)")
    parser.add_argument("--budget", type=int, default=30, help="haptic measurements of the closed-loop run")
    parser.add_argument("--record", action="store_true",
                        help="record the replay as `scenex simulate` does by default (a localhost Meshcat)")
    parser.add_argument("--out", default=None, help="keep the closed loop's results in this folder")
    parser.add_argument("--profile", default=None, metavar="FILE", help="write a cProfile of the closed loop")
    parser.add_argument("--top", type=int, default=40, help="profile entries printed (by cumulative time)")
    parser.add_argument("--repeat", type=int, default=1, help="bare-station runs (the median is quoted)")
    parser.add_argument("--station-seconds", type=float, default=None,
                        help="simulated seconds of each bare-station run (default: the closed loop's); "
                             "the ratios are per simulated second")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    if args.budget < 1:
        parser.error(f"--budget must be >= 1, got {args.budget}")
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {args.repeat}")

    from pydrake.systems.analysis import Simulator

    from scenex_drake.errors import ScenexError
    from scenex_drake.sim.exploration_run import run_exploration
    from scenex_drake.sim.meshcat_server import start_meshcat
    from scenex_drake.sim.scenario import load_scenario
    from scenex_drake.sim.station import build_station

    profiler = cProfile.Profile() if args.profile else None
    replay_mb = None
    try:
        scenario = load_scenario(Path(args.scenario), overrides=args.overrides)
        meshcat = start_meshcat(0, "no --record") if args.record else None
        with tempfile.TemporaryDirectory() as tmp:
            out = args.out or tmp
            print(f"[bench] closed loop, {args.strategy}, budget {args.budget}", file=sys.stderr, flush=True)
            if profiler is not None:
                profiler.enable()
            cpu0 = time.process_time()
            m = run_exploration(scenario, out, strategy=args.strategy, budget=args.budget, meshcat=meshcat,
                                record=args.record, progress=False)
            loop_cpu = time.process_time() - cpu0
            if profiler is not None:
                profiler.disable()
            if args.record:
                replay_mb = (Path(out) / "recording.html").stat().st_size / 1e6
        del meshcat
    except ScenexError as exc:
        print(f"bench_simulate: error: {exc}", file=sys.stderr)
        return 2
    if profiler is not None:
        profiler.dump_stats(args.profile)
        if not args.json:
            pstats.Stats(profiler, stream=sys.stdout).sort_stats("cumulative").print_stats(args.top)
    sim_s = m["sim_time_s"]
    station_s = args.station_seconds or sim_s
    walls, cpus = [], []
    for i in range(args.repeat):
        print(f"[bench] station alone, {station_s:.1f} s simulated ({i + 1}/{args.repeat})", file=sys.stderr,
              flush=True)
        t0 = time.perf_counter()
        station = build_station(scenario)
        context = station.diagram.CreateDefaultContext()
        station.fix_default_inputs(context)
        simulator = Simulator(station.diagram, context)
        simulator.Initialize()
        t1, c1 = time.perf_counter(), time.process_time()
        simulator.AdvanceTo(station_s)
        walls.append(time.perf_counter() - t1)
        cpus.append(time.process_time() - c1)
    # per simulated second of the closed loop's duration
    station_wall = statistics.median(walls) * sim_s / station_s
    station_cpu = statistics.median(cpus) * sim_s / station_s
    n_meas = m["final"]["measurements"]
    rows = {
        "closed_loop": {"wall_s": m["wall_time_s"], "sim_s": sim_s, "rtf": m["real_time_factor"],
                        "measurements": n_meas, "contacts": m["final"]["contacts"],
                        "sim_s_per_measurement": sim_s / n_meas if n_meas else float("nan"),
                        "replay_mb": replay_mb, "cpu_s": loop_cpu},
        "station_only": {"wall_s": station_wall, "build_s": t1 - t0, "sim_s": sim_s, "measured_sim_s": station_s,
                         "rtf": sim_s / station_wall if station_wall > 0 else float("nan"), "runs": walls,
                         "cpu_s": station_cpu},
    }
    ratio = (m["wall_time_s"] / sim_s) / (station_wall / sim_s) if sim_s > 0 and station_wall > 0 else float("nan")
    # CPU seconds of this process: on a shared machine they do not grow with the others' load
    cpu_ratio = loop_cpu / station_cpu if station_cpu > 0 else float("nan")
    if args.json:
        print(json.dumps({**rows, "cost_ratio": ratio, "cpu_cost_ratio": cpu_ratio}))
        return 0
    print(f"{'case':<14}{'wall [s]':>10}{'CPU [s]':>10}{'sim [s]':>10}{'RTF':>8}{'CPU RTF':>9}")
    for name, r in rows.items():
        print(f"{name:<14}{r['wall_s']:>10.1f}{r['cpu_s']:>10.1f}{r['sim_s']:>10.1f}{r['rtf']:>8.2f}"
              f"{r['sim_s'] / r['cpu_s']:>9.2f}")
    print(f"simulated seconds per measurement: {rows['closed_loop']['sim_s_per_measurement']:.2f}"
          + (f"; recording.html {replay_mb:.1f} MB" if replay_mb is not None else ""))
    print(f"closed loop / station-only wall time per simulated second: {ratio:.2f}x "
          f"({rows['closed_loop']['measurements']} measurements, {rows['closed_loop']['contacts']} contacts; "
          "the closed loop's wall time includes building and vision)")
    print(f"closed loop / station-only CPU time: {cpu_ratio:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
