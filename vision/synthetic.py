"""Small synthetic stereo scenes with exact ground truth, for the vision tests and benchmarks.

A scene is a random plant of textured tubes (3D polylines with a radius, in the left optical frame, metres)
in front of a textured background plane, rendered into both rectified cameras by a little z-buffer
rasteriser. Textures are attached to the surfaces (world coordinates), so the two views are geometrically
consistent and block matching works on them. This is not the rosebot dataset generator (MuJoCo, in
``rosebot dataset make``); it only gives the vision code inputs whose answer is known.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rosebot.vision.camera import CameraModel, save_camera_json
from rosebot.vision.dataset_io import SAMPLE_FILES, Sample, write_rgb
from rosebot.vision.errors import VisionError

__all__ = ["Tube", "default_camera", "make_scene", "random_plant", "render_stereo", "write_dataset"]


@dataclass(frozen=True)
class Tube:
    """One branch: (N, 3) axis points in the left optical frame (m), (N,) radii (m), RGB colour 0..255."""

    points: np.ndarray
    radii: np.ndarray
    colour: tuple[float, float, float]
    branch_id: int


def default_camera(width: int = 720, height: int = 480) -> CameraModel:
    """Return the paper's stereo camera (32 mm sensor, 35 mm lens, 0.03 m baseline) at ``width`` x ``height``."""
    f = 35.0 / 32.0 * width
    return CameraModel(width=width, height=height, fx=f, fy=f, cx=(width - 1) / 2, cy=(height - 1) / 2,
                       baseline=0.03)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _rotate_towards(d: np.ndarray, angle: float, rng: np.random.Generator) -> np.ndarray:
    axis = _unit(np.cross(d, _unit(rng.normal(size=3))))
    c, s = np.cos(angle), np.sin(angle)
    return _unit(d * c + np.cross(axis, d) * s + axis * np.dot(axis, d) * (1 - c))


def _grow(start, direction, length, radius, rng, step=0.004):
    n = max(3, int(length / step))
    pts = [np.asarray(start, float)]
    d = _unit(np.asarray(direction, float))
    for _ in range(n):
        d = _unit(d + rng.normal(scale=0.08, size=3) * np.array([1.0, 0.5, 0.3]))
        pts.append(pts[-1] + d * step)
    pts = np.array(pts)
    radii = np.linspace(radius, radius * 0.6, len(pts))
    return pts, radii


