"""``rosebot localise``: the close look measured on its own, over seeded trials (resumable, in parallel).

See :mod:`rosebot.sim.episodes.localise`. Exit codes: 0 done; 2 bad input (one line, before any output);
130 interrupted (Ctrl-C: finished trials are kept in ``--runs`` and the same command resumes). The JSON is
written whole or not at all.
"""

from __future__ import annotations

import argparse
import sys

from rosebot.sim.cli.checks import check_output_dir, check_output_file, positive_int, seed

__all__ = ["STAGE_NAMES", "register", "summary_lines"]

#: The stages ``--without`` switches off (:data:`rosebot.sim.episodes.localise.ABLATIONS` and the wrist roll; kept
#: here so that building the parser imports no MuJoCo).
STAGE_NAMES = ("close", "find_radius", "roll", "stereo", "subpixel", "sweep")


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def _mm(q) -> str:
    return "-" if q is None else f"{1000 * q['median']:.1f} / {1000 * q['p90']:.1f}"


def summary_lines(s: dict) -> list[str]:
    """Return the summary as text lines: the rates, the errors (median / p90, mm) and each breakdown."""
    lines = [f"{s['trials_looked']} looks of {s['trials_run']} trials: found {_pct(s['found_rate'])}, "
             f"within tolerance {_pct(s['within_tolerance_rate'])} of found; lateral error median / p90 "
             f"{_mm(s['lateral_m'])} mm (across the jaws {_mm(s['across_jaws_m'])}, along the approach "
             f"{_mm(s['along_approach_m'])}, along the branch {_mm(s['along_m'])})"]
    head = f"  {'':<22}{'looks':>6}{'found':>8}{'within':>8}{'lateral mm (med/p90)':>24}"
    for name in ("by_season", "by_garden", "by_diameter", "by_distance", "stages_off"):
        lines.append(f"{name.replace('_', ' ')}:")
        lines.append(head)
        for k, x in s[name].items():
            label = f"without {k}" if name == "stages_off" else k
            lines.append(f"  {label:<22}{x['trials']:>6}{_pct(x['found_rate']):>8}{_pct(x['within_tolerance_rate']):>8}"
                         f"{_mm(x['lateral_m']):>24}")
    w, t = s["wall_s_per_look"], s["sim_s_per_look"]
    if w is not None:
        lines.append(f"a look: {s['views_per_look']:.1f} views, wall {w['median']:.2f} s median ({w['p90']:.2f} p90), "
                     f"sim {t['median']:.2f} s median ({t['p90']:.2f} p90, {t['max']:.2f} max)")
    if s["skipped"]:
        lines.append(f"{len(s['skipped'])} trials did not look: " + "; ".join(
            f"seed {x['seed']}: {x['why']}" for x in s["skipped"][:5]) + (" ..." if len(s["skipped"]) > 5 else ""))
    return lines


def _cmd_localise(args: argparse.Namespace) -> int:
    from rosebot.sim.episodes.localise import LocaliseSettings, localise_trials
    from rosebot.sim.errors import SimError
    from rosebot.sim.files import write_json

    if args.seed + args.trials - 1 >= 2**63:
        raise SimError(f"--seed {args.seed} --trials {args.trials} runs past the last seed 2**63 - 1")
    settings = LocaliseSettings(offset_m=args.offset_m, season=args.season, oracle_mask=args.oracle_mask,
                                without=tuple(args.without or ()), precision=args.precision)
    out = check_output_file(args.json, "--json", (".json",))
    runs = check_output_dir(args.runs if args.runs is not None else out.with_name(out.stem + "_trials"), "--runs")
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=args.trials, desc="rosebot localise", unit="trial", file=sys.stderr)

    def progress(s: int, rec: dict) -> None:
        if bar is not None:
            r = rec.get("result", {})
            bar.set_postfix_str(f"seed {s}: " + ("no look" if not r else "found" if r.get("found") else "not found"))
            bar.update(1)

    try:
        summary = localise_trials(settings, args.trials, args.seed, runs, workers=args.workers, progress=progress)
    except KeyboardInterrupt as e:
        from rosebot.sim.cli import interrupted_by, interrupted_code

        print(f"rosebot localise: interrupted ({interrupted_by(e)}): the finished trials are kept in {runs}; the same "
              "command resumes", file=sys.stderr)
        return interrupted_code(e)
    finally:
        if bar is not None:
            bar.close()
    summary["command"] = args.command_line
    write_json(out, summary, indent=1)
    print("\n".join(summary_lines(summary)))
    print(f"wrote {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``localise`` sub-command to ``sub``."""
    from rosebot.sim.cli.choices import season_arg, season_help

    p = sub.add_parser("localise", help="measure the close look alone: find a displaced cut point again, N trials")
    p.add_argument("--trials", type=positive_int, required=True, help="number of trials (seeds S..S+N-1: a bush "
                   "each, the four gardens in turn)")
    p.add_argument("--seed", type=seed, default=0, help="first seed")
    p.add_argument("--offset-m", type=float, default=0.02, help="the survey's error stood for: the cut point is "
                   "moved by up to this much (m, uniform in the ball; default 0.02)")
    p.add_argument("--season", type=season_arg, default=None, help=season_help())
    p.add_argument("--oracle-mask", action="store_true", help="the true segmentation instead of the network's (the "
                   "geometry's share of the error alone)")
    p.add_argument("--without", action="append", choices=STAGE_NAMES, default=None,
                   help="switch a stage off in the looks themselves (repeatable); every trial also reports each "
                        "vision stage switched off on its own views")
    p.add_argument("--precision", choices=("fp32", "auto", "bf16"), default="fp32",
                   help="the segmenter's arithmetic (fp32: the same on every CPU)")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel processes (default 1)")
    p.add_argument("--json", required=True, help="output JSON: the summary (per-trial records are in --runs)")
    p.add_argument("--runs", default=None, help="folder of the trials' records (default: JSON's name + _trials); "
                   "finished trials there are kept and skipped")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_localise)
