"""``rosebot episode``: one closed-loop pruning episode (see :mod:`rosebot.sim.episodes.episode`).

Exits 0 when the episode did all it was asked on a stable simulation: every cut it tried (the rules' choices,
one at a time, until they want no more or ``--max-cuts`` were tried) was made within tolerance. Exits
``EXIT_INCOMPLETE`` (3) when it did less (a chosen cut not attempted, missed or severing another branch, the
sim-time budget spent with cuts still wanted) or the physics went unstable: report.json's ``shortfalls`` and
``problems`` say which, and so does stderr. 2 on bad input. 130 when interrupted (Ctrl-C): one line, and no
report.json (the video so far is closed).
"""

from __future__ import annotations

import argparse
import sys

from rosebot.sim.cli.checks import check_output_dir, check_output_file, positive_float, positive_int, seed, wind_speed

__all__ = ["register"]


def _cmd_episode(args: argparse.Namespace) -> int:
    from rosebot.sim.cli import EXIT_INCOMPLETE
    from rosebot.sim.episodes.episode import EpisodeConfig, run_episode

    if args.rules is not None:
        from rosebot.pruning import load_rule_set

        load_rule_set(args.rules)  # a malformed file is refused before the episode starts
    config = EpisodeConfig(seed=args.seed, rules=args.rules, env=args.env, season=args.season,
                           oracle_vision=args.oracle_vision, max_cuts=args.max_cuts, max_sim_s=args.max_sim_s,
                           survey_views=args.survey_views, video=not args.no_video, precision=args.precision,
                           plant_model=args.plant_model, wood=args.wood, wind_mps=args.wind)
    replay_path = None
    if args.rerun is not None:
        from rosebot.sim.episodes.replay import require_rerun

        require_rerun()  # before any output is made
        replay_path = check_output_file(args.rerun, "--rerun", (".rrd",))
    out = check_output_dir(args.out)
    observers = []
    if replay_path is not None:
        from rosebot.sim.episodes.replay import ReplayRecorder

        observers.append(ReplayRecorder(replay_path, f"episode-seed{args.seed}", f"rosebot episode seed {args.seed}"))
    try:
        report = run_episode(config, out, observers=observers)
    except KeyboardInterrupt as e:
        from rosebot.sim.cli import interrupted_by, interrupted_code

        print(f"rosebot episode: interrupted ({interrupted_by(e)}): no report.json written in {out}"
              + (f"; the replay up to then is in {replay_path}" if replay_path else ""), file=sys.stderr)
        return interrupted_code(e)
    finally:
        for o in observers:
            o.discard()  # only a recording the episode did not close (it failed before it began)
    print(f"wrote {out}/report.json" + ("" if args.no_video else f", {out}/episode.mp4") + f", {out}/plant.png"
          + (f", {replay_path}" if replay_path else ""))
    print(f"season: {report.season} ({'asked' if args.season is not None else 'drawn from the seed'})")
    if not report.ok:
        for p in report.problems:
            print(f"rosebot episode: failed: {p}", file=sys.stderr)
        for p in report.shortfalls:
            print(f"rosebot episode: did less than asked: {p}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``episode`` sub-command to ``sub``."""
    from rosebot.sim.cli.choices import environment_names, season_arg, season_help
    from rosebot.sim.episodes.model_quality import PLANT_MODELS

    p = sub.add_parser("episode", help="one closed-loop pruning episode: look, reconstruct, choose, cut, look again",
                       description="Exit codes: 0 every cut tried was made within tolerance; 2 bad input; 3 the "
                                   "episode did less than asked (a chosen cut not made within tolerance, the sim "
                                   "budget spent with cuts still wanted) or the physics went unstable (see "
                                   "report.json 'shortfalls' and 'problems'); 130 interrupted (Ctrl-C: no "
                                   "report.json is written).")
    p.add_argument("--seed", type=seed, default=0, help="episode seed (bush, garden, stand-off, order, planning)")
    p.add_argument("--rules", default=None, help="rule-set TOML file (default: the shipped assets/rules/default.toml)")
    p.add_argument("--env", default=None,
                   help=f"garden environment: {environment_names()} (default: the seed's turn of the four)")
    p.add_argument("--season", type=season_arg, default=None,
                   help=season_help("drawn from the seed") + "; report.json's season says which")
    p.add_argument("--oracle-vision", action="store_true",
                   help="use the ground-truth skeleton as the plant model (judges control and rules alone)")
    p.add_argument("--max-cuts", type=positive_int, default=8, help="most cuts to try (default 8)")
    p.add_argument("--max-sim-s", type=positive_float, default=400.0, help="simulated-time budget (s)")
    p.add_argument("--precision", choices=("fp32", "auto", "bf16"), default="fp32",
                   help="the segmenter's arithmetic: fp32 (default) gives the same episode on every CPU; auto runs "
                        "bf16 where the CPU has AVX512-BF16 or AMX (faster there; masks and so episodes may differ)")
    p.add_argument("--survey-views", type=positive_int, default=3, help="survey viewpoints (1-5, default 3)")
    p.add_argument("--wind", type=wind_speed, default=0.0, metavar="SPEED",
                   help="mean of a seeded gusting wind in m/s (0..12; needs --wood compliant; default 0: still air)")
    p.add_argument("--wood", choices=("rigid", "compliant"), default="rigid",
                   help="how the bush's wood is simulated: rigid static meshes (default) or compliant elastic chains "
                        "the arm may push aside where thin (each cut reports its plant_contact)")
    p.add_argument("--plant-model", choices=PLANT_MODELS, default="per-view",
                   help="how the survey's views become the plant model: per-view (each view's reconstruction, "
                        "fused; default) or volumetric (masks and stereo depth fused in a voxel grid, then a 3D "
                        "skeleton); report.json's plant_model says how good it was")
    p.add_argument("--no-video", action="store_true", help="skip episode.mp4")
    p.add_argument("--out", required=True, help="output folder: report.json, episode.mp4, plant.png, episode_log.json")
    p.add_argument("--rerun", default=None, metavar="FILE.rrd", help="also record a 3D replay over sim time (open "
                   "it with: rerun FILE.rrd); needs pip install 'rosebot[rerun]'")
    p.set_defaults(func=_cmd_episode)
