"""``rosebot bench [--only PREFIX] [--runs N] [--json FILE]``: a table of stage timings."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rosebot.sim.cli.checks import check_output_file, positive_int

__all__ = ["register"]


def _cmd_bench(args: argparse.Namespace) -> int:
    from rosebot.sim.bench.registry import format_table, run_bench

    if args.json is not None:
        check_output_file(args.json, "--json", (".json",))
    result = run_bench(runs=args.runs, only=args.only)
    print(format_table(result))
    if args.json is not None:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``bench`` sub-command to ``sub``."""
    p = sub.add_parser("bench", help="time every pipeline stage and print a table")
    p.add_argument("--json", default=None, help="also write the result as JSON to this file")
    p.add_argument("--runs", type=positive_int, default=20, help="timed runs per stage (>= 1)")
    p.add_argument("--only", default=None, help="only stages whose name starts with this prefix")
    p.set_defaults(func=_cmd_bench)
