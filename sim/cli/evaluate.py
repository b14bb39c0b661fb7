"""``rosebot evaluate``: episodes on consecutive seeds in parallel processes or on Ray, resumable.

See :mod:`rosebot.sim.episodes.evaluate`; ``--ray`` needs the optional extra (``pip install 'rosebot[ray]'``).
Exit codes: 0 done; 2 bad input (a seed range past 2**63 - 1, an unreachable ``--ray`` address, a folder of
another evaluation: one line, before any output); 130 interrupted (Ctrl-C: finished episodes are kept and
the same command resumes); 3 with ``--rerun`` when a resumed seed that ran without it has no replay. The JSON
is written whole or not at all.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rosebot.sim.cli.checks import check_output_dir, check_output_file, positive_int, seed, wind_speed

__all__ = ["register", "season_table"]


def season_table(by_season: dict[str, dict]) -> str:
    """Return the summary's ``by_season`` as a text table: a row per season of the aggregate's main figures."""
    head = (f"{'season':<10}{'episodes':>9}{'chosen':>8}{'attempted':>10}{'within tol':>11}{'% of att.':>10}"
            f"{'rule F1':>8}")
    rows = [head]
    for name, x in by_season.items():
        f1 = "-" if x["rule_f1"] is None else f"{x['rule_f1']:.2f}"
        rows.append(f"{name:<10}{x['episodes']:>9}{x['cuts_planned']:>8}{x['cuts_attempted']:>10}"
                    f"{x['cuts_within_tolerance']:>11}{x['within_tolerance_rate']:>10.0%}{f1:>8}")
    return "\n".join(rows)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from rosebot.control.cutter import load_cutter_geometry
    from rosebot.sim.episodes.episode import EpisodeConfig
    from rosebot.sim.episodes.evaluate import check_ray_address, evaluate, require_ray
    from rosebot.sim.episodes.pictures import evaluation_picture
    from rosebot.sim.errors import SimError
    from rosebot.sim.files import write_json

    if args.seed + args.episodes - 1 >= 2**63:  # before any output is made, as are the checks below
        raise SimError(f"--seed {args.seed} --episodes {args.episodes} runs past the last seed 2**63 - 1; at most "
                       f"{2**63 - args.seed} episodes from this seed")
    if args.ray is not None and not require_ray().is_initialized():
        check_ray_address(args.ray)  # one line within seconds, not Ray's minutes of retries
    if args.rules is not None:
        from rosebot.pruning import load_rule_set

        load_rule_set(args.rules)
    config = EpisodeConfig(seed=args.seed, rules=args.rules, env=args.env, season=args.season,
                           oracle_vision=args.oracle_vision, max_cuts=args.max_cuts, video=args.video,
                           precision=args.precision, plant_model=args.plant_model, wood=args.wood, wind_mps=args.wind)
    replay = None
    if args.rerun is not None:
        from rosebot.sim.episodes.replay import require_rerun

        require_rerun()  # before any output is made
        replay = check_output_file(args.rerun, "--rerun", (".rrd",))
    out = check_output_file(args.json, "--json", (".json",))
    runs = check_output_dir(args.runs if args.runs is not None else out.with_name(out.stem + "_episodes"), "--runs")
    try:
        result = evaluate(config, args.episodes, runs, workers=args.workers, progress=not args.quiet,
                          ray_address=args.ray, rerun=replay)
    except KeyboardInterrupt as e:
        from rosebot.sim.cli import interrupted_by, interrupted_code

        print(f"rosebot evaluate: interrupted ({interrupted_by(e)}): the finished episodes are kept in {runs}; "
              "the same command resumes (an interrupted episode left no report and runs again)", file=sys.stderr)
        return interrupted_code(e)
    plot = evaluation_picture([json.loads((Path(e["folder"]) / "report.json").read_text())
                               for e in result["episodes"]], out.with_suffix(".png"),
                              load_cutter_geometry().jaw_opening_m)
    result["plot"] = str(plot)
    write_json(out, result)  # whole or not at all
    s = result["summary"]
    print(f"{s['episodes']} episodes: {s['cuts_planned']} cuts chosen, {s['cuts_attempted']} attempted "
          f"({s['attempted_rate']:.0%}), {s['cuts_within_tolerance']} within tolerance "
          f"({s['within_tolerance_rate']:.0%} of attempted); rules vs ground truth: precision "
          f"{s['rule_precision']:.2f}, recall {s['rule_recall']:.2f}; physics instabilities "
          f"{s['physics_instabilities']}; wrote {out} and {plot}")
    b = result["cut_breakdown"]
    lost = b["lost_from_view_with_branch_rate"]
    print(f"close look: {b['within_tolerance']} of {b['attempted']} attempted cuts within tolerance; not attempted: "
          + (", ".join(f"{k} {v}" for k, v in b["not_attempted"].items()) or "none")
          + ("" if lost is None else f"; lost from view with the branch there: {lost:.0%} of chosen cuts"))
    print(season_table(s["by_season"]))
    if replay is not None:
        r = result["rerun"]
        if r["file"]:
            print(f"3D replay: {len(r['seeds'])} episodes, one recording each, in {r['file']} (rerun {r['file']})")
        if r["seeds_without_replay"]:  # less than asked: exit 3
            from rosebot.sim.cli import EXIT_INCOMPLETE

            print(f"rosebot evaluate: no replay of seeds {r['seeds_without_replay']}: finished before without "
                  "--rerun (run them in a new --runs folder to record them)", file=sys.stderr)
            return EXIT_INCOMPLETE
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``evaluate`` sub-command to ``sub``."""
    from rosebot.sim.cli.choices import environment_names, season_arg, season_help
    from rosebot.sim.episodes.model_quality import PLANT_MODELS

    p = sub.add_parser("evaluate", help="run episodes on seeds S..S+N-1 in parallel and aggregate their reports")
    p.add_argument("--episodes", type=positive_int, required=True, help="number of episodes (seeds S..S+N-1)")
    p.add_argument("--seed", type=seed, default=0, help="first seed")
    p.add_argument("--workers", type=positive_int, default=None, help="parallel processes (default 1); with --ray "
                   "the most episodes at once (default: as many as the Ray instance's CPUs allow), and with --ray "
                   "local also the CPU count of the instance it starts (default: all of this machine's)")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="run the episodes as Ray tasks (1 CPU each) on "
                   "the Ray cluster at ADDRESS ('auto': the one running on this machine or at RAY_ADDRESS; "
                   "'local': start one on this machine); needs pip install 'rosebot[ray]'")
    p.add_argument("--precision", choices=("fp32", "auto", "bf16"), default="fp32",
                   help="the segmenter's arithmetic: fp32 (default) gives the same episode on every CPU; auto runs "
                        "bf16 where the CPU has AVX512-BF16 or AMX (faster there; masks and so episodes may differ)")
    p.add_argument("--json", required=True, help="output JSON (the aggregate and one row per episode); a .png "
                   "plot of lateral errors is written beside it")
    p.add_argument("--runs", default=None, help="folder of the episodes' own outputs (default: JSON's name + "
                   "_episodes); finished episodes there are kept and skipped")
    p.add_argument("--rules", default=None, help="rule-set TOML file (default: the shipped default)")
    p.add_argument("--env", default=None, help=f"one garden for every episode: {environment_names()} "
                   "(default: the four in turn)")
    p.add_argument("--season", type=season_arg, default=None, help=season_help() + "; the summary's by_season "
                   "gives the figures per season")
    p.add_argument("--oracle-vision", action="store_true", help="ground-truth plant model (control and rules alone)")
    p.add_argument("--max-cuts", type=positive_int, default=8, help="most cuts per episode")
    p.add_argument("--wind", type=wind_speed, default=0.0, metavar="SPEED",
                   help="mean of a seeded gusting wind in m/s (0..12; needs --wood compliant; default 0: still air)")
    p.add_argument("--wood", choices=("rigid", "compliant"), default="rigid",
                   help="how the bush's wood is simulated: rigid static meshes (default) or compliant elastic chains "
                        "the arm may push aside where thin (each cut reports its plant_contact)")
    p.add_argument("--plant-model", choices=PLANT_MODELS, default="per-view",
                   help="how each survey's views become the plant model: per-view (default) or volumetric; the "
                        "summary's plant_model (and by_season's, by_garden's) says how good it was")
    p.add_argument("--video", action="store_true", help="also write each episode's video")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--rerun", default=None, metavar="FILE.rrd", help="also record each episode's 3D replay "
                   "(<runs>/seed_S/replay.rrd) and merge them into FILE.rrd, one recording per episode (exit 3 when "
                   "resumed seeds that ran without --rerun have none); needs pip install 'rosebot[rerun]'")
    p.set_defaults(func=_cmd_evaluate)
