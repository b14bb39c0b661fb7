"""The whole vision pipeline (paper Algorithm 2); every stage is also callable alone from its module.

::

    S  = segment(I_L)                        segmentation.py  (3.1)
    D  = compute_disparity(I_L, I_R)         disparity.py     (3.2)
    S' = improve_segmentation(S, D)          fusion.py        (3.3)
    D  = masked_disparity(I_L, I_R, S') on S' where it matches (optional, not in the paper)
    D' = improve_disparity(D, S') on S'      fusion.py        (3.3)
    K  = skeletonize_mask(S')                skeleton.py      (3.4)
    B  = find_branches(K)                    branches.py      (3.5)
    R  = reconstruct_3d(I_L, S', D', B, C)   reconstruction.py (3.6)
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from rosebot.vision.branches import BranchGraph, find_branches
from rosebot.vision.camera import CameraModel
from rosebot.vision.disparity import check_stereo_pair, compute_disparity, masked_disparity
from rosebot.vision.errors import VisionError
from rosebot.vision.fusion import branch_disparity, improve_disparity, improve_segmentation
from rosebot.vision.preprocess import check_mask, check_rgb
from rosebot.vision.reconstruction import Reconstruction, camera_size_error, check_smooth_px, reconstruct_3d
from rosebot.vision.skeleton import skeletonize_mask

__all__ = ["PipelineResult", "fuse_stage", "reconstruct", "run_pipeline"]

_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _matcher_pool() -> ThreadPoolExecutor:
    """Return the one-thread pool that runs block matching while the network segments (both release the GIL)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rosebot-stereo")
        return _POOL


def _timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, 1000.0 * (time.perf_counter() - t0)


@dataclass(frozen=True)
class PipelineResult:
    """Every intermediate of Algorithm 2 (masks bool (H, W), disparities float32 px) and stage times (ms)."""

    mask: np.ndarray
    disparity: np.ndarray
    mask_fused: np.ndarray
    disparity_filled: np.ndarray
    disparity_branch: np.ndarray
    skeleton: np.ndarray
    graph: BranchGraph | None
    reconstruction: Reconstruction
    timings_ms: dict[str, float] = field(default_factory=dict)


