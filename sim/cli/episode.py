"""``rosebot episode``: one closed-loop pruning episode (see :mod:`rosebot.sim.episodes.episode`).

Exits 0 when the episode ran on a stable simulation, 2 on bad input, ``EXIT_INCOMPLETE`` (3) when the physics
went unstable (the report says where).
"""

from __future__ import annotations

import argparse
import sys

from rosebot.sim.cli.checks import check_output_dir, positive_float, positive_int, seed

__all__ = ["register"]


def _cmd_episode(args: argparse.Namespace) -> int:
    from rosebot.sim.cli import EXIT_INCOMPLETE
    from rosebot.sim.episodes.episode import EpisodeConfig, run_episode

    if args.rules is not None:
        from rosebot.pruning import load_rule_set

        load_rule_set(args.rules)  # a malformed file is refused before the episode starts
    config = EpisodeConfig(seed=args.seed, rules=args.rules, env=args.env, oracle_vision=args.oracle_vision,
                           max_cuts=args.max_cuts, max_sim_s=args.max_sim_s, survey_views=args.survey_views,
                           video=not args.no_video)
    out = check_output_dir(args.out)
    report = run_episode(config, out)
    print(f"wrote {out}/report.json" + ("" if args.no_video else f", {out}/episode.mp4") + f", {out}/plant.png")
    if not report.ok:
        for p in report.problems:
            print(f"rosebot episode: failed: {p}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``episode`` sub-command to ``sub``."""
    p = sub.add_parser("episode", help="one closed-loop pruning episode: look, reconstruct, choose, cut, look again",
                       description="Exit codes: 0 the episode ran; 2 bad input; 3 a physics instability "
                                   "(see report.json 'problems').")
    p.add_argument("--seed", type=seed, default=0, help="episode seed (bush, garden, stand-off, order, planning)")
    p.add_argument("--rules", default=None, help="rule-set TOML file (default: the shipped assets/rules/default.toml)")
    p.add_argument("--env", default=None, help="garden environment (default: the seed's turn of the four)")
    p.add_argument("--oracle-vision", action="store_true",
                   help="use the ground-truth skeleton as the plant model (judges control and rules alone)")
    p.add_argument("--max-cuts", type=positive_int, default=8, help="most cuts to try (default 8)")
    p.add_argument("--max-sim-s", type=positive_float, default=400.0, help="simulated-time budget (s)")
    p.add_argument("--survey-views", type=positive_int, default=3, help="survey viewpoints (1-5, default 3)")
    p.add_argument("--no-video", action="store_true", help="skip episode.mp4")
    p.add_argument("--out", required=True, help="output folder: report.json, episode.mp4, plant.png, episode_log.json")
    p.set_defaults(func=_cmd_episode)
