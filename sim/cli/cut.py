"""``rosebot cut``: the ground-truth cutting run (see :mod:`rosebot.sim.episodes.ground_truth_cuts`).

Exits 0 when every asked cut was executed on a stable simulation, ``EXIT_INCOMPLETE`` (3) when fewer cuts
could be made or the physics went unstable (the report and stderr say which), 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys

from rosebot.sim.cli.checks import (
    check_output_dir,
    check_output_file,
    non_negative_int,
    positive_float,
    positive_int,
    seed,
    wind_speed,
)

__all__ = ["register"]


def _cmd_cut(args: argparse.Namespace) -> int:
    from rosebot.sim.cli import EXIT_INCOMPLETE
    from rosebot.sim.episodes.ground_truth_cuts import CutRunConfig, run_cuts
    from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT

    config = CutRunConfig(seed=args.seed, cuts=args.cuts, env=args.env or DEFAULT_ENVIRONMENT, width=args.width,
                          height=args.height, fps=args.fps, video=not args.no_video, wood=args.wood, wind_mps=args.wind,
                          max_base_moves=args.max_base_moves)
    replay = None
    if args.rerun is not None:
        from rosebot.sim.episodes.replay import require_rerun

        require_rerun()  # before any output is made
        replay = check_output_file(args.rerun, "--rerun", (".rrd",))
    out = check_output_dir(args.out)
    observers = []
    if replay is not None:
        from rosebot.sim.episodes.replay import ReplayRecorder

        observers.append(ReplayRecorder(replay, f"cut-seed{args.seed}", f"rosebot cut seed {args.seed}"))
    try:
        report = run_cuts(config, out, observers=observers)
    finally:
        for o in observers:
            o.discard()  # only a recording the run did not close
    print(json.dumps(report.summary.to_dict(), indent=2))
    if not report.ok:
        for p in report.problems:
            print(f"rosebot cut: incomplete: {p}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``cut`` sub-command to ``sub``."""
    from rosebot.sim.cli.choices import default_environment, environment_names

    p = sub.add_parser("cut", help="cut N ground-truth points of the seeded bush with IK, trajectories and tracking",
                       description="Exit codes: 0 all cuts made; 2 bad input; 3 fewer cuts than asked or a physics "
                                   "instability (see report.json 'problems').")
    p.add_argument("--seed", type=seed, default=0, help="run seed (bush, environment, cut order, planning)")
    p.add_argument("--cuts", type=positive_int, default=3, help="number of cuts to make")
    p.add_argument("--out", default="runs/cut", help="output folder for report.json, cut_log.json, cut.mp4")
    p.add_argument("--env", default=None,
                   help=f"environment: {environment_names()} (default: {default_environment()})")
    p.add_argument("--width", type=positive_int, default=640, help="video width in px (a multiple of 8)")
    p.add_argument("--height", type=positive_int, default=360, help="video height in px (a multiple of 8)")
    p.add_argument("--fps", type=positive_float, default=25.0, help="video frames per simulated second")
    p.add_argument("--no-video", action="store_true", help="skip cut.mp4")
    p.add_argument("--max-base-moves", type=non_negative_int, default=3,
                   help="how often the mower may move to another stand-off when a cut cannot be planned from where "
                        "it stands (>= 0; default 3)")
    p.add_argument("--wind", type=wind_speed, default=0.0, metavar="SPEED",
                   help="mean of a seeded gusting wind in m/s (0..12; needs --wood compliant; default 0: still air)")
    p.add_argument("--wood", choices=("rigid", "compliant"), default="rigid",
                   help="how the bush's wood is simulated: rigid static meshes (default) or compliant elastic "
                        "chains that bend when the arm touches them (see rosebot.sim.world.scene)")
    p.add_argument("--rerun", default=None, metavar="FILE.rrd", help="also record a 3D replay over sim time: the arm, "
                   "the ground truth, each cut's target and jaw centre (rerun FILE.rrd); needs pip install "
                   "'rosebot[rerun]'")
    p.set_defaults(func=_cmd_cut)
