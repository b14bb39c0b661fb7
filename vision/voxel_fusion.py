"""Views of one bush fused in 3D: a sparse world-frame voxel grid of wood log-odds, free space carved along rays.

Each :class:`FusionView` is one look: the left image (RGB), its branch probability or mask, its z-depth
(metres, left optical frame: x right, y down, z forward), the camera model and the 4x4 pose ``T_world_cam``
of that optical frame in the world (z up). :func:`fuse_views` works in two passes:

1. **Candidates.** Every wood pixel (probability >= 1/2) with a depth is back-projected along its ray at its
   observed depth, one branch radius and two radii further (the branch's near side, axis and far side), and
   across the depth tolerance; the voxels these points fall in, inside the bounds (the bush's cylinder), are
   the candidates. Nothing else can become wood.
2. **Votes.** Every candidate's centre is projected into every view; over the voxel's footprint there (the
   square of pixels a voxel at that depth covers):

   * **free**: every pixel sees a surface (or the sky) beyond the voxel: the ray passes through it;
   * **wood**: a wood pixel's surface lies between the voxel's depth minus the margin and plus the branch's
     thickness (two radii from the width evidence) and the margin: the view sees wood there;
   * **not wood**: a surface at the voxel's depth, and no wood pixel in the footprint (a leaf, a stake);
   * otherwise the voxel is hidden behind something or out of the image: no vote.

   The margin is the voxel's half diagonal plus the view's depth tolerance (``depth_noise_px`` of disparity
   at that depth: 0 for exact depth). A voxel's log-odds of wood is the sum of its votes' weights
   (``hit_weight`` times the wood evidence ``2p - 1``, ``free_weight``, ``not_wood_weight``); it is wood
   when that sum is above ``threshold``. So what one view wrongly calls wood is voted out by the views that
   see through it.

Wood votes also collect the voxel's colour evidence (the mean RGB of the footprint's wood pixels) and
width evidence (the mask's width in pixels across the branch, from its 2D distance transform at the
nearest centreline pixel, times depth / f: metres).

Keys are int64 ``(i * ny + j) * nz + k`` of the voxel indices from the bounds' low corner, sorted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError

__all__ = ["DEFAULT_VOXEL_M", "Cylinder", "FusionView", "VoxelGrid", "fuse_views", "view_from_pipeline",
           "width_px_image"]

#: Default voxel edge (m): the survey sees branches of 2-16 mm diameter at 0.3-0.7 m (2.5-6 px a voxel at f = 600);
#: on survey-ring views of seeds 0-3 it found more branches and parents than 4 mm (F1 0.97-1.0 against 0.86-1.0).
DEFAULT_VOXEL_M = 0.003
#: Footprint half-widths (px) precomputed per view; a voxel uses the smallest that covers it.
_HALF_SIZES = (1, 2, 3, 4, 6, 8, 11, 16)
#: Nearest depth (m) a voxel is projected at; anything nearer the camera gets no vote.
_NEAR_M = 0.05
#: A branch radius above this (m) is not believed (width evidence of a blob, a junction seen end on).
_MAX_RADIUS_M = 0.02


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (world frame, z up, m): the space of one bush, about ``centre_xy`` from z_min to z_max."""

    centre_xy: tuple[float, float]
    radius_m: float
    z_min_m: float = 0.0
    z_max_m: float = 1.3

    def __post_init__(self) -> None:
        c = np.asarray(self.centre_xy, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise VisionError(f"Cylinder.centre_xy must be a finite (x, y) in m, got {self.centre_xy!r}")
        if not (np.isfinite(self.radius_m) and self.radius_m > 0):
            raise VisionError(f"Cylinder.radius_m must be > 0 (m), got {self.radius_m!r}")
        if not (np.isfinite(self.z_min_m) and np.isfinite(self.z_max_m) and self.z_min_m < self.z_max_m):
            raise VisionError(f"Cylinder needs finite z_min_m < z_max_m (m), got {self.z_min_m!r}, {self.z_max_m!r}")
        object.__setattr__(self, "centre_xy", (float(c[0]), float(c[1])))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Return the bool (N,) of world points (N, 3) m inside the cylinder."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        r2 = (p[:, 0] - self.centre_xy[0]) ** 2 + (p[:, 1] - self.centre_xy[1]) ** 2
        return (r2 <= self.radius_m ** 2) & (p[:, 2] >= self.z_min_m) & (p[:, 2] <= self.z_max_m)


@dataclass(frozen=True)
class FusionView:
    """One look at the bush: RGB (H, W, 3) uint8, branch probability (H, W) in [0, 1] or bool mask, z-depth.

    ``depth`` (H, W) is metres along the left optical axis: ``inf`` where the ray hits nothing (the sky),
    NaN where it is unknown (no stereo match). ``T_world_cam`` is the 4x4 pose of the left optical frame
    (x right, y down, z forward) in the world (m). ``depth_noise_px`` is how far (px of disparity) the depth
    may be off: 0 for exact depth; it widens the depth tolerance to ``z^2 / (f B) * depth_noise_px``.
    """

    rgb: np.ndarray
    branch: np.ndarray
    depth: np.ndarray
    camera: CameraModel
    T_world_cam: np.ndarray
    depth_noise_px: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.camera, CameraModel):
            raise VisionError(f"FusionView.camera must be a CameraModel, got {type(self.camera).__name__}")
        h, w = self.camera.shape
        rgb = self.rgb
        if not isinstance(rgb, np.ndarray) or rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise VisionError(f"FusionView.rgb must be a ({h}, {w}, 3) uint8 RGB image, got "
                              f"{getattr(rgb, 'shape', type(rgb).__name__)} {getattr(rgb, 'dtype', '')}")
        b = self.branch
        if not isinstance(b, np.ndarray) or b.shape != (h, w):
            raise VisionError(f"FusionView.branch must be a ({h}, {w}) probability or mask, got "
                              f"{getattr(b, 'shape', type(b).__name__)}")
        if b.dtype != bool:
            bf = b.astype(np.float32)
            if not (np.all(np.isfinite(bf)) and bf.min(initial=0.0) >= 0.0 and bf.max(initial=0.0) <= 1.0):
                raise VisionError("FusionView.branch must be a bool mask or probabilities in [0, 1]")
        d = self.depth
        if not isinstance(d, np.ndarray) or d.shape != (h, w):
            raise VisionError(f"FusionView.depth must be a ({h}, {w}) z-depth in m, got "
                              f"{getattr(d, 'shape', type(d).__name__)}")
        if np.any(np.asarray(d, dtype=np.float64) <= 0):
            raise VisionError("FusionView.depth must be > 0 m where known (NaN: unknown, inf: nothing hit)")
        T = np.asarray(self.T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise VisionError(f"FusionView.T_world_cam must be a finite 4x4 pose, got shape {T.shape}")
        if not (np.isfinite(self.depth_noise_px) and self.depth_noise_px >= 0):
            raise VisionError(f"FusionView.depth_noise_px must be >= 0 (px of disparity), got {self.depth_noise_px!r}")
        object.__setattr__(self, "T_world_cam", T)


def view_from_pipeline(result, rgb: np.ndarray, camera: CameraModel, T_world_cam: np.ndarray,
                       depth_noise_px: float = 0.5) -> FusionView:
    """Return the FusionView of a :class:`~rosebot.vision.pipeline.PipelineResult`: its S' and stereo depth (m).

    Wood pixels take the branch disparity D' (filled on S'), every other pixel block matching's raw D
    (NaN, unknown, where it found no match); ``T_world_cam`` is the left optical frame's 4x4 world pose (m).
    """
    for name in ("mask_fused", "disparity", "disparity_branch"):
        if not hasattr(result, name):
            raise VisionError(f"result must be a PipelineResult (with {name}), got {type(result).__name__}")
    mask = np.asarray(result.mask_fused, dtype=bool)
    db = np.asarray(result.disparity_branch, dtype=np.float64)
    disp = np.where(mask & np.isfinite(db), db, np.asarray(result.disparity, dtype=np.float64))
    depth = camera.disparity_to_depth(disp)
    return FusionView(rgb=rgb, branch=mask, depth=depth, camera=camera, T_world_cam=T_world_cam,
                      depth_noise_px=depth_noise_px)


@dataclass(frozen=True)
class VoxelGrid:
    """The fused candidates: sorted int64 keys, world-frame centres (m), log-odds of wood, votes and evidence.

    ``colour`` (N, 3) is the mean RGB (0..255) of the wood votes, ``width_m`` (N,) their mean branch width (m);
    both NaN for a voxel no view saw as wood. ``occupied`` is the bool (N,) of the voxels fused as wood.
    """

    voxel_m: float
    origin: np.ndarray
    dims: tuple[int, int, int]
    keys: np.ndarray
    log_odds: np.ndarray
    hits: np.ndarray
    free: np.ndarray
    not_wood: np.ndarray
    colour: np.ndarray
    width_m: np.ndarray
    threshold: float = 0.0
    min_hits: int = 1
    n_views: int = 0
    timings_s: dict = field(default_factory=dict)

    @property
    def indices(self) -> np.ndarray:
        """Return the integer voxel indices (N, 3) (i, j, k) from the grid's low corner."""
        ny, nz = self.dims[1], self.dims[2]
        k = self.keys % nz
        j = (self.keys // nz) % ny
        i = self.keys // (nz * ny)
        return np.column_stack([i, j, k]).astype(np.int64)

    @property
    def centres(self) -> np.ndarray:
        """Return the voxel centres (N, 3), world frame, m."""
        return self.origin + (self.indices + 0.5) * self.voxel_m

    @property
    def occupied(self) -> np.ndarray:
        """Return the bool (N,) of the voxels fused as wood: log-odds above threshold and min_hits wood votes."""
        return (self.log_odds > self.threshold) & (self.hits >= max(self.min_hits, 1))

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """Return the index into the grid's arrays of the voxel holding each world point (N, 3) m; -1 if none."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        ijk = np.floor((p - self.origin) / self.voxel_m).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < np.asarray(self.dims)), axis=1)
        key = (ijk[:, 0] * self.dims[1] + ijk[:, 1]) * self.dims[2] + ijk[:, 2]
        pos = np.searchsorted(self.keys, key)
        pos = np.minimum(pos, max(len(self.keys) - 1, 0))
        ok = inside & (len(self.keys) > 0)
        ok[ok] &= self.keys[pos[ok]] == key[ok]
        return np.where(ok, pos, -1)


def width_px_image(mask: np.ndarray) -> np.ndarray:
    """Return the branch width (px) at every pixel of ``mask`` (H, W): across it at the nearest centreline pixel.

    The centreline is the mask's 2D skeleton; the width there is ``2 d - 1`` with ``d`` the Euclidean distance
    (px) to the nearest background pixel. Pixels off the mask are 0.
    """
    from skimage.morphology import skeletonize

    m = np.asarray(mask, dtype=bool)
    out = np.zeros(m.shape, np.float32)
    if not m.any():
        return out
    dt = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    skel = skeletonize(m)
    _, labels = cv2.distanceTransformWithLabels((~skel).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    sk_v, sk_u = np.nonzero(skel)
    # DIST_LABEL_PIXEL numbers the zero pixels (the skeleton) in row-major order from 1.
    lut = np.zeros(len(sk_v) + 1, np.float32)
    lut[1:] = np.maximum(2.0 * dt[sk_v, sk_u] - 1.0, 1.0)
    out[m] = lut[labels[m]]
    return out


class _ViewMaps:
    """Per-view footprint filters (min depth, min wood depth, max probability, wood colour and width means)."""

    def __init__(self, view: FusionView) -> None:
        self.view = view
        prob = view.branch.astype(np.float32)
        self.prob = prob
        self.wood = prob >= 0.5
        z = np.asarray(view.depth, dtype=np.float32)
        # Unknown depth (NaN) could be anything: as near as can be, so no view sees through it.
        self.z_all = np.where(np.isnan(z), np.float32(0.0), z)
        self.z_wood = np.where(self.wood & np.isfinite(z), z, np.float32(np.inf)).astype(np.float32)
        self.width_px = width_px_image(self.wood)
        self.rgb = view.rgb.astype(np.float32)
        self._cache: dict[int, tuple[np.ndarray, ...]] = {}

    def maps(self, half: int) -> tuple[np.ndarray, ...]:
        """Return (min depth, min wood depth, max prob, wood count, wood RGB sum, wood width sum) over (2h+1)^2 px."""
        if half not in self._cache:
            k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * half + 1, 2 * half + 1))
            zmin = cv2.erode(self.z_all, k, borderType=cv2.BORDER_CONSTANT, borderValue=0.0)
            zwood = cv2.erode(self.z_wood, k, borderType=cv2.BORDER_CONSTANT, borderValue=float("inf"))
            pmax = cv2.dilate(self.prob, k, borderType=cv2.BORDER_CONSTANT, borderValue=0.0)
            size = (2 * half + 1, 2 * half + 1)
            w = self.wood.astype(np.float32)
            cnt = cv2.boxFilter(w, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
            rgb = cv2.boxFilter(self.rgb * w[..., None], -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
            wid = cv2.boxFilter(self.width_px * w, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
            self._cache[half] = (zmin, zwood, pmax, cnt, rgb, wid)
        return self._cache[half]


def _check_views(views: Sequence[FusionView]) -> list[FusionView]:
    views = list(views)
    if not views:
        raise VisionError("views must hold at least one FusionView")
    for k, v in enumerate(views):
        if not isinstance(v, FusionView):
            raise VisionError(f"views[{k}] must be a FusionView, got {type(v).__name__}")
    return views


def _tolerance(view: FusionView, z: np.ndarray) -> np.ndarray:
    """Return the depth tolerance (m) of ``view`` at depths ``z`` (m): its disparity noise turned into depth."""
    cam = view.camera
    return z * z / (cam.fx * cam.baseline) * view.depth_noise_px


def _candidates(view: FusionView, maps: _ViewMaps, bounds: Cylinder, origin: np.ndarray, dims: np.ndarray,
                voxel_m: float) -> np.ndarray:
    """Return the unique keys (int64) of the voxels this view's wood pixels back-project into (see module doc).

    Pixels are taken on a grid at most 2/3 of a voxel apart at their depth (every pixel where a voxel spans
    fewer than 3 px): neighbouring pixels would only propose the same voxels again.
    """
    cam = view.camera
    v, u = np.nonzero(maps.wood)
    z = np.asarray(view.depth, dtype=np.float64)[v, u]
    ok = np.isfinite(z)
    v, u, z = v[ok], u[ok], z[ok]
    step = np.clip(np.floor(voxel_m * cam.fx / (1.5 * np.maximum(z, 1e-6))), 1, 8).astype(np.int64)
    keep = (u % step == 0) & (v % step == 0)
    v, u, z = v[keep], u[keep], z[keep]
    if len(z) == 0:
        return np.zeros(0, np.int64)
    r = np.minimum(0.5 * maps.width_px[v, u] * z / cam.fx, _MAX_RADIUS_M)
    tol = _tolerance(view, z)
    # Points along each ray from (surface - tolerance) to (surface + 2 r + tolerance), half a voxel apart.
    span = 2.0 * r + 2.0 * tol
    n_steps = int(np.clip(np.ceil(span.max() / (0.5 * voxel_m)), 2, 64)) + 1
    t = np.linspace(0.0, 1.0, n_steps)
    zz = (z - tol)[:, None] + span[:, None] * t[None]
    ray = np.column_stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(len(u))])  # z = 1
    pc = ray[:, None, :] * zz[..., None]
    R, p0 = view.T_world_cam[:3, :3], view.T_world_cam[:3, 3]
    pw = pc.reshape(-1, 3) @ R.T + p0
    pw = pw[bounds.contains(pw)]
    ijk = np.floor((pw - origin) / voxel_m).astype(np.int64)
    ijk = ijk[np.all((ijk >= 0) & (ijk < dims), axis=1)]
    return np.unique((ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2])


def fuse_views(views: Sequence[FusionView], bounds: Cylinder, voxel_m: float = DEFAULT_VOXEL_M,
               hit_weight: float = 1.0, free_weight: float = -1.0, not_wood_weight: float = -0.5,
               threshold: float = 0.0, min_hits: int = 1) -> VoxelGrid:
    """Return the VoxelGrid (world frame, m) fusing ``views`` inside ``bounds``: see the module docstring.

    A voxel is wood when its log-odds exceed ``threshold`` and at least ``min_hits`` views saw wood there.
    """
    import time

    views = _check_views(views)
    if isinstance(min_hits, bool) or not isinstance(min_hits, (int, np.integer)) or min_hits < 1:
        raise VisionError(f"min_hits must be an integer >= 1 (views), got {min_hits!r}")
    if not isinstance(bounds, Cylinder):
        raise VisionError(f"bounds must be a Cylinder (world frame, m), got {type(bounds).__name__}")
    if not (np.isfinite(voxel_m) and 0.0005 <= voxel_m <= 0.05):
        raise VisionError(f"voxel_m must be in 0.0005..0.05 (m), got {voxel_m!r}")
    for name, w, sign in (("hit_weight", hit_weight, 1), ("free_weight", free_weight, -1),
                          ("not_wood_weight", not_wood_weight, -1)):
        if not (np.isfinite(w) and sign * w >= 0):
            raise VisionError(f"{name} must be a finite number {'>=' if sign > 0 else '<='} 0, got {w!r}")
    t0 = time.perf_counter()
    cx, cy = bounds.centre_xy
    origin = np.array([cx - bounds.radius_m, cy - bounds.radius_m, bounds.z_min_m])
    extent = np.array([2 * bounds.radius_m, 2 * bounds.radius_m, bounds.z_max_m - bounds.z_min_m])
    dims = np.maximum(np.ceil(extent / voxel_m).astype(np.int64), 1)
    maps = [_ViewMaps(v) for v in views]
    t1 = time.perf_counter()
    keys = np.unique(np.concatenate([_candidates(v, m, bounds, origin, dims, voxel_m)
                                     for v, m in zip(views, maps, strict=True)]))
    t2 = time.perf_counter()
    n = len(keys)
    ny, nz = int(dims[1]), int(dims[2])
    ijk = np.column_stack([keys // (nz * ny), (keys // nz) % ny, keys % nz])
    centres = origin + (ijk + 0.5) * voxel_m
    log_odds = np.zeros(n)
    hits = np.zeros(n, np.int32)
    free = np.zeros(n, np.int32)
    not_wood = np.zeros(n, np.int32)
    colour_sum = np.zeros((n, 3))
    width_sum = np.zeros(n)
    evidence = np.zeros(n)
    half_diag = 0.5 * math.sqrt(3.0) * voxel_m
    for view, vm in zip(views, maps, strict=True):
        cam = view.camera
        R, p0 = view.T_world_cam[:3, :3], view.T_world_cam[:3, 3]
        pc = (centres - p0) @ R
        z = pc[:, 2]
        front = z > _NEAR_M
        zs = np.where(front, z, 1.0)
        u = np.rint(cam.fx * pc[:, 0] / zs + cam.cx).astype(np.int64)
        v = np.rint(cam.fy * pc[:, 1] / zs + cam.cy).astype(np.int64)
        seen = front & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        idx = np.flatnonzero(seen)
        if len(idx) == 0:
            continue
        zi, ui, vi = z[idx], u[idx], v[idx]
        need = 0.5 * voxel_m * cam.fx / zi  # px half-width of the voxel's footprint
        bucket = np.searchsorted(_HALF_SIZES, need)
        bucket = np.minimum(bucket, len(_HALF_SIZES) - 1)
        margin = half_diag + _tolerance(view, zi)
        for b in np.unique(bucket):
            sel = bucket == b
            vox, zv, uu, vv, mg = idx[sel], zi[sel], ui[sel], vi[sel], margin[sel]
            zmin, zwood, pmax, cnt, rgb, wid = vm.maps(_HALF_SIZES[b])
            zm, zw, pm, c = zmin[vv, uu], zwood[vv, uu], pmax[vv, uu], cnt[vv, uu]
            is_free = zv + mg < zm
            mean_w = np.where(c > 0, wid[vv, uu] / np.maximum(c, 1.0), 0.0)
            r = np.minimum(0.5 * mean_w * np.where(np.isfinite(zw), zw, 0.0) / cam.fx, _MAX_RADIUS_M)
            is_wood = ~is_free & (pm >= 0.5) & np.isfinite(zw) & (zv >= zw - mg) & (zv <= zw + 2.0 * r + mg)
            is_other = ~is_free & ~is_wood & (pm < 0.5) & (np.abs(zv - zm) <= mg)
            w = hit_weight * np.clip(2.0 * pm - 1.0, 0.0, 1.0)
            log_odds[vox] += np.where(is_wood, w, 0.0) + np.where(is_free, free_weight, 0.0) + np.where(
                is_other, not_wood_weight, 0.0)
            hits[vox[is_wood]] += 1
            free[vox[is_free]] += 1
            not_wood[vox[is_other]] += 1
            hv = vox[is_wood]
            ww = w[is_wood]
            colour_sum[hv] += ww[:, None] * rgb[vv[is_wood], uu[is_wood]] / np.maximum(c[is_wood], 1.0)[:, None]
            width_sum[hv] += ww * 2.0 * r[is_wood]
            evidence[hv] += ww
    t3 = time.perf_counter()
    with np.errstate(invalid="ignore", divide="ignore"):
        colour = np.where(evidence[:, None] > 0, colour_sum / evidence[:, None], np.nan)
        width = np.where(evidence > 0, width_sum / evidence, np.nan)
    return VoxelGrid(voxel_m=float(voxel_m), origin=origin, dims=(int(dims[0]), ny, nz), keys=keys,
                     log_odds=log_odds, hits=hits, free=free, not_wood=not_wood, colour=colour, width_m=width,
                     threshold=float(threshold), min_hits=int(min_hits), n_views=len(views),
                     timings_s={"maps": t1 - t0, "candidates": t2 - t1, "votes": t3 - t2, "total": t3 - t0})