def run_pipeline(
    left: np.ndarray,
    right: np.ndarray,
    camera: CameraModel,
    model=None,
    method: str = "bm",
    skeleton_method: str = "zhang_suen",
    fuse: bool = True,
    mask: np.ndarray | None = None,
    refine: bool = True,
    smooth_px: int = 0,
    to_axis: bool = True,
    min_branch_px: int = 3,
    parallel: bool = False,
) -> PipelineResult:
    """Return all stages of Algorithm 2 for a rectified RGB pair; ``mask`` replaces the network's S if given.

    ``model`` is a Segmenter, a model path or None (the shipped FCSN); ``method`` is ``"bm"`` or ``"sgbm"``;
    ``fuse=False`` skips section 3.3 (S' = S, D' = D on S). ``refine=True`` (not in the paper) replaces D on
    the branch pixels of S' by segmentation-masked matching (:func:`~rosebot.vision.disparity.masked_disparity`)
    where that finds a match, before the IDW filling. ``smooth_px`` and ``to_axis`` are those of
    :func:`~rosebot.vision.reconstruction.reconstruct_3d` (``smooth_px`` in 0..50 px, checked before any work).
    ``left`` and ``right`` must be RGB ``(H, W, 3)`` uint8 images of the camera model's size: a grey
    ``(H, W)`` or ``(H, W, 1)`` array is refused (the network needs colour). ``parallel=True`` runs the block
    matcher in a worker thread while the network segments (S and D do not depend on each other); the stage
    times of both are then measured in their own threads and ``segment+disparity`` holds the time of the
    pair. On a 2-core machine it gains nothing (the network and the matcher share the cores), so it is off
    by default.
    """
    left = check_rgb(left, "left")
    right = check_rgb(right, "right")
    check_stereo_pair(left, right)
    if not isinstance(camera, CameraModel):
        raise VisionError(f"camera must be a CameraModel, got {type(camera).__name__}")
    if left.shape[:2] != camera.shape:
        raise camera_size_error("left", left, camera)
    check_smooth_px(smooth_px)
    t: dict[str, float] = {}

    def tick(name: str, t0: float) -> float:
        now = time.perf_counter()
        t[name] = 1000.0 * (now - t0)
        return now

    n_disp = camera.num_disparities()
    t0 = time.perf_counter()
    if mask is None:
        from rosebot.vision.segmentation import segment  # torch is imported on first use only

        def make_mask():
            return segment(left, model)
    else:
        def make_mask():
            return check_mask(mask, "mask", camera.shape)
    if parallel and mask is None:
        job = _matcher_pool().submit(_timed, compute_disparity, left, right, method=method, num_disparities=n_disp)
        try:
            seg, t["segment"] = _timed(make_mask)
        finally:
            disp, t["disparity"] = job.result()
        tick("segment+disparity", t0)
    else:
        seg, t["segment"] = _timed(make_mask)
        disp, t["disparity"] = _timed(compute_disparity, left, right, method=method, num_disparities=n_disp)
    t0 = time.perf_counter()

    def result(mask_fused, filled, dbranch, skel, graph, rec):
        return PipelineResult(mask=seg, disparity=disp, mask_fused=mask_fused, disparity_filled=filled,
                              disparity_branch=dbranch, skeleton=skel, graph=graph, reconstruction=rec,
                              timings_ms=t)

    empty = np.zeros(camera.shape, bool)
    nan = np.full(camera.shape, np.nan, np.float32)
    if not seg.any():
        return result(seg, disp, nan, empty, None, Reconstruction.empty("segmentation found no branch pixels", camera))
    if not np.isfinite(disp).any():
        return result(seg, disp, nan, empty, None, Reconstruction.empty(
            "the stereo matcher found no valid disparity (textureless, non-rectified or swapped images?)", camera))
    s_fused, filled, d_branch = fuse_stage(left, right, seg, disp, fuse=fuse, refine=refine, timings=t,
                                           num_disparities=n_disp)
    t0 = tick("fuse", t0)
    t["fuse"] -= t.get("refine", 0.0)
    if not np.isfinite(d_branch).any():
        return result(s_fused, filled, d_branch, empty, None,
                      Reconstruction.empty("no segmented branch pixel has a disparity", camera))
    skel = skeletonize_mask(s_fused, skeleton_method, disparity=d_branch)
    t0 = tick("skeleton", t0)
    graph = find_branches(skel, min_length=min_branch_px)
    t0 = tick("branches", t0)
    rec = reconstruct_3d(left, s_fused, d_branch, graph, camera, smooth_px=smooth_px, to_axis=to_axis)
    tick("reconstruct_3d", t0)
    return result(s_fused, filled, d_branch, skel, graph, rec)


def fuse_stage(left: np.ndarray, right: np.ndarray, seg: np.ndarray, disp: np.ndarray, fuse: bool = True,
               refine: bool = True, timings: dict | None = None,
               num_disparities: int = 64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (S' bool, D filled float32 px, D' on S' float32 px) from S and D: section 3.3 (+ refinement).

    See :func:`run_pipeline` for ``fuse`` and ``refine``; the refinement time (ms) goes to ``timings``;
    ``num_disparities`` is the matcher's range (px, the camera's :meth:`~CameraModel.num_disparities`).
    """
    s_fused = improve_segmentation(seg, disp) if fuse else seg
    d0 = disp
    if refine:
        t1 = time.perf_counter()
        dm = masked_disparity(left, right, s_fused, num_disparities=num_disparities,
                              search=_search_range(disp, s_fused, num_disparities))
        d0 = np.where(np.isfinite(dm), dm, disp).astype(np.float32)
        if timings is not None:
            timings["refine"] = 1000.0 * (time.perf_counter() - t1)
    filled = improve_disparity(d0, s_fused) if fuse else d0
    return s_fused, filled, branch_disparity(filled, s_fused)


def _search_range(disp: np.ndarray, mask: np.ndarray, num_disparities: int = 64, margin: int = 6):
    """Return the (lo, hi) disparity search interval of the branches: BM's 1-99 % range on them, ± margin px."""
    d = disp[mask]
    d = d[np.isfinite(d)]
    if d.size < 50:
        return None
    lo, hi = np.percentile(d, [1, 99])
    return max(int(lo) - margin, 0), min(int(np.ceil(hi)) + margin + 1, num_disparities)


def reconstruct(left: np.ndarray, right: np.ndarray, camera: CameraModel, model=None, **kwargs) -> Reconstruction:
    """Return the Reconstruction (left optical frame, m) of a rectified RGB stereo pair: Algorithm 2 end to end.

    Keyword arguments are those of :func:`run_pipeline`.
    """
    return run_pipeline(left, right, camera, model=model, **kwargs).reconstruction
