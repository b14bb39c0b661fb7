"""``rosebot evaluate``: episodes on consecutive seeds in parallel processes or on Ray, resumable.

See :mod:`rosebot.sim.episodes.evaluate`; ``--ray`` needs the optional extra (``pip install 'rosebot[ray]'``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rosebot.sim.cli.checks import check_output_dir, check_output_file, positive_int, seed

__all__ = ["register"]


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from rosebot.control.cutter import load_cutter_geometry
    from rosebot.sim.episodes.episode import EpisodeConfig
    from rosebot.sim.episodes.evaluate import evaluate, lateral_error_plot, require_ray

    if args.ray is not None:
        require_ray()  # before any output is made
    if args.rules is not None:
        from rosebot.pruning import load_rule_set

        load_rule_set(args.rules)
    config = EpisodeConfig(seed=args.seed, rules=args.rules, env=args.env, oracle_vision=args.oracle_vision,
                           max_cuts=args.max_cuts, video=args.video)
    out = check_output_file(args.json, "--json", (".json",))
    runs = check_output_dir(args.runs or out.with_name(out.stem + "_episodes"), "--runs")
    result = evaluate(config, args.episodes, runs, workers=args.workers, progress=not args.quiet,
                      ray_address=args.ray)
    plot = lateral_error_plot([json.loads((Path(e["folder"]) / "report.json").read_text())
                               for e in result["episodes"]], out.with_suffix(".png"),
                              load_cutter_geometry().jaw_opening_m)
    result["plot"] = str(plot)
    out.write_text(json.dumps(result, indent=2))
    s = result["summary"]
    print(f"{s['episodes']} episodes: {s['cuts_planned']} cuts chosen, {s['cuts_attempted']} attempted "
          f"({s['attempted_rate']:.0%}), {s['cuts_within_tolerance']} within tolerance "
          f"({s['within_tolerance_rate']:.0%} of attempted); rules vs ground truth: precision "
          f"{s['rule_precision']:.2f}, recall {s['rule_recall']:.2f}; physics instabilities "
          f"{s['physics_instabilities']}; wrote {out} and {plot}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``evaluate`` sub-command to ``sub``."""
    p = sub.add_parser("evaluate", help="run episodes on seeds S..S+N-1 in parallel and aggregate their reports")
    p.add_argument("--episodes", type=positive_int, required=True, help="number of episodes (seeds S..S+N-1)")
    p.add_argument("--seed", type=seed, default=0, help="first seed")
    p.add_argument("--workers", type=positive_int, default=None, help="parallel processes (default 1); with --ray "
                   "the most episodes at once (default: as many as the Ray instance's CPUs allow), and with --ray "
                   "local also the CPU count of the instance it starts (default: all of this machine's)")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="run the episodes as Ray tasks (1 CPU each) on "
                   "the Ray cluster at ADDRESS ('auto': the one running on this machine or at RAY_ADDRESS; "
                   "'local': start one on this machine); needs pip install 'rosebot[ray]'")
    p.add_argument("--json", required=True, help="output JSON (the aggregate and one row per episode); a .png "
                   "plot of lateral errors is written beside it")
    p.add_argument("--runs", default=None, help="folder of the episodes' own outputs (default: JSON's name + "
                   "_episodes); finished episodes there are kept and skipped")
    p.add_argument("--rules", default=None, help="rule-set TOML file (default: the shipped default)")
    p.add_argument("--env", default=None, help="one garden for every episode (default: the four in turn)")
    p.add_argument("--oracle-vision", action="store_true", help="ground-truth plant model (control and rules alone)")
    p.add_argument("--max-cuts", type=positive_int, default=8, help="most cuts per episode")
    p.add_argument("--video", action="store_true", help="also write each episode's video")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_evaluate)
