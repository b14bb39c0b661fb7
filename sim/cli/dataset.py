"""``rosebot dataset make|check|show``: the command group of :mod:`rosebot.sim.datasets`."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rosebot.sim.cli.checks import check_output_dir, check_output_file, positive_int, seed
from rosebot.sim.errors import SimError

__all__ = ["register"]


def _envs(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    return tuple(e.strip() for e in text.split(",") if e.strip())


def _cmd_make(args: argparse.Namespace) -> int:
    from rosebot.sim.datasets import DATASET_ENVIRONMENTS, DatasetConfig, make_dataset

    size = {} if args.width is None and args.height is None else {"width": args.width, "height": args.height}
    if args.distance is not None:
        lo, hi = args.distance
        if not lo < hi:
            raise SimError(f"--distance MIN MAX: MIN must be below MAX, got {lo:g} {hi:g}")
        size["distance_range"] = (lo, hi)
    size["cutter"] = not args.no_cutter
    size["msaa"] = args.msaa
    size["season"] = args.season
    size["wind"] = args.wind
    cfg = DatasetConfig(plants=args.plants, views=args.views, seed=args.seed,
                        envs=_envs(args.envs) or DATASET_ENVIRONMENTS, randomize=not args.no_randomize, **size)
    check_output_dir(args.out)
    t0 = time.perf_counter()
    found = []

    def log(line: str) -> None:
        found.append(line)
        print(f"found: {line}")

    manifest = make_dataset(args.out, cfg, workers=args.workers, progress=not args.quiet, log=log)
    dt = time.perf_counter() - t0
    n = len(manifest["samples"])
    repaired = f", {len(found)} problem(s) found: see above" if found else ""
    print(f"dataset: {n} samples in {args.out} ({dt:.1f} s this run{repaired}, folds {manifest['folds']})")
    from rosebot.sim.episodes.report import season_label, season_order

    seasons = [season_label(p["season"]) for p in manifest["plants"]]
    print("by season: " + ", ".join(f"{name} {seasons.count(name)} plant{'s' if seasons.count(name) != 1 else ''}"
                                    for name in sorted(set(seasons), key=season_order)))
    return 0


def _dataset_dir(path: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise SimError(f"dir {path!r} does not exist")
    if not p.is_dir():
        raise SimError(f"dir {path!r} is a file; expected a dataset folder")
    return p


def _cmd_check(args: argparse.Namespace) -> int:
    from rosebot.sim.datasets import check_dataset

    problems = check_dataset(_dataset_dir(args.dir), progress=not args.quiet)
    for p in problems:
        print(p)
    if problems:
        print(f"dataset {args.dir}: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print(f"dataset {args.dir}: whole")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from rosebot.sim.datasets import contact_sheet
    from rosebot.vision.dataset_io import load_manifest, write_rgb

    root = _dataset_dir(args.dir)
    if Path(args.out).suffix.lower() != ".png":
        raise SimError(f"--out {args.out!r} must end in .png")
    samples = load_manifest(root).get("samples")
    if not isinstance(samples, list) or not samples:
        raise SimError(f"dir {args.dir!r}: the manifest lists no samples (see `rosebot dataset check`)")
    if not 0 <= args.index < len(samples):
        raise SimError(f"--index {args.index} is out of range: the dataset has {len(samples)} samples, "
                       f"0 to {len(samples) - 1}")
    check_output_file(args.out, "--out", (".png",))
    sheet = contact_sheet(root, args.index)
    write_rgb(args.out, sheet)
    print(args.out)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``dataset`` command group (make, check, show) to ``sub``."""
    from rosebot.sim.cli.choices import environment_names, season_arg, season_help

    p = sub.add_parser("dataset", help="make, check or look at the synthetic stereo dataset")
    ds = p.add_subparsers(dest="dataset_command", metavar="ACTION")
    ds.required = True
    m = ds.add_parser("make", help="render plants x views stereo samples with full ground truth (resumable)")
    m.add_argument("--out", required=True,
                   help="dataset folder (created; an interrupted run resumes, a damaged one is repaired)")
    m.add_argument("--plants", type=positive_int, default=36, help="number of bushes (default 36, as S-ROSeS)")
    m.add_argument("--views", type=positive_int, default=160, help="views per bush (default 160, as S-ROSeS)")
    m.add_argument("--seed", type=seed, default=0, help="dataset seed (same seed: byte-identical files)")
    m.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
    m.add_argument("--envs", default=None,
                   help=f"comma-separated environments of {environment_names()} (default: all four)")
    m.add_argument("--season", type=season_arg, default=None, help=season_help() + "; the params record it, the "
                   "manifest each plant's and stats.json's per_season the samples by season")
    m.add_argument("--width", type=positive_int, default=None, help="image width in px (default: the camera's 720)")
    m.add_argument("--height", type=positive_int, default=None, help="image height in px (default: the camera's 480)")
    m.add_argument("--no-randomize", action="store_true", help="no light/colour/camera randomisation")
    m.add_argument("--no-cutter", action="store_true", help="leave the cutter's jaws out of the views")
    m.add_argument("--msaa", type=int, default=0,
                   help="multisamples a pixel of the RGB images: 0 (default), 2, 4 or 8 (4 keeps 1-2 px branches "
                        "whole, labels and depth stay exact; slower, see rosebot bench render.stereo_pair_msaa4)")
    m.add_argument("--wind", type=float, default=0.0, metavar="SPEED",
                   help="mean wind speed in m/s, 0-12 (default 0: still air): every bush is drawn bent as 2 s of a "
                        "seeded gusting wind leave its compliant wood; labels, depth and plants/*.json are the bent "
                        "bush, whose params record the wind")
    m.add_argument("--distance", type=float, nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="camera-to-target view distances in m (default 0.18 0.7: the robot's cutting range "
                        "0.18-0.35 and survey range 0.4-0.7)")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    m.set_defaults(func=_cmd_make)
    c = ds.add_parser("check", help="verify a dataset (every file's sha256, every manifest entry); name every "
                                    "problem (exit 1 if any)")
    c.add_argument("dir", help="dataset folder")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_check)
    s = ds.add_parser("show", help="write a contact sheet PNG of one sample")
    s.add_argument("dir", help="dataset folder")
    s.add_argument("--index", type=int, default=0, help="sample index in the manifest (default 0)")
    s.add_argument("--out", required=True, help="PNG to write")
    s.set_defaults(func=_cmd_show)
