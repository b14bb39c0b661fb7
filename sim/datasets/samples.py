"""One dataset sample: rendered from the rig (images, labels, depth, skeletons, camera) and written to disk."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np

from rosebot.sim.datasets.config import DatasetConfig
from rosebot.sim.datasets.ground_truth import skeleton_in_camera, visible_skeleton
from rosebot.sim.datasets.rig import RIG, DatasetRig, sample_view
from rosebot.sim.errors import SimError
from rosebot.vision.camera import save_camera_json
from rosebot.vision.dataset_io import SAMPLE_FILES, write_rgb

__all__ = ["render_sample", "write_sample"]


def render_sample(rig: DatasetRig, cfg: DatasetConfig, plant: int, view: int) -> tuple[dict, dict]:
    """Return (arrays, record) of one sample: images and ground truth (see module doc), and its manifest entry."""
    from rosebot.sim.render.randomization import BRIGHTNESS_RANGE, camera_effects, mean_brightness

    rng = cfg.view_rng(plant, view)
    pose = sample_view(rig, rng, distance_range=cfg.distance_range)
    light = rig.randomizer.apply(rng)
    rig.set_pose(pose.T_world_cam)
    r = rig.renderer
    left, depth = r.rgb(f"{RIG}/left_camera", depth=True)
    right = r.rgb(f"{RIG}/right_camera")
    labels = r.segmentation(f"{RIG}/left_camera")
    env = cfg.env_of(plant)
    if cfg.randomize:
        left, right, fx = camera_effects(left, right, rng, BRIGHTNESS_RANGE.get(env, (70.0, 200.0)))
        effects = asdict(fx)
    else:
        effects = {}
    cam = rig.camera
    sk_cam = skeleton_in_camera(rig.points_world, pose.T_world_cam)
    depth = depth.astype(np.float32)
    arrays = {
        "left": left,
        "right": right,
        "mask": ((labels > 0) * 255).astype(np.uint8),
        "branch_ids": labels.astype(np.uint16),
        "disparity": cam.depth_to_disparity(depth).astype(np.float32),
        "depth": depth,
        "skeleton": visible_skeleton(sk_cam, cam, labels, depth),
        "skeleton3d": sk_cam.astype(np.float32),
        "camera": (cam, pose.T_world_cam),
    }
    sid = cfg.sample_id(plant, view)
    record = {
        "id": sid,
        "env": env,
        "fold": cfg.fold_of(plant),
        "plant": int(plant),
        "plant_seed": cfg.plant_seed(plant),
        "view": int(view),
        "distance_m": round(pose.distance, 6),
        "azimuth_deg": round(pose.azimuth_deg, 4),
        "elevation_deg": round(pose.elevation_deg, 4),
        "roll_deg": round(pose.roll_deg, 4),
        "branch_pixels": int((labels > 0).sum()),
        "files": {k: f"samples/{sid}/{name}" for k, name in SAMPLE_FILES.items()},
        "brightness": round(mean_brightness(left), 4),
        "light": {k: round(v, 6) for k, v in light.items()},
        "camera_effects": {k: (round(v, 6) if isinstance(v, float) else [round(x, 6) for x in v])
                           for k, v in effects.items()},
    }
    return arrays, record


def write_sample(folder: Path, arrays: dict) -> None:
    """Return None; write the files of one sample (``SAMPLE_FILES``) from ``render_sample``'s arrays into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    f = SAMPLE_FILES
    write_rgb(folder / f["left"], arrays["left"])
    write_rgb(folder / f["right"], arrays["right"])
    for key in ("mask", "branch_ids", "skeleton"):
        if not cv2.imwrite(str(folder / f[key]), arrays[key]):
            raise SimError(f"could not write {folder / f[key]}")
    for key in ("disparity", "depth", "skeleton3d"):
        np.save(folder / f[key], arrays[key])
    cam, T = arrays["camera"]
    save_camera_json(folder / f["camera"], cam, T)

