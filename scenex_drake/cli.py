"""The ``scenex`` command: one sub-command per job.

Each sub-command lives in its own module, which exposes ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only
when their sub-command is asked for, so ``scenex --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from scenex_drake.errors import ScenexError

# sub-command -> module implementing it
COMMANDS = {
    "simulate": "scenex_drake.sim.simulate_cli",
    "benchmark": "scenex_drake.bench.cli",
    "sweep": "scenex_drake.sim.sweep_cli",
    "view": "scenex_drake.sim.view_cli",
    "diagram": "scenex_drake.sim.diagram_cli",
}

SUMMARIES = {
    "simulate": "run the closed-loop tabletop exploration in Drake (the main job)",
    "benchmark": "run the paper's synthetic benchmark (Sec. VIII-A)",
    "sweep": "run the closed loop over many seeds and strategies (local processes or Ray)",
    "view": "build a scenario's station, hold the posture, show it in Meshcat",
    "diagram": "write a scenario's system diagram (SVG or DOT)",
}


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default unless it is None (the help text then says what None means)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is argparse.SUPPRESS or "%(default)" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def _build_parser(selected: str | None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scenex",
        description="Multi-modal (vision + touch) tabletop scene exploration in Drake, "
        "after Bohg et al., 'Strategies for Multi-Modal Scene Exploration', IROS 2010.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        if name == selected:
            module = importlib.import_module(module_name)
            p = sub.add_parser(name, help=SUMMARIES[name], description=module.HELP,
                               formatter_class=_HelpFormatter)
            module.add_arguments(p)
            p.set_defaults(_module=module)
        else:
            sub.add_parser(name, help=SUMMARIES[name])
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    selected = next((a for a in argv if a in COMMANDS), None)
    parser = _build_parser(selected)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args._module.run(args) or 0)
    except ScenexError as exc:
        print(f"scenex {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"scenex {args.command}: interrupted; results written so far are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
