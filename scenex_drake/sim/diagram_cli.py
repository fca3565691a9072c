"""``scenex diagram``: write a scenario's station or closed-loop diagram (SVG through graphviz, or DOT)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from scenex_drake.errors import ScenexError
from scenex_drake.sim.scenario_checks import add_set_argument

HELP = ("Build the station (or, with --closed-loop, the whole exploration diagram) of "
        "SCENARIO.yaml and write its system diagram to --out. "
        "With graphviz's `dot` on the PATH an .svg/.png/.pdf file is rendered; a .dot/.gv "
        "file gets the DOT text, and so does an .svg/.png/.pdf when `dot` is missing (the "
        "suffix then becomes .dot).")


def add_arguments(parser) -> None:
    parser.add_argument("scenario", help="scenario YAML file (see diagrams/)")
    add_set_argument(parser)
    parser.add_argument("--out", required=True, help="output file: .svg, .png, .pdf or .dot")
    parser.add_argument("--max-depth", type=int, default=1,
                        help="how many levels of nested diagrams to expand")
    parser.add_argument("--closed-loop", action="store_true",
                        help="draw the whole exploration diagram (station, vision, grid estimator, GP, "
                             "planner, IK, touch) instead of the station alone")


def station_dot(scenario, max_depth: int = 1) -> str:
    """The DOT text of the scenario's station."""
    from scenex_drake.sim.station import make_station
    return make_station(scenario).GetGraphvizString(max_depth=max_depth)


def closed_loop_dot(scenario, max_depth: int = 1) -> str:
    """The DOT text of the scenario's closed-loop exploration diagram."""
    from scenex_drake.sim.closed_loop import build_closed_loop
    return build_closed_loop(scenario).diagram.GetGraphvizString(max_depth=max_depth)


def run(args) -> int:
    from scenex_drake.sim.scenario import load_scenario

    scenario = load_scenario(Path(args.scenario), overrides=args.overrides or ())
    if args.max_depth < 1:
        raise ScenexError(f"--max-depth must be >= 1, got {args.max_depth}")
    out = Path(args.out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("svg", "png", "pdf", "dot", "gv"):
        raise ScenexError(f"--out must end in .svg, .png, .pdf, .dot or .gv, got {out.name}")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenexError(f"--out {out}: its folder cannot be created: {exc.strerror or exc}") from None
    what = "closed-loop diagram" if args.closed_loop else "station"
    print(f"[diagram] building the {what} of {scenario.name}", flush=True)
    dot_text = (closed_loop_dot if args.closed_loop else station_dot)(scenario, args.max_depth)
    out.parent.mkdir(parents=True, exist_ok=True)
    dot = shutil.which("dot")
    if fmt in ("svg", "png", "pdf") and dot:
        done = subprocess.run([dot, f"-T{fmt}", "-o", str(out)], input=dot_text.encode(),
                              capture_output=True, timeout=120)
        if done.returncode != 0:
            raise ScenexError(f"dot failed on the diagram: {done.stderr.decode().strip()[:200]}")
        print(f"[diagram] wrote {out} ({fmt.upper()} via {dot})")
        return 0
    if fmt not in ("dot", "gv"):
        out = out.with_suffix(".dot")
        print("[diagram] graphviz `dot` not found: writing DOT text instead")
    out.write_text(dot_text)
    print(f"[diagram] wrote {out} (DOT text)")
    return 0
