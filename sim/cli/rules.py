"""``rosebot rules``: ``check`` a rule set's cuts on what the robot sees against the ground truth; ``list`` the rules.

``rosebot rules check FILE [--import PY] [--plants N] [--seed S] [--season NAME] [--min-f1 X] [--json OUT]
[--pictures DIR] [--oracle] [--plant-model {per-view,volumetric}]`` (see :mod:`rosebot.sim.episodes.rules_check`;
with vision it also prints how good the plant model is). Exit codes: 0 the overall F1 is at least
``--min-f1`` and no rule raised; 2 bad input (one line, before any work); ``EXIT_INCOMPLETE`` (3) the
agreement is below the threshold, a rule raised or a survey failed: which rule disagreed (or raised) on
which plant is printed, with the picture of that plant.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
from pathlib import Path

from rosebot.sim.cli.checks import check_output_dir, check_output_file, positive_int, seed

__all__ = ["fraction", "import_rules", "register"]

PROG = "rosebot rules check"


def fraction(text: str) -> float:
    """Return ``text`` as a number in [0, 1] (an argparse type)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return v


def import_rules(spec: str) -> str:
    """Return the module name after importing ``spec`` (a .py file or a module name), which registers its rules.

    A file's folder goes on ``sys.path`` (so it may import its neighbours); a file imported before (same path)
    is not run again. Raises SimError (one line) when it cannot be imported or calls ``sys.exit``.
    """
    from rosebot.sim.errors import SimError

    path = Path(spec)
    if spec.endswith(".py") or path.is_file():
        if not path.is_file():
            raise SimError(f"--import {spec!r}: no such file")
        path = path.resolve()
        name = path.stem
        have = sys.modules.get(name)
        if have is not None:
            if Path(getattr(have, "__file__", "") or "").resolve() == path:
                return name
            raise SimError(f"--import {spec!r}: a module named {name!r} is already loaded from "
                           f"{getattr(have, '__file__', None)!r}; rename the file")
        folder = str(path.parent)
        if folder not in sys.path:
            sys.path.insert(0, folder)
        module_spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[name] = module
        try:
            module_spec.loader.exec_module(module)
        except SystemExit as e:  # sys.exit() in the author's module: not rosebot's exit code
            del sys.modules[name]
            raise SimError(f"--import {spec!r}: importing it called sys.exit({e.code!r})") from None
        except Exception as e:  # noqa: BLE001 - the author's module: one line, exit 2
            del sys.modules[name]
            raise SimError(f"--import {spec!r}: importing it raised {type(e).__name__}: {e}") from None
        return name
    try:
        importlib.import_module(spec)
    except SystemExit as e:
        sys.modules.pop(spec, None)
        raise SimError(f"--import {spec!r}: importing it as a module called sys.exit({e.code!r})") from None
    except Exception as e:  # noqa: BLE001
        raise SimError(f"--import {spec!r}: not a .py file, and importing it as a module raised "
                       f"{type(e).__name__}: {e}") from None
    return spec


def _load(args: argparse.Namespace):
    from rosebot.pruning import PruningError, load_rule_set

    for spec in args.imports:
        import_rules(spec)
    try:
        return load_rule_set(args.file)
    except PruningError as e:
        if "no rule named" in str(e) and not args.imports:
            raise PruningError(f"{e} (a rule of your own? load its module with --import FILE.py)") from None
        raise


def _cmd_check(args: argparse.Namespace) -> int:
    from rosebot.sim.cli import EXIT_BAD_INPUT, EXIT_INCOMPLETE, LAYER_ERRORS

    existed = True
    try:
        from rosebot.sim.errors import SimError

        if not 1 <= args.survey_views <= 5:
            raise SimError(f"--survey-views must be 1..5, got {args.survey_views}")
        if args.season is not None:
            from rosebot.sim.world.plant_generator import season_foliage

            season_foliage(args.season)  # before any folder is made
        rule_set = _load(args)
        out = check_output_file(args.json, "--json", (".json",)) if args.json is not None else None
        if args.no_pictures:
            pictures = None
        else:
            default = out.with_name(out.stem + "_pictures") if out is not None else Path("rules_check_pictures")
            wanted = args.pictures if args.pictures is not None else default  # "" is refused by the check
            existed = bool(str(wanted).strip()) and Path(wanted).exists()
            pictures = check_output_dir(wanted, "--pictures")
    except LAYER_ERRORS as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from rosebot.sim.episodes.rules_check import check_rules, rules_table

    mode = "oracle: the ground truth in the world frame" if args.oracle else \
        f"vision: {args.survey_views} survey views fused ({args.plant_model})"
    season = "each bush's own season" if args.season is None else f"season {args.season}"
    print(f"{PROG}: rule set {rule_set.name!r} ({args.file}) on {args.plants} plant(s), seeds {args.seed}.."
          f"{args.seed + args.plants - 1}, {season}, {mode}")
    report = check_rules(rule_set, args.plants, args.seed, oracle=args.oracle, min_f1=args.min_f1,
                         pictures=pictures, survey_views=args.survey_views, season=args.season,
                         plant_model=args.plant_model)
    if pictures is not None and not existed and not any(pictures.iterdir()):
        pictures.rmdir()  # nothing to show: leave no empty folder behind
    print(rules_table(report))
    o = report["overall"]
    verdict = "ok" if report["ok"] else "FAILED"
    print(f"overall: precision {o['precision']:.2f}, recall {o['recall']:.2f}, F1 {o['f1']:.2f} "
          f"(min {args.min_f1:.2f}); {len(report['errors'])} rule errors; {report['wall_s']:.1f} s: {verdict}" if o
          else f"overall: no rule ran on any plant; {verdict}")
    if out is not None:
        out.write_text(json.dumps(report, indent=2))
        print(f"wrote {out}")
    if report["ok"]:
        return 0
    for e in report["errors"]:
        print(f"{PROG}: rule {e['rule']!r} raised on plant {e['plant']} (seed {e['seed']}), on the {e['model']}: "
              f"{e['error']} [{e['where']}]", file=sys.stderr)
    for p in report["problems"]:
        print(f"{PROG}: survey failed: {p}", file=sys.stderr)
    if o is not None and o["f1"] < args.min_f1:
        bad = [d for d in report["disagreements"] if d["below_min_f1"]] or report["disagreements"]
        for d in bad:
            print(f"{PROG}: rule {d['rule']!r} disagrees on plant {d['plant']} (seed {d['seed']}): F1 {d['f1']:.2f} "
                  f"(precision {d['precision']:.2f}, recall {d['recall']:.2f}: {d['matched']} of {d['chosen']} cuts "
                  f"on the plant model match the ground truth's {d['truth']})"
                  + (f"; the plant model lacks {', '.join(d['missing_features'])}" if d["missing_features"] else "")
                  + (f"; picture {d['picture']}" if d["picture"] else ""), file=sys.stderr)
        print(f"{PROG}: overall F1 {o['f1']:.2f} is below --min-f1 {args.min_f1:.2f}", file=sys.stderr)
    return EXIT_INCOMPLETE


