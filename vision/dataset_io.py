"""The on-disk layout of a rosebot stereo dataset, and its reader (pure: numpy, OpenCV, JSON).

``rosebot dataset make`` (in :mod:`rosebot.sim.datasets`) writes this layout; the vision training and
evaluation read it. One sample is a folder ``DIR/samples/<id>/`` holding the files of ``SAMPLE_FILES``.

``DIR/manifest.json``::

    {"format": "rosebot.dataset/1", "seed": S, "envs": [...], "folds": {"0": ["env", ...], ...},
     "samples": [{"id": "000123", "env": "...", "fold": k, "plant": i, "plant_seed": s, "view": v,
                  "distance_m": ..., "files": {"left": "samples/000123/left.png", ...},
                  "sha256": {"left": "<hex digest of the file>", ...}}, ...], ...}

``rosebot dataset make`` also records the sha256 of each ``plants/*.json`` (``plants[i]["sha256"]``) and of
``stats.json`` (``stats_sha256``); ``rosebot dataset check`` verifies them. Readers may ignore them.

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

__all__ = ["SAMPLE_FILES", "Sample", "check_fold", "load_manifest", "load_sample", "manifest_folds", "read_rgb",
           "write_rgb"]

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


def read_rgb(path: str | Path, allow_grey: bool = False) -> np.ndarray:
    """Return the RGB uint8 image (H, W, 3) stored at ``path`` (16-bit files are scaled to 8 bits, alpha dropped).

    A single-channel (grey) file is refused with a VisionError: the segmentation networks are trained on
    colour and find a fraction of the branches in a grey image. With ``allow_grey=True`` (stereo matching,
    which works on grey anyway) a grey file is returned as three equal channels instead.
    """
    img = cv2.imread(str(path), cv2.IMREAD_ANYCOLOR)  # as IMREAD_COLOR for colour files, but keeps grey as (H, W)
    if img is None:
        raise VisionError(f"could not read image {str(path)!r} (missing or not an image)")
    if img.ndim == 2:
        if not allow_grey:
            raise VisionError(f"image {str(path)!r} is a single-channel (grey) image; expected an RGB colour image "
                              "(H, W, 3): segmentation needs colour")
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def write_rgb(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image (H, W, 3) as PNG at ``path``."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise VisionError(f"rgb must be an (H, W, 3) uint8 image, got {rgb.shape} {rgb.dtype}")
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise VisionError(f"could not write image {str(path)!r}")


def load_manifest(root: str | Path) -> dict:
    """Return the parsed ``manifest.json`` of the dataset at ``root`` (a dict; VisionError when it is not one)."""
    path = Path(root) / "manifest.json"
    if not path.is_file():
        raise VisionError(f"{str(root)!r} is not a rosebot dataset: {path.name} is missing")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise VisionError(f"{str(path)!r} is not valid JSON ({_one_line(e)})") from None
    if not isinstance(manifest, dict):
        raise VisionError(f"{str(path)!r} is not a dataset manifest: expected a JSON object, "
                          f"got {type(manifest).__name__}")
    return manifest


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def manifest_folds(manifest: dict) -> list[int]:
    """Return the fold indices of a dataset: the keys of its manifest's ``folds``, else the samples' folds."""
    folds = manifest.get("folds")
    try:
        if isinstance(folds, dict) and folds:
            return sorted(int(k) for k in folds)
        return sorted({int(e["fold"]) for e in manifest.get("samples", [])})
    except (TypeError, ValueError, KeyError) as e:
        raise VisionError(f"manifest folds must be integers, got {folds!r} ({e})") from None


def check_fold(fold: int | None, manifests: list[dict], name: str = "fold") -> None:
    """Return None if ``fold`` is None or a fold of one of the datasets' manifests; raise VisionError listing them."""
    if fold is None:
        return
    folds = sorted({k for m in manifests for k in manifest_folds(m)})
    if isinstance(fold, bool) or not isinstance(fold, (int, np.integer)) or int(fold) not in folds:
        raise VisionError(f"{name}={fold!r} is not a fold of the dataset; its folds are {folds}")


def load_sample(root: str | Path, entry: dict) -> Sample:
    """Return the Sample described by one ``manifest['samples']`` entry of the dataset at ``root``."""
    root = Path(root)
    if not isinstance(entry, dict):
        raise VisionError(f"a manifest sample entry must be a JSON object, got {type(entry).__name__}")
    sid = entry.get("id")
    missing = [k for k in ("id", "env", "fold", "files") if k not in entry]
    if missing:
        raise VisionError(f"sample {sid!r}: manifest entry has no {', '.join(map(repr, missing))}")
    files = entry["files"]
    if not isinstance(files, dict) or any(not isinstance(files.get(k), str) for k in SAMPLE_FILES):
        raise VisionError(f"sample {sid}: manifest entry's 'files' must map each of {sorted(SAMPLE_FILES)} "
                          f"to a path")
    try:
        fold = int(entry["fold"])
    except (TypeError, ValueError):
        raise VisionError(f"sample {sid}: fold must be an integer, got {entry['fold']!r}") from None

    def p(key: str) -> Path:
        return root / files[key]

    def grey(key: str, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
        img = cv2.imread(str(p(key)), flags)
        if img is None:
            raise VisionError(f"sample {sid}: could not read {files[key]!r}")
        return img

    def array(key: str) -> np.ndarray:
        try:
            return np.load(p(key), allow_pickle=False)
        except (OSError, ValueError, EOFError) as e:
            raise VisionError(f"sample {sid}: could not read {files[key]!r} ({_one_line(e)})") from None

    try:
        camera, T = load_camera_json(p("camera"))
    except (VisionError, AttributeError, TypeError, ValueError, UnicodeDecodeError) as e:
        raise VisionError(f"sample {sid}: could not read {files['camera']!r} ({_one_line(e)})") from None
    return Sample(
        id=str(sid),
        env=str(entry["env"]),
        fold=fold,
        left=read_rgb(p("left")),
        right=read_rgb(p("right")),
        mask=grey("mask") > 0,
        branch_ids=grey("branch_ids").astype(np.int32),
        disparity=array("disparity"),
        depth=array("depth"),
        skeleton=grey("skeleton") > 0,
        skeleton3d=array("skeleton3d"),
        camera=camera,
        T_world_cam=T,
    )
