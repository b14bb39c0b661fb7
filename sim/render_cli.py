"""``rosebot render`` and ``rosebot demo``: one seeded wrist stereo capture written to a folder."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

__all__ = ["register", "render_capture", "write_capture"]


def _plants_for_seed(seed: int):
    """Return the plants of the default scene for ``seed``: one procedural rose bush at the default spot."""
    from rosebot.sim.plant import generate_plant
    from rosebot.sim.plant_mesh import plant_geometry

    skeleton = generate_plant(np.random.default_rng(seed))
    return [plant_geometry(skeleton)]


def render_capture(seed: int = 0, env: str | None = None, width: int | None = None, height: int | None = None):
    """Return (Scene, StereoFrame) of the default scene for ``seed`` seen by the wrist pair at HOME_Q."""
    from rosebot.sim.environments import DEFAULT_ENVIRONMENT
    from rosebot.sim.render import Renderer
    from rosebot.sim.scene import build_scene

    scene = build_scene(_plants_for_seed(seed), env=env or DEFAULT_ENVIRONMENT, seed=seed)
    with Renderer(scene, width=width, height=height) as renderer:
        frame = renderer.stereo()
        overview = renderer.view()
    return scene, frame, overview


def write_capture(out: Path, frame, overview: np.ndarray | None = None) -> list[Path]:
    """Return the paths written: left/right PNG, depth.npy (m), seg.png (branch labels), camera.json."""
    import cv2

    from rosebot.vision.camera import save_camera_json
    from rosebot.vision.dataset import write_rgb

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "left.png", out / "right.png", out / "depth.npy", out / "seg.png", out / "camera.json"]
    write_rgb(paths[0], frame.left)
    write_rgb(paths[1], frame.right)
    np.save(paths[2], frame.depth.astype(np.float32))
    cv2.imwrite(str(paths[3]), frame.segmentation.astype(np.uint16))
    save_camera_json(paths[4], frame.camera, frame.T_world_cam)
    if overview is not None:
        paths.append(out / "overview.png")
        write_rgb(paths[-1], overview)
    return paths


def _cmd_render(args: argparse.Namespace) -> int:
    scene, frame, overview = render_capture(args.seed, args.env, args.width, args.height)
    paths = write_capture(Path(args.out), frame, overview)
    finite = np.isfinite(frame.depth)
    summary = {
        "seed": args.seed,
        "env": scene.env,
        "image": [frame.camera.width, frame.camera.height],
        "branch_pixels": int((frame.segmentation > 0).sum()),
        "depth_range_m": [float(frame.depth[finite].min()), float(frame.depth[finite].max())] if finite.any() else None,
        "files": [p.name for p in paths],
    }
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``render`` sub-command to ``sub``."""
    p = sub.add_parser("render", help="render one wrist stereo capture (left/right, depth, segmentation, camera)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (plant, environment randomisation)")
    p.add_argument("--env", default=None, help="environment name (default: the default garden)")
    p.add_argument("--width", type=int, default=None, help="image width in px (default: the camera's 720)")
    p.add_argument("--height", type=int, default=None, help="image height in px (default: the camera's 480)")
    p.add_argument("--out", default="runs/render", help="output folder")
    p.set_defaults(func=_cmd_render)