def _cmd_list(args: argparse.Namespace) -> int:
    from rosebot.pruning import RULES, get_rule

    for spec in args.imports:
        import_rules(spec)
    get_rule("height_limit")  # registers the built-in rules
    for name in sorted(RULES):
        spec = RULES[name]
        needs = f" needs {', '.join(sorted(spec.needs))};" if spec.needs else ""
        params = ", ".join(f"{k}={v!r}" for k, v in spec.defaults.items()) or "no parameters"
        print(f"{name}:{needs} {params}\n    {spec.doc}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``rules`` sub-command (``check``, ``list``) to ``sub``."""
    from rosebot.sim.cli.choices import season_arg, season_help
    from rosebot.sim.episodes.model_quality import PLANT_MODELS
    from rosebot.sim.episodes.rules_check import DEFAULT_MIN_F1

    p = sub.add_parser("rules", help="check a rule set against the ground truth on generated plants; list the rules")
    rsub = p.add_subparsers(dest="rules_command", metavar="SUBCOMMAND")
    rsub.required = True
    c = rsub.add_parser(
        "check", help="run a rule set on N generated plants through vision and on their ground truth; compare",
        description="Exit codes: 0 overall F1 >= --min-f1 and no rule raised; 2 bad input; 3 agreement below "
                    "--min-f1, a rule raised or a survey failed (each named, with a picture of the plant).")
    c.add_argument("file", metavar="FILE", help="rule-set TOML file (e.g. assets/rules/default.toml)")
    c.add_argument("--import", dest="imports", action="append", default=[], metavar="PY",
                   help="a .py file (or module) to import first: it registers the rules FILE names (repeatable)")
    c.add_argument("--plants", type=positive_int, default=4, help="number of generated plants (default 4)")
    c.add_argument("--seed", type=seed, default=0, help="first plant seed (plants use seeds S..S+N-1)")
    c.add_argument("--season", type=season_arg, default=None, help=season_help() + "; the report's by_season "
                   "gives the figures per season")
    c.add_argument("--min-f1", type=fraction, default=DEFAULT_MIN_F1,
                   help=f"least overall F1 to pass, in [0, 1] (default {DEFAULT_MIN_F1})")
    c.add_argument("--json", default=None, metavar="OUT", help="write the report as JSON")
    c.add_argument("--pictures", default=None, metavar="DIR", help="folder of a picture per plant where a rule "
                   "disagrees (default: OUT's name + _pictures beside --json, else ./rules_check_pictures)")
    c.add_argument("--no-pictures", action="store_true", help="draw no pictures")
    c.add_argument("--oracle", action="store_true", help="sanity mode: the plant model is the ground truth itself, "
                   "moved to the world frame and turned; a rule that does not depend on the frame agrees at F1 1.0")
    c.add_argument("--survey-views", type=positive_int, default=3, help="survey viewpoints per plant (1-5, default 3)")
    c.add_argument("--plant-model", choices=PLANT_MODELS, default="per-view",
                   help="how the survey's views become the plant model: per-view (each view's reconstruction, "
                        "fused; default) or volumetric (masks and stereo depth fused in a voxel grid, then a 3D "
                        "skeleton)")
    c.set_defaults(func=_cmd_check)
    ls = rsub.add_parser("list", help="list the registered rules, their needs and parameters")
    ls.add_argument("--import", dest="imports", action="append", default=[], metavar="PY",
                    help="a .py file (or module) registering more rules (repeatable)")
    ls.set_defaults(func=_cmd_list)
