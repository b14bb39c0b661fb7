"""The ``rosebot`` command line: one module per command, each registering itself from ``COMMAND_MODULES``.

Any layer's error (``SimError``, ``VisionError``, ``ControlError``, ``PruningError``, all ``ValueError``
subclasses) becomes one line on stderr and exit code 2. A run that did less than asked, or that the
physics could not carry, exits with ``EXIT_INCOMPLETE`` (3) and says what it did. Ctrl-C exits with
``EXIT_INTERRUPTED`` (130) and one line; SIGTERM (``kill``, ``timeout``, a job scheduler) stops a run the
same way, worker processes included, and exits with ``EXIT_TERMINATED`` (143). A command refused (2) or
interrupted leaves no empty output folder it created (:func:`rosebot.sim.cli.checks.remove_new_empty_folders`).
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import signal
import sys
import threading

import rosebot.sim  # check_gl_backend; MUJOCO_GL is left as set (the renderer defaults to EGL, the viewer uses GLFW)

__all__ = ["COMMAND_MODULES", "EXIT_BAD_INPUT", "EXIT_INCOMPLETE", "EXIT_INTERRUPTED", "EXIT_TERMINATED",
           "LAYER_ERRORS", "Terminated", "build_parser", "interrupted_by", "interrupted_code", "main"]

#: Modules exposing ``register(subparsers)``; each adds its sub-command(s).
COMMAND_MODULES = (
    "rosebot.sim.cli.render",
    "rosebot.sim.cli.dataset",
    "rosebot.sim.cli.plant",
    "rosebot.sim.cli.cut",
    "rosebot.sim.cli.episode",
    "rosebot.sim.cli.evaluate",
    "rosebot.sim.cli.localise",
    "rosebot.sim.cli.view",
    "rosebot.sim.cli.rules",
    "rosebot.sim.cli.vision",
    "rosebot.sim.cli.bench",
)
#: Exit code of bad input (a one-line error naming the argument).
EXIT_BAD_INPUT = 2
#: Exit code of a run that did less than asked (fewer cuts, a failed cut) or met a physics instability.
EXIT_INCOMPLETE = 3
#: Exit code of a run stopped by Ctrl-C (SIGINT), as a shell reports it: 128 + 2.
EXIT_INTERRUPTED = 130
#: Exit code of a run stopped by SIGTERM: 128 + 15.
EXIT_TERMINATED = 143


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C raises KeyboardInterrupt: a run stops as cleanly (pools, reports, videos)."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


def interrupted_by(e: BaseException) -> str:
    """Return what stopped a run, for its one line: ``"SIGTERM"`` or ``"Ctrl-C"``."""
    return "SIGTERM" if isinstance(e, Terminated) else "Ctrl-C"


def interrupted_code(e: BaseException) -> int:
    """Return the exit code of a run stopped by ``e``: EXIT_TERMINATED for SIGTERM, else EXIT_INTERRUPTED."""
    return EXIT_TERMINATED if isinstance(e, Terminated) else EXIT_INTERRUPTED


def _layer_errors() -> tuple[type[Exception], ...]:
    from rosebot.control.errors import ControlError
    from rosebot.pruning.errors import PruningError
    from rosebot.sim.errors import SimError
    from rosebot.vision.errors import VisionError

    return (SimError, VisionError, ControlError, PruningError)


LAYER_ERRORS = _layer_errors()


def _version() -> str:
    """Return the installed rosebot distribution's version (importlib.metadata), or say it is not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rosebot")
    except PackageNotFoundError:
        return "(version unknown: not installed as a distribution)"


def build_parser() -> argparse.ArgumentParser:
    """Return the ``rosebot`` argument parser with every registered sub-command."""
    parser = argparse.ArgumentParser(
        prog="rosebot",
        description="rosebot: a simulated rose-pruning robot testbed (MuJoCo, stereo vision, pruning, control).",
    )
    parser.add_argument("--version", action="version", version=f"rosebot {_version()}",
                        help="print the installed rosebot's version and exit")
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
    from rosebot.sim.cli.checks import forget_new_folders, remove_new_empty_folders

    forget_new_folders()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if main_thread else None
    try:
        if args.command != "vision":  # every other command renders or simulates with MuJoCo
            rosebot.sim.check_gl_backend()
        rc = args.func(args)
    except LAYER_ERRORS as e:
        print(f"rosebot {name}: error: {e}", file=sys.stderr)
        rc = EXIT_BAD_INPUT
    except KeyboardInterrupt as e:
        print(f"rosebot {name}: interrupted ({interrupted_by(e)})", file=sys.stderr)
        rc = interrupted_code(e)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    if rc in (EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED):
        remove_new_empty_folders()  # a refused or interrupted command leaves no empty folder it made
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
