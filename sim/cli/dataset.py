"""``rosebot dataset make|check|show``: the command group of :mod:`rosebot.sim.datasets`."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["register"]


def _envs(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    return tuple(e.strip() for e in text.split(",") if e.strip())


def _cmd_make(args: argparse.Namespace) -> int:
    from rosebot.sim.datasets import DATASET_ENVIRONMENTS, DatasetConfig, make_dataset

    size = {} if args.width is None and args.height is None else {"width": args.width, "height": args.height}
    if args.distance is not None:
        size["distance_range"] = tuple(args.distance)
    size["cutter"] = not args.no_cutter
    cfg = DatasetConfig(plants=args.plants, views=args.views, seed=args.seed,
                        envs=_envs(args.envs) or DATASET_ENVIRONMENTS, randomize=not args.no_randomize, **size)
    t0 = time.perf_counter()
    manifest = make_dataset(args.out, cfg, workers=args.workers, progress=not args.quiet)
    dt = time.perf_counter() - t0
    n = len(manifest["samples"])
    print(f"dataset: {n} samples in {args.out} ({dt:.1f} s this run, folds {manifest['folds']})")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from rosebot.sim.datasets import check_dataset

    problems = check_dataset(args.dir, progress=not args.quiet)
    for p in problems:
        print(p)
    if problems:
        print(f"dataset {args.dir}: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print(f"dataset {args.dir}: whole")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from rosebot.sim.datasets import contact_sheet
    from rosebot.vision.dataset_io import write_rgb

    sheet = contact_sheet(args.dir, args.index)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_rgb(args.out, sheet)
    print(args.out)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``dataset`` command group (make, check, show) to ``sub``."""
    p = sub.add_parser("dataset", help="make, check or look at the synthetic stereo dataset")
    ds = p.add_subparsers(dest="dataset_command", metavar="ACTION")
    ds.required = True
    m = ds.add_parser("make", help="render plants x views stereo samples with full ground truth (resumable)")
    m.add_argument("--out", required=True, help="dataset folder (created; an interrupted run resumes)")
    m.add_argument("--plants", type=int, default=36, help="number of bushes (default 36, as S-ROSeS)")
    m.add_argument("--views", type=int, default=160, help="views per bush (default 160, as S-ROSeS)")
    m.add_argument("--seed", type=int, default=0, help="dataset seed (same seed: byte-identical files)")
    m.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    m.add_argument("--envs", default=None, help="comma-separated environments (default: all four)")
    m.add_argument("--width", type=int, default=None, help="image width in px (default: the camera's 720)")
    m.add_argument("--height", type=int, default=None, help="image height in px (default: the camera's 480)")
    m.add_argument("--no-randomize", action="store_true", help="no light/colour/camera randomisation")
    m.add_argument("--no-cutter", action="store_true", help="leave the cutter's jaws out of the views")
    m.add_argument("--distance", type=float, nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="camera-to-target view distances in m (default 0.25 1.2; the robot works at 0.2-0.5)")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    m.set_defaults(func=_cmd_make)
    c = ds.add_parser("check", help="verify a dataset; name every missing or corrupt file (exit 1 if any)")
    c.add_argument("dir", help="dataset folder")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_check)
    s = ds.add_parser("show", help="write a contact sheet PNG of one sample")
    s.add_argument("dir", help="dataset folder")
    s.add_argument("--index", type=int, default=0, help="sample index in the manifest (default 0)")
    s.add_argument("--out", required=True, help="PNG to write")
    s.set_defaults(func=_cmd_show)
