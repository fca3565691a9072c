"""``scenex view``: build a scenario's station, hold the posture, show it in Meshcat."""

from __future__ import annotations

import time
from pathlib import Path

from scenex_drake.errors import ScenexError
from scenex_drake.sim.scenario_checks import add_set_argument

HELP = ("Build the station of SCENARIO.yaml, simulate DURATION seconds holding the initial "
        "posture and show it in Meshcat on localhost. Without --record the URL is printed and "
        "the server stays up until Ctrl-C (or exits at once with --no-wait); with --record "
        "FILE.html the run is written as a self-contained HTML replay and the command exits.")


def add_arguments(parser) -> None:
    parser.add_argument("scenario", help="scenario YAML file (see diagrams/)")
    add_set_argument(parser)
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds; None = the scenario's duration")
    parser.add_argument("--record", metavar="FILE.html", default=None,
                        help="write a self-contained HTML replay of the run and exit; None = the "
                             "scenario's meshcat.record_file if meshcat.record is true, else serve")
    parser.add_argument("--port", type=int, default=None,
                        help="Meshcat port on localhost; None = the scenario's meshcat.port, 0 = first free from 7000")
    parser.add_argument("--realtime", type=float, default=1.0,
                        help="target real-time rate while serving (0 = as fast as possible; "
                             "recording always runs as fast as possible); replaces the scenario's "
                             "simulator.target_realtime_rate")
    parser.add_argument("--no-wait", action="store_true",
                        help="do not wait for Ctrl-C after the simulation (for scripts and tests)")


def run(args) -> int:
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from tqdm import tqdm

    from scenex_drake.sim.meshcat_server import start_meshcat
    from scenex_drake.sim.scenario import load_scenario
    from scenex_drake.sim.station import build_station

    scenario = load_scenario(Path(args.scenario), overrides=args.overrides or ())
    duration = scenario.duration if args.duration is None else args.duration
    if args.record is None and scenario.meshcat.record and scenario.meshcat.record_file:
        args.record = scenario.meshcat.record_file
    if not duration >= 0:
        raise ScenexError(f"--duration must be >= 0 s, got {duration}")
    if args.record and not args.record.endswith((".html", ".htm")):
        raise ScenexError(f"--record must name an .html file, got {args.record}")
    port = scenario.meshcat.port if args.port is None else args.port
    if not 0 <= port <= 65535:
        raise ScenexError(f"--port must be in [0, 65535], got {port}")
    if args.realtime < 0:
        raise ScenexError(f"--realtime must be >= 0, got {args.realtime}")
    if args.record:
        try:
            Path(args.record).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ScenexError(f"--record {args.record}: its folder cannot be created: {exc.strerror or exc}") from None
    meshcat = start_meshcat(port)
    print(f"[view] Meshcat at {meshcat.web_url()}", flush=True)
    print(f"[view] building the station of {scenario.name}", flush=True)
    station = build_station(scenario, meshcat)
    diagram = station.diagram
    context = diagram.CreateDefaultContext()
    station.fix_default_inputs(context)
    simulator = Simulator(diagram, context)
    ApplySimulatorConfig(scenario.simulator, simulator)
    visualizer = diagram.GetSubsystemByName("meshcat_visualizer")
    if args.record:
        visualizer.StartRecording(False)
    else:
        simulator.set_target_realtime_rate(max(args.realtime, 0.0))
    simulator.Initialize()
    step = 0.05
    wall = time.perf_counter()
    with tqdm(total=round(duration / step), desc="[view] simulating", unit="step",
              disable=duration == 0) as bar:
        t = 0.0
        while t < duration - 1e-12:
            t = min(t + step, duration)
            simulator.AdvanceTo(t)
            bar.update(1)
    print(f"[view] simulated {duration:g} s in {time.perf_counter() - wall:.2f} s wall", flush=True)
    if args.record:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        out = Path(args.record)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(meshcat.StaticHtml())
        print(f"[view] wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
        return 0
    if args.no_wait:
        return 0
    print("[view] holding the posture; press Ctrl-C to quit", flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("[view] bye")
    return 0