def random_plant(rng: np.random.Generator, distance: float = 0.5, n_branches: int = 8) -> list[Tube]:
    """Return a random plant of ``n_branches`` tubes rooted below the image centre at ``distance`` metres."""
    if n_branches < 1:
        raise VisionError(f"n_branches must be >= 1, got {n_branches}")
    palette = [(110, 72, 50), (70, 110, 45), (140, 60, 55), (95, 85, 60), (60, 45, 35)]
    colour = palette[int(rng.integers(len(palette)))]
    tubes: list[Tube] = []
    base = np.array([rng.uniform(-0.03, 0.03), 0.2, distance])
    trunk_dir = _unit(np.array([rng.uniform(-0.15, 0.15), -1.0, rng.uniform(-0.1, 0.1)]))
    pts, radii = _grow(base, trunk_dir, rng.uniform(0.3, 0.38), rng.uniform(0.005, 0.007), rng)
    tubes.append(Tube(pts, radii, colour, 1))
    for k in range(2, n_branches + 1):
        parent = tubes[int(rng.integers(len(tubes)))]
        i = int(rng.integers(len(parent.points) // 4, len(parent.points) - 2))
        d0 = _unit(parent.points[i + 1] - parent.points[i])
        d = _rotate_towards(d0, rng.uniform(0.4, 1.0), rng)
        d[1] = min(d[1], -0.2)  # branches grow upwards (y is down)
        d[2] *= 0.3  # keep the plant within a few cm of depth
        jitter = tuple(float(np.clip(c + rng.normal(scale=12), 0, 255)) for c in colour)
        r = float(parent.radii[i]) * rng.uniform(0.55, 0.8)
        pts, radii = _grow(parent.points[i], d, rng.uniform(0.08, 0.2), max(r, 0.0018), rng)
        tubes.append(Tube(pts, radii, jitter, k))
    return tubes


def _texture(rng: np.random.Generator, size: int, colours: np.ndarray) -> np.ndarray:
    acc = np.zeros((size, size), np.float32)
    for sigma, amp in ((0.0, 0.35), (1.5, 0.3), (4.0, 0.25), (12.0, 0.4)):
        n = rng.normal(size=(size, size)).astype(np.float32)
        if sigma:
            n = cv2.GaussianBlur(n, (0, 0), sigma)
            n /= n.std() + 1e-6
        acc += amp * n
    acc = (acc - acc.min()) / (np.ptp(acc) + 1e-6)
    idx = acc * (len(colours) - 1)
    lo = np.floor(idx).astype(int)
    hi = np.minimum(lo + 1, len(colours) - 1)
    w = (idx - lo)[..., None]
    return (colours[lo] * (1 - w) + colours[hi] * w).astype(np.float32)


def render_stereo(
    tubes: list[Tube], camera: CameraModel, rng: np.random.Generator, background_depth: float = 1.5,
    noise: float = 2.0,
) -> dict[str, np.ndarray]:
    """Return the rendered pair and left ground truth: left/right RGB, depth (m), branch_ids, skeleton."""
    tex_size = 1024
    bg_cols = np.array([(40, 70, 30), (90, 120, 60), (120, 110, 80), (60, 90, 40), (150, 150, 120)], np.float32)
    bg = _texture(rng, tex_size, bg_cols[rng.permutation(len(bg_cols))])
    bark = rng.normal(size=4096).astype(np.float32)
    bark = np.convolve(bark, np.ones(3) / 3, mode="same")
    texel = 1.5 * background_depth / camera.fx  # ~1.5 px per texel
    out: dict[str, np.ndarray] = {}
    h, w = camera.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    for view, offset in (("left", 0.0), ("right", camera.baseline)):
        # Background plane z = background_depth, texture attached to world (x, y).
        x = (uu - camera.cx) * background_depth / camera.fx + offset
        y = (vv - camera.cy) * background_depth / camera.fy
        mx = (x / texel + tex_size / 2).astype(np.float32)
        my = (y / texel + tex_size / 2).astype(np.float32)
        img = cv2.remap(bg, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        zbuf = np.full((h, w), background_depth, np.float32)
        ids = np.zeros((h, w), np.int32)
        for tube in tubes:
            p = tube.points - np.array([offset, 0.0, 0.0])
            u = camera.fx * p[:, 0] / p[:, 2] + camera.cx
            v = camera.fy * p[:, 1] / p[:, 2] + camera.cy
            rpx = camera.fx * tube.radii / p[:, 2]
            seg_len = np.linalg.norm(np.diff(tube.points, axis=0), axis=1)
            s_along = np.concatenate([[0.0], np.cumsum(seg_len)])
            for i in range(len(p) - 1):
                a, b = np.array([u[i], v[i]]), np.array([u[i + 1], v[i + 1]])
                rmax = max(rpx[i], rpx[i + 1]) + 1
                x0, x1 = int(np.floor(min(a[0], b[0]) - rmax)), int(np.ceil(max(a[0], b[0]) + rmax)) + 1
                y0, y1 = int(np.floor(min(a[1], b[1]) - rmax)), int(np.ceil(max(a[1], b[1]) + rmax)) + 1
                x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
                if x0 >= x1 or y0 >= y1:
                    continue
                pu, pv = uu[y0:y1, x0:x1], vv[y0:y1, x0:x1]
                ab = b - a
                ll = float(ab @ ab) + 1e-9
                t = np.clip(((pu - a[0]) * ab[0] + (pv - a[1]) * ab[1]) / ll, 0.0, 1.0)
                du, dv = pu - (a[0] + t * ab[0]), pv - (a[1] + t * ab[1])
                dist = np.sqrt(du * du + dv * dv)
                r = rpx[i] + t * (rpx[i + 1] - rpx[i])
                inside = dist <= r
                z = p[i, 2] + t * (p[i + 1, 2] - p[i, 2]) - tube.radii[i] * np.sqrt(np.clip(1 - (dist / r) ** 2, 0, 1))
                win = inside & (z < zbuf[y0:y1, x0:x1])
                if not win.any():
                    continue
                s = (s_along[i] + t * seg_len[i]) / 0.0015
                tex = bark[(s.astype(int)) % len(bark)]
                shade = 0.55 + 0.45 * np.sqrt(np.clip(1 - (dist / r) ** 2, 0, 1))
                col = np.asarray(tube.colour, np.float32) * (shade * (1 + 0.25 * tex))[..., None]
                zbuf[y0:y1, x0:x1][win] = z[win]
                ids[y0:y1, x0:x1][win] = tube.branch_id
                img[y0:y1, x0:x1][win] = col[win]
        img = img + rng.normal(scale=noise, size=img.shape).astype(np.float32)
        out[view] = np.clip(img, 0, 255).astype(np.uint8)
        if view == "left":
            out["depth"] = zbuf
            out["branch_ids"] = ids
    skel = np.zeros((h, w), np.uint8)
    for tube in tubes:
        p = tube.points
        pix = np.stack([camera.fx * p[:, 0] / p[:, 2] + camera.cx, camera.fy * p[:, 1] / p[:, 2] + camera.cy], 1)
        line = np.zeros((h, w), np.uint8)
        cv2.polylines(line, [np.round(pix * 16).astype(np.int32)], False, 1, 1, cv2.LINE_8, shift=4)
        skel |= line & (out["branch_ids"] == tube.branch_id)
    out["skeleton"] = skel.astype(bool)
    return out


def _skeleton3d(tubes: list[Tube], step: float = 0.002) -> np.ndarray:
    rows = []
    for tube in tubes:
        seg = np.linalg.norm(np.diff(tube.points, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        q = np.arange(0.0, s[-1], step)
        pts = np.stack([np.interp(q, s, tube.points[:, k]) for k in range(3)], 1)
        rad = np.interp(q, s, tube.radii)
        rows.append(np.column_stack([pts, rad, np.full(len(q), tube.branch_id)]))
    return np.concatenate(rows).astype(np.float32)


def make_scene(
    seed: int | np.random.Generator = 0, width: int = 720, height: int = 480, distance: float = 0.5,
    n_branches: int = 8, sample_id: str = "synthetic", env: str = "synthetic", fold: int = 0,
) -> Sample:
    """Return a synthetic stereo Sample (same fields as a dataset sample) of a random plant at ``distance`` m."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    camera = default_camera(width, height)
    tubes = random_plant(rng, distance=distance, n_branches=n_branches)
    r = render_stereo(tubes, camera, rng)
    ids = r["branch_ids"]
    return Sample(
        id=sample_id, env=env, fold=fold, left=r["left"], right=r["right"], mask=ids > 0, branch_ids=ids,
        disparity=camera.depth_to_disparity(r["depth"]).astype(np.float32), depth=r["depth"],
        skeleton=r["skeleton"], skeleton3d=_skeleton3d(tubes), camera=camera, T_world_cam=np.eye(4),
    )


def write_dataset(root: str | Path, n_samples: int, seed: int = 0, width: int = 720, height: int = 480,
                  folds: int = 2) -> Path:
    """Write ``n_samples`` synthetic scenes in the ``rosebot dataset make`` layout under ``root``; return root."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    entries = []
    for i in range(n_samples):
        sid = f"{i:06d}"
        fold = i % folds
        distance = float(rng.uniform(0.42, 0.6))
        s = make_scene(rng, width, height, distance=distance,
                       n_branches=int(rng.integers(5, 10)), sample_id=sid, env=f"synthetic{fold}", fold=fold)
        d = root / "samples" / sid
        d.mkdir(parents=True, exist_ok=True)
        write_rgb(d / SAMPLE_FILES["left"], s.left)
        write_rgb(d / SAMPLE_FILES["right"], s.right)
        cv2.imwrite(str(d / SAMPLE_FILES["mask"]), s.mask.astype(np.uint8) * 255)
        cv2.imwrite(str(d / SAMPLE_FILES["branch_ids"]), s.branch_ids.astype(np.uint16))
        cv2.imwrite(str(d / SAMPLE_FILES["skeleton"]), s.skeleton.astype(np.uint8) * 255)
        np.save(d / SAMPLE_FILES["disparity"], s.disparity)
        np.save(d / SAMPLE_FILES["depth"], s.depth)
        np.save(d / SAMPLE_FILES["skeleton3d"], s.skeleton3d)
        save_camera_json(d / SAMPLE_FILES["camera"], s.camera, np.eye(4))
        files = {k: f"samples/{sid}/{v}" for k, v in SAMPLE_FILES.items()}
        entries.append({"id": sid, "env": s.env, "fold": fold, "plant": i, "plant_seed": seed, "view": 0,
                        "distance_m": distance, "files": files})
    manifest = {"format": "rosebot.dataset/1", "seed": seed, "envs": sorted({e["env"] for e in entries}),
                "folds": {str(k): [f"synthetic{k}"] for k in range(folds)}, "samples": entries}
    root.mkdir(parents=True, exist_ok=True)
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return root
