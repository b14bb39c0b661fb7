"""``rosebot cut``: the ground-truth cutting run (see :mod:`rosebot.sim.episodes.ground_truth_cuts`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["register"]


def _cmd_cut(args: argparse.Namespace) -> int:
    from rosebot.sim.episodes.ground_truth_cuts import CutRunConfig, run_cuts
    from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT

    config = CutRunConfig(seed=args.seed, cuts=args.cuts, env=args.env or DEFAULT_ENVIRONMENT, width=args.width,
                          height=args.height, fps=args.fps, video=not args.no_video)
    result = run_cuts(config, Path(args.out))
    print(json.dumps(result["summary"], indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``cut`` sub-command to ``sub``."""
    p = sub.add_parser("cut", help="cut N ground-truth points of the seeded bush with IK, trajectories and tracking")
    p.add_argument("--seed", type=int, default=0, help="scene seed (bush, environment, cut-point choice)")
    p.add_argument("--cuts", type=int, default=3, help="number of cuts to make")
    p.add_argument("--out", default="runs/cut", help="output folder for report.json, cut_log.json, cut.mp4")
    p.add_argument("--env", default=None, help="environment name (default: the default garden)")
    p.add_argument("--width", type=int, default=640, help="video width in px (a multiple of 8)")
    p.add_argument("--height", type=int, default=360, help="video height in px (a multiple of 8)")
    p.add_argument("--fps", type=float, default=25.0, help="video frames per simulated second")
    p.add_argument("--no-video", action="store_true", help="skip cut.mp4")
    p.set_defaults(func=_cmd_cut)
