"""``rosebot render``: one seeded wrist stereo capture written to a folder (see :mod:`rosebot.sim.render.capture`)."""

from __future__ import annotations

import argparse
import json

import numpy as np

from rosebot.sim.cli.checks import check_output_dir, positive_int, seed

__all__ = ["register"]


def _cmd_render(args: argparse.Namespace) -> int:
    from rosebot.sim.errors import SimError, check_choice
    from rosebot.sim.render.capture import render_capture, write_capture
    from rosebot.sim.world.environments import ENVIRONMENTS

    if args.env is not None:
        check_choice("--env", args.env, ENVIRONMENTS)
    if (args.width is None) != (args.height is None):
        raise SimError(f"--width and --height go together, got {args.width} x {args.height}")
    out = check_output_dir(args.out)
    scene, frame, overview = render_capture(args.seed, args.env, args.width, args.height)
    paths = write_capture(out, frame, overview)
    finite = np.isfinite(frame.depth)
    summary = {
        "seed": args.seed,
        "env": scene.env,
        "image": [frame.camera.width, frame.camera.height],
        "branch_pixels": int((frame.segmentation > 0).sum()),
        "depth_range_m": [float(frame.depth[finite].min()), float(frame.depth[finite].max())] if finite.any() else None,
        "files": [p.name for p in paths],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``render`` sub-command to ``sub``."""
    from rosebot.sim.cli.choices import default_environment, environment_names

    p = sub.add_parser("render", help="render one wrist stereo capture (left/right, depth, segmentation, camera)")
    p.add_argument("--seed", type=seed, default=0, help="scene seed (plant, environment randomisation)")
    p.add_argument("--env", default=None,
                   help=f"environment: {environment_names()} (default: {default_environment()})")
    p.add_argument("--width", type=positive_int, default=None, help="image width in px (default: the camera's 720)")
    p.add_argument("--height", type=positive_int, default=None, help="image height in px (default: the camera's 480)")
    p.add_argument("--out", default="runs/render", help="output folder")
    p.set_defaults(func=_cmd_render)
