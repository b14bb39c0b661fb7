"""The on-disk layout of a rosebot stereo dataset, and its reader (pure: numpy, OpenCV, JSON).

``rosebot dataset make`` (in :mod:`rosebot.sim.datasets`) writes this layout; the vision training and
evaluation read it. One sample is a folder ``DIR/samples/<id>/`` holding the files of ``SAMPLE_FILES``.

``DIR/manifest.json``::

    {"format": "rosebot.dataset/1", "seed": S, "envs": [...], "folds": {"0": ["env", ...], ...},
     "samples": [{"id": "000123", "env": "...", "fold": k, "plant": i, "plant_seed": s, "view": v,
                  "distance_m": ..., "files": {"left": "samples/000123/left.png", ...}}, ...]}

``DIR/stats.json``: ``{"brightness": {"<id>": mean_grey_0_255, ...}, ...}``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rosebot.vision.camera import CameraModel, load_camera_json
from rosebot.vision.errors import VisionError

__all__ = ["SAMPLE_FILES", "Sample", "load_manifest", "load_sample", "read_rgb", "write_rgb"]

#: File name of each item of a sample, and what it holds.
SAMPLE_FILES: dict[str, str] = {
    "left": "left.png",  # RGB uint8, left camera
    "right": "right.png",  # RGB uint8, right camera
    "mask": "mask.png",  # uint8 {0, 255}: branch pixels of the left image
    "branch_ids": "branch_ids.png",  # uint16: branch id per left pixel, 0 = not a branch
    "disparity": "disparity.npy",  # float32 pixels, NaN where there is no surface
    "depth": "depth.npy",  # float32 metres (z in the left optical frame), inf where nothing
    "skeleton": "skeleton.png",  # uint8 {0, 255}: 2D skeleton of the visible branches (left image)
    "skeleton3d": "skeleton3d.npy",  # float32 (N, 5): x, y, z (m, left optical frame), radius (m), branch id
    "camera": "camera.json",  # intrinsics, baseline and left/right camera poses in the world frame
}


@dataclass(frozen=True)
class Sample:
    """One dataset sample, loaded: images, ground-truth masks, disparity/depth and 3D skeleton."""

    id: str
    env: str
    fold: int
    left: np.ndarray
    right: np.ndarray
    mask: np.ndarray
    branch_ids: np.ndarray
    disparity: np.ndarray
    depth: np.ndarray
    skeleton: np.ndarray
    skeleton3d: np.ndarray
    camera: CameraModel
    T_world_cam: np.ndarray | None


def read_rgb(path: str | Path) -> np.ndarray:
    """Return the RGB uint8 image (H, W, 3) stored at ``path``."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise VisionError(f"could not read image {str(path)!r} (missing or not an image)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def write_rgb(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image (H, W, 3) as PNG at ``path``."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise VisionError(f"rgb must be an (H, W, 3) uint8 image, got {rgb.shape} {rgb.dtype}")
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise VisionError(f"could not write image {str(path)!r}")


def load_manifest(root: str | Path) -> dict:
    """Return the parsed ``manifest.json`` of the dataset at ``root``."""
    path = Path(root) / "manifest.json"
    if not path.is_file():
        raise VisionError(f"{str(root)!r} is not a rosebot dataset: {path.name} is missing")
    return json.loads(path.read_text())


def load_sample(root: str | Path, entry: dict) -> Sample:
    """Return the Sample described by one ``manifest['samples']`` entry of the dataset at ``root``."""
    root = Path(root)
    files = entry["files"]

    def p(key: str) -> Path:
        return root / files[key]

    def grey(key: str, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
        img = cv2.imread(str(p(key)), flags)
        if img is None:
            raise VisionError(f"sample {entry['id']}: could not read {files[key]!r}")
        return img

    camera, T = load_camera_json(p("camera"))
    return Sample(
        id=str(entry["id"]),
        env=str(entry["env"]),
        fold=int(entry["fold"]),
        left=read_rgb(p("left")),
        right=read_rgb(p("right")),
        mask=grey("mask") > 0,
        branch_ids=grey("branch_ids").astype(np.int32),
        disparity=np.load(p("disparity")),
        depth=np.load(p("depth")),
        skeleton=grey("skeleton") > 0,
        skeleton3d=np.load(p("skeleton3d")),
        camera=camera,
        T_world_cam=T,
    )
