"""The ``rosebot`` command line: one sub-command group per module, registered from ``COMMAND_MODULES``."""

from __future__ import annotations

import argparse
import importlib
import sys

import rosebot.sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: Modules exposing ``register(subparsers)``; each adds its sub-command(s).
COMMAND_MODULES = (
    "rosebot.sim.render_cli",
    "rosebot.sim.dataset_cli",
    "rosebot.sim.cut_cli",
    "rosebot.vision.cli",
    "rosebot.sim.bench",
)


def build_parser() -> argparse.ArgumentParser:
    """Return the ``rosebot`` argument parser with every registered sub-command."""
    parser = argparse.ArgumentParser(
        prog="rosebot",
        description="rosebot: a simulated rose-pruning robot testbed (MuJoCo, stereo vision, pruning, control).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Return the process exit code of running ``rosebot`` with ``argv`` (default: sys.argv[1:])."""
    from rosebot.vision.errors import RosebotError

    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
    except RosebotError as e:
        print(f"rosebot {args.command}: error: {e}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
