"""Pictures of a dataset: the contact sheet of one sample, a preview of an environment, the README's sheets.

:func:`write_environment_sheets` rewrites the README's environment sheets (``assets/readme/env_*.png``).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from rosebot.sim.datasets.check import dilate
from rosebot.sim.datasets.rig import RIG, DatasetRig, look_at
from rosebot.sim.errors import SimError
from rosebot.sim.render.sheets import label_colours, tile_sheet
from rosebot.vision.dataset_io import load_manifest, load_sample

__all__ = ["README_SEASONS", "contact_sheet", "environment_preview", "environment_sheet", "write_environment_sheets"]

#: The season each environment's README sheet shows (so that the four show every season).
README_SEASONS = {"garden": "summer", "brick_wall": "autumn", "fence": "winter", "rose_bed": "spring"}


def contact_sheet(root: str | Path, index: int, tile_width: int = 360) -> np.ndarray:
    """Return an RGB contact sheet of sample ``index``: image, right, mask, branch ids, disparity, skeletons."""
    root = Path(root)
    samples = load_manifest(root).get("samples")
    if not isinstance(samples, list) or not samples:
        raise SimError(f"dataset {str(root)!r}: the manifest lists no samples (see `rosebot dataset check`)")
    if isinstance(index, bool) or not isinstance(index, int) or not (0 <= index < len(samples)):
        raise SimError(f"index must be in [0, {len(samples) - 1}], got {index!r}")
    entry = samples[index]
    s = load_sample(root, entry)
    h, w = s.camera.shape
    th = int(round(tile_width * h / w))
    overlay = s.left.copy()
    overlay[s.mask] = (0.4 * overlay[s.mask] + 0.6 * np.array([255, 40, 40])).astype(np.uint8)
    disp = s.disparity.copy()
    finite = np.isfinite(disp)
    dv = np.zeros((h, w), np.uint8)
    if finite.any():
        lo, hi = np.percentile(disp[finite], [1, 99])
        dv[finite] = np.clip((disp[finite] - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    dcol = cv2.cvtColor(cv2.applyColorMap(dv, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    dcol[~finite] = 0
    skel = (s.left * 0.35).astype(np.uint8)
    skel[dilate(s.skeleton)] = (255, 255, 255)
    pts = s.skeleton3d
    front = pts[:, 2] > 0.01
    if front.any():
        uv = s.camera.project(pts[front, :3].astype(np.float64))
        for u, v in np.round(uv).astype(int)[:: max(1, front.sum() // 3000)]:
            if 0 <= u < w and 0 <= v < h:
                skel[v, u] = (255, 200, 0) if not s.mask[v, u] else skel[v, u]
    tiles = [(s.left, "left"), (s.right, "right"), (overlay, "branch mask"),
             (label_colours(s.branch_ids), "branch ids"), (dcol, "disparity"),
             (skel, "skeleton (white: visible 2D, orange: hidden 3D)")]
    sheet = tile_sheet(tiles, tile_width, th)
    title = np.zeros((24, sheet.shape[1], 3), np.uint8)
    distance = entry.get("distance_m", 0)
    distance = f"{distance:.2f}" if isinstance(distance, (int, float)) else "?"
    caption = (f"sample {s.id}  env {s.env}  fold {s.fold}  plant {entry.get('plant')}  "
               f"view {entry.get('view')}  distance {distance} m")
    cv2.putText(title, caption, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([title, sheet])


def _expose(env: str, img: np.ndarray, seed: int) -> np.ndarray:
    from rosebot.sim.render.randomization import BRIGHTNESS_RANGE, camera_effects

    lo, hi = BRIGHTNESS_RANGE.get(env, (70.0, 200.0))
    mid = 0.5 * (lo + hi)
    out, _, _ = camera_effects(img, img, np.random.default_rng(seed), (mid, mid), strength=0.0)
    return out


def _look(rig: DatasetRig, skeleton, distance: float, azimuth_deg: float, elevation_deg: float,
          height_frac: float = 0.5) -> None:
    pts = rig.points_world
    target = np.array([*pts[:, :2].mean(axis=0), height_frac * skeleton.height])
    a, e = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    eye = target + distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    rig.set_pose(look_at(eye, target, 0.0))


def environment_preview(env: str, seed: int = 0, distance: float = 1.0, azimuth_deg: float = 200.0,
                        elevation_deg: float = 20.0, width: int = 480, height: int = 320,
                        season: str | float | None = None, cutter: bool = True) -> np.ndarray:
    """Return an RGB preview (wrist camera model, robot hidden, no sensor noise) of a bush in ``env``.

    The bush is ``generate_plant(default_rng(seed), season=season)``; the camera looks at its middle from the
    robot's side (``azimuth_deg`` 200: in front, slightly to the right), ``distance`` m away.
    """
    from rosebot.sim.world.plant_generator import generate_plant

    skeleton = generate_plant(np.random.default_rng(seed), season=season)
    rig = DatasetRig.build(skeleton, env, seed, 0.0, width, height, randomize=False, cutter=cutter)
    try:
        _look(rig, skeleton, distance, azimuth_deg, elevation_deg)
        return _expose(env, rig.renderer.rgb(f"{RIG}/left_camera"), seed)
    finally:
        rig.close()


def environment_sheet(env: str, seed: int = 0, season: str | float | None = None, tile_width: int = 380
                      ) -> np.ndarray:
    """Return an RGB sheet of a bush in ``env``: the garden round it, a close look (0.4 m), its branch labels.

    Rendered through the wrist camera model without randomisation or noise (``tile_width`` px a tile).
    """
    from rosebot.sim.world.plant_generator import generate_plant

    th = int(round(tile_width * 2 / 3))
    skeleton = generate_plant(np.random.default_rng(seed), season=season)
    rig = DatasetRig.build(skeleton, env, seed, 0.0, tile_width, th, randomize=False, cutter=False)
    try:
        _look(rig, skeleton, 1.3, 200.0, 22.0)
        wide = _expose(env, rig.renderer.rgb(f"{RIG}/left_camera"), seed)
        _look(rig, skeleton, 0.4, 215.0, 15.0, height_frac=0.6)
        close = _expose(env, rig.renderer.rgb(f"{RIG}/left_camera"), seed)
        labels = label_colours(rig.renderer.segmentation(f"{RIG}/left_camera"))
    finally:
        rig.close()
    name = skeleton.params["season"]
    return tile_sheet([(wide, f"{env}, {name}"), (close, "close look, 0.4 m"),
                       (labels, "branch ids (leaves, prickles, flowers: 0)")], tile_width, th)


def write_environment_sheets(out: str | Path | None = None, seed: int = 0) -> list[Path]:
    """Return the paths written: ``env_<name>.png`` for every environment (``README_SEASONS``) into ``out``."""
    from rosebot.assets import ASSETS_DIR

    out = Path(out) if out is not None else ASSETS_DIR / "readme"
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for env, season in README_SEASONS.items():
        paths.append(out / f"env_{env}.png")
        rgb = environment_sheet(env, seed, season)
        if not cv2.imwrite(str(paths[-1]), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise SimError(f"could not write {paths[-1]}")
    return paths


