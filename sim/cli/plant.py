"""``rosebot plant export``: a run's rose bush as GLB (y-up), OBJ (+ .mtl) or PLY, one object per branch, with its JSON.

Objects are named ``rose<seed>_branch<id>``, ``rose<seed>_leaves0``, ...; see :mod:`rosebot.sim.world.plant_export`.
"""

from __future__ import annotations

import argparse
import json

from rosebot.sim.cli.checks import seed

__all__ = ["register"]


def _cmd_export(args: argparse.Namespace) -> int:
    from rosebot.sim.seeds import run_seeds
    from rosebot.sim.world.plant_export import export_paths, export_plant
    from rosebot.sim.world.plant_generator import generate_plant, season_foliage

    if args.season is not None:
        season_foliage(args.season)  # a bad season is refused before anything is written
    out = export_paths(args.out, "--out")[0]  # the mesh, the .mtl and the .json beside it: checked, none written
    skeleton = generate_plant(run_seeds(args.seed).rng("plant"), season=args.season)
    name = f"rose{args.seed}"
    paths = export_plant(skeleton, out, name=name)
    summary = {"seed": args.seed, "name": name, "season": skeleton.params["season"],
               "height_m": round(skeleton.height, 4), "branches": len(skeleton.branches),
               "leaves": len(skeleton.leaves), "flowers": len(skeleton.flowers), "files": [str(p) for p in paths]}
    print(json.dumps(summary, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``plant`` command group (``plant export``) to ``sub``."""
    from rosebot.sim.cli.choices import season_arg, season_help

    p = sub.add_parser("plant", help="export a run's rose bush as a mesh (GLB, OBJ or PLY) with its skeleton JSON")
    ps = p.add_subparsers(dest="plant_command", metavar="ACTION")
    ps.required = True
    e = ps.add_parser("export", help="write the bush of run seed S: one object per branch (rose<S>_branch<id>), "
                       "FILE.json beside it (and FILE.mtl for OBJ)")
    e.add_argument("--seed", type=seed, default=0, help="run seed: the same bush as `rosebot render --seed S`")
    e.add_argument("--season", type=season_arg, default=None, help=season_help("the seed's own"))
    e.add_argument("--out", required=True, help="mesh file to write: .glb (y-up, PBR), .obj (y-up, with .mtl) or .ply "
                   "(plant frame, z up, face branch_id)")
    e.set_defaults(func=_cmd_export)
