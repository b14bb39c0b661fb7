"""``rosebot plant export``: a run's rose bush as OBJ, GLB or PLY (one object per branch) with its skeleton JSON."""

from __future__ import annotations

import argparse
import json

from rosebot.sim.cli.checks import check_output_file, seed

__all__ = ["register"]


def _season(text: str) -> str | float:
    """Return a season name, or a foliage fraction when ``text`` is a number (checked by the generator)."""
    try:
        return float(text)
    except ValueError:
        return text


def _cmd_export(args: argparse.Namespace) -> int:
    from rosebot.sim.seeds import run_seeds
    from rosebot.sim.world.plant_export import EXPORT_SUFFIXES, export_plant
    from rosebot.sim.world.plant_generator import generate_plant, season_foliage

    if args.season is not None:
        season_foliage(args.season)  # a bad season is refused before anything is written
    out = check_output_file(args.out, "--out", EXPORT_SUFFIXES)
    skeleton = generate_plant(run_seeds(args.seed).rng("plant"), season=args.season)
    paths = export_plant(skeleton, out)
    summary = {"seed": args.seed, "season": skeleton.params["season"], "height_m": round(skeleton.height, 4),
               "branches": len(skeleton.branches), "leaves": len(skeleton.leaves),
               "flowers": len(skeleton.flowers), "files": [str(p) for p in paths]}
    print(json.dumps(summary, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``plant`` command group (``plant export``) to ``sub``."""
    p = sub.add_parser("plant", help="export a run's rose bush as a mesh (OBJ, GLB or PLY) with its skeleton JSON")
    ps = p.add_subparsers(dest="plant_command", metavar="ACTION")
    ps.required = True
    e = ps.add_parser("export", help="write the bush of run seed S: one object per branch, and FILE.json beside it")
    e.add_argument("--seed", type=seed, default=0, help="run seed: the same bush as `rosebot render --seed S`")
    e.add_argument("--season", type=_season, default=None,
                   help="winter, spring, summer or autumn, or a foliage fraction 0..1 (default: the seed's own)")
    e.add_argument("--out", required=True, help="mesh file to write: .obj, .glb or .ply")
    e.set_defaults(func=_cmd_export)
