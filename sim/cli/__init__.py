"""The ``rosebot`` command line: one module per command, each registering itself from ``COMMAND_MODULES``.

Any layer's error (``SimError``, ``VisionError``, ``ControlError``, ``PruningError``, all ``ValueError``
subclasses) becomes one line on stderr and exit code 2. A run that did less than asked, or that the
physics could not carry, exits with ``EXIT_INCOMPLETE`` (3) and says what it did.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys

import rosebot.sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)

__all__ = ["COMMAND_MODULES", "EXIT_BAD_INPUT", "EXIT_INCOMPLETE", "LAYER_ERRORS", "build_parser", "main"]

#: Modules exposing ``register(subparsers)``; each adds its sub-command(s).
COMMAND_MODULES = (
    "rosebot.sim.cli.render",
    "rosebot.sim.cli.dataset",
    "rosebot.sim.cli.plant",
    "rosebot.sim.cli.cut",
    "rosebot.sim.cli.episode",
    "rosebot.sim.cli.evaluate",
    "rosebot.sim.cli.rules",
    "rosebot.sim.cli.vision",
    "rosebot.sim.cli.bench",
)
#: Exit code of bad input (a one-line error naming the argument).
EXIT_BAD_INPUT = 2
#: Exit code of a run that did less than asked (fewer cuts, a failed cut) or met a physics instability.
EXIT_INCOMPLETE = 3


def _layer_errors() -> tuple[type[Exception], ...]:
    from rosebot.control.errors import ControlError
    from rosebot.pruning.errors import PruningError
    from rosebot.sim.errors import SimError
    from rosebot.vision.errors import VisionError

    return (SimError, VisionError, ControlError, PruningError)


LAYER_ERRORS = _layer_errors()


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
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.command_line = "rosebot " + shlex.join(argv)
    name = " ".join(x for x in (args.command, getattr(args, "vision_command", None),
                                getattr(args, "dataset_command", None), getattr(args, "plant_command", None)) if x)
    try:
        if args.command != "vision":  # every other command renders or simulates with MuJoCo
            rosebot.sim.check_gl_backend()
        rc = args.func(args)
    except LAYER_ERRORS as e:
        print(f"rosebot {name}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
