"""``scenex simulate``: the main job, the closed-loop tabletop exploration."""

from __future__ import annotations

import logging
from pathlib import Path

from scenex_drake import DIAGRAMS_DIR
from scenex_drake.core.planners import STRATEGIES
from scenex_drake.errors import ScenexError
from scenex_drake.sim.scenario_checks import add_set_argument

HELP = ("Run the multi-modal exploration of Algorithm 1 in Drake: the stereo head looks at the "
        "table (vision), then the arm sweeps one finger over the unknown cells with the chosen "
        "strategy until the reachable unknown space is empty or the budget is spent (touch). "
        "Writes OUT/metrics.json, OUT/measurements.jsonl (as they come), OUT/recording.html "
        "(self-contained Meshcat replay) and OUT/grid_*.png.")

DEFAULT_SCENARIO = DIAGRAMS_DIR / "tabletop_paper_demo.yaml"


def add_arguments(parser) -> None:
    parser.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                        help="scenario YAML file (see diagrams/)")
    add_set_argument(parser)
    parser.add_argument("--strategy", choices=STRATEGIES, default=None,
                        help="exploration strategy (default: the scenario's)")
    parser.add_argument("--budget", type=int, default=None,
                        help="haptic measurements allowed; 0 = vision only (default: the scenario's)")
    parser.add_argument("--out", default="out/simulate", help="output folder")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve Meshcat live on localhost, print its URL and wait for Ctrl-C at the end; the "
                             "page gets 'Pause / resume' (Space) and 'Stop run' (Escape) buttons and a "
                             "real-time-rate slider (0 = as fast as possible) for the touch phase")
    parser.add_argument("--port", type=int, default=0, help="Meshcat port on localhost (0 = the first free one)")
    parser.add_argument("--no-record", action="store_true", help="do not write recording.html")
    parser.add_argument("--max-sim-time", type=float, default=None,
                        help="stop after this many simulated seconds (default: from the budget)")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.add_argument("--debug", action="append", default=[], metavar="LOGGER",
                        help="write LOGGER's DEBUG messages to OUT/debug.log as they come (repeatable), e.g. "
                             "scenex_drake.tracking: every re-look's matches, shifts and verdicts; "
                             "scenex_drake.motion: every timed phase of the arm's moves "
                             "(summed by scripts/phase_budget.py)")


def check_debug_loggers(names) -> list[str]:
    """The ``--debug`` logger names, checked: ours (``scenex_drake`` or below) or Drake's (``drake``)."""
    for name in names:
        if not (name in ("scenex_drake", "drake") or name.startswith("scenex_drake.")):
            raise ScenexError(f"--debug {name!r}: expected a logger named scenex_drake, scenex_drake.<module> "
                              "(e.g. scenex_drake.tracking) or drake")
    return list(dict.fromkeys(names))


class DebugLog:
    """``--debug``: the loggers ``names`` write DEBUG and up to ``path`` (each record flushed as it comes)
    and, as before, WARNING and up to stderr; the DEBUG records do not reach the console's handlers.
    ``close()`` puts the loggers back as they were."""

    def __init__(self, path: Path, names):
        self.names = list(names)
        self.file = logging.FileHandler(path, mode="w", encoding="utf-8")
        self.file.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s: %(message)s"))
        self.console = logging.StreamHandler()
        self.console.setLevel(logging.WARNING)
        self.console.setFormatter(logging.Formatter("%(levelname)s:%(name)s:%(message)s"))
        self._saved = {}
        for name in self.names:
            logger = logging.getLogger(name)
            self._saved[name] = (logger.level, logger.propagate)
            logger.addHandler(self.file)
            logger.addHandler(self.console)
            logger.setLevel(logging.DEBUG)
            logger.propagate = False

    def close(self) -> None:
        for name in self.names:
            logger = logging.getLogger(name)
            logger.removeHandler(self.file)
            logger.removeHandler(self.console)
            logger.level, logger.propagate = self._saved[name]
        self.file.close()


def run(args) -> int:
    from scenex_drake.sim.scenario import load_scenario

    scenario = load_scenario(Path(args.scenario), overrides=args.overrides or ())
    if args.budget is not None and args.budget < 0:
        raise ScenexError(f"--budget must be >= 0 measurements, got {args.budget}")
    if args.max_sim_time is not None and not args.max_sim_time > 0:
        raise ScenexError(f"--max-sim-time must be > 0 s, got {args.max_sim_time}")
    if not 0 <= args.port <= 65535:
        raise ScenexError(f"--port must be in [0, 65535], got {args.port}")
    from scenex_drake.sim.exploration_run import prepare_out_dir, run_exploration
    from scenex_drake.sim.meshcat_server import start_meshcat

    debug_names = check_debug_loggers(args.debug)
    out = prepare_out_dir(args.out)
    debug_log = DebugLog(out / "debug.log", debug_names) if debug_names else None
    meshcat = None
    if args.meshcat or not args.no_record:
        meshcat = start_meshcat(args.port, "--no-record")
        if args.meshcat:
            print(f"[simulate] Meshcat at {meshcat.web_url()}", flush=True)
    try:
        m = run_exploration(scenario, args.out, strategy=args.strategy, budget=args.budget, meshcat=meshcat,
                            record=not args.no_record, progress=not args.quiet, max_sim_time=args.max_sim_time,
                            controls=args.meshcat)
    except MemoryError:
        raise ScenexError("out of memory during the simulation") from None
    finally:
        if debug_log is not None:
            debug_log.close()
    f = m["final"]
    print(f"[simulate] {m['scenario']} / {m['strategy']}: vision AUC {m['vision_og_auc']:.3f} -> "
          f"final grid AUC {f['og_auc']:.3f}, GP AUC {f['gp_auc']:.3f}; {f['measurements']} measurements, "
          f"{f['contacts']} contacts, {f['replans']} plans, {f['unreachable']} unreachable, {f['blocked']} blocked; "
          f"{m['sim_time_s']:.1f} s simulated in {m['wall_time_s']:.1f} s (RTF {m['real_time_factor']:.2f})")
    print(f"[simulate] results in {Path(args.out).resolve()}")
    if args.meshcat:
        import time
        print("[simulate] Meshcat still serving; press Ctrl-C to quit", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return 0
