"""The paper's evaluation metrics (Tables 3-6). Fractions are in [0, 1], disparities in px, distances in m.

* :func:`pixel_metrics` - precision, recall, F1 (eq. 3-5) and IoU of a branch mask.
* :func:`recall_by_width` - branch-pixel recall split by the apparent width of the branch in the image
  (not in the paper: where a segmentation loses its recall, thin far twigs or thick near canes).
* :func:`branch_metrics` - branch-level average IoU and F1 at λ (section 5.1.2).
* :func:`disparity_metrics` - RMSE and Sq-Rel (section 5.2) over the pixels where both maps are known.
* :func:`skeleton_metrics` - precision, recall, F1 of a skeleton at tolerance d px (section 5.3).
* :func:`reconstruction_metrics` - minimum distance from each ground-truth skeleton point to the
  reconstruction, per axis and overall (Table 6), with accuracy/completeness at distance thresholds
  (the 3DRMS challenge's way of scoring garden reconstructions).
* :func:`cut_localisation` - not in the paper: how far across each thin ground-truth branch seen from the
  cutting range the reconstructed centreline lies, against the jaws' lateral tolerance there.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError
from rosebot.vision.preprocess import check_mask

__all__ = [
    "centreline_metrics",
    "THRESHOLDS_M",
    "WIDTH_BINS_PX",
    "WORKING_RANGE_M",
    "CUTTING_RANGE_M",
    "branch_metrics",
    "cut_localisation",
    "localisation_summary",
    "disparity_metrics",
    "pixel_metrics",
    "reconstruction_metrics",
    "recall_by_width",
    "skeleton_metrics",
    "threshold_key",
    "visible_skeleton",
    "visible_skeleton_points",
]

#: Distance thresholds (m) of the 3D accuracy / completeness figures.
THRESHOLDS_M = (0.005, 0.01, 0.02, 0.03, 0.05, 0.10)
#: Edges (px) of the apparent-width classes of :func:`recall_by_width`.
WIDTH_BINS_PX = (0.0, 2.5, 4.0, 8.0, np.inf)
#: Camera-to-branch distances (m) at which the robot looks at and approaches a cut: the tool tip is 0.15 m
#: in front of the camera and the view and staging poses stand 0.12-0.25 m back from the cut point.
WORKING_RANGE_M = (0.2, 0.5)
#: Camera-to-branch depths (m) from which the robot places a cut: the close look stops 0.27 m from the cut
#: point and the jaws close 0.15-0.16 m in front of the camera.
CUTTING_RANGE_M = (0.18, 0.35)


def threshold_key(kind: str, t: float) -> str:
    """Return the result key of a distance threshold ``t`` (m): ``accuracy_0.5cm``, ``completeness_1cm``, ..."""
    return f"{kind}_{t * 100:g}cm"


def _ratio(a: float, b: float) -> float:
    return float(a) / float(b) if b else 0.0


def pixel_metrics(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """Return pixel precision, recall, F1 and IoU (fractions) of bool mask ``pred`` against ``gt``.

    With no branch pixel in either mask every score is 1 (nothing to find, nothing wrongly found).
    """
    g = check_mask(gt, "gt")
    p = check_mask(pred, "pred", g.shape)
    tp = int(np.count_nonzero(p & g))
    fp = int(np.count_nonzero(p & ~g))
    fn = int(np.count_nonzero(~p & g))
    if tp + fp + fn == 0:
        return {"precision": 1.0, "recall": 1.0, "f1": 1.0, "iou": 1.0}
    return {
        "precision": _ratio(tp, tp + fp),
        "recall": _ratio(tp, tp + fn),
        "f1": _ratio(2 * tp, 2 * tp + fp + fn),
        "iou": _ratio(tp, tp + fp + fn),
    }


def centreline_metrics(pred: np.ndarray, gt: np.ndarray, gt_skeleton: np.ndarray | None = None) -> dict[str, float]:
    """Return clDice and skeleton F1 at 2 px (fractions) of bool mask ``pred`` against mask ``gt``.

    clDice (Shit et al. 2021) is the harmonic mean of topology precision, the share of ``pred``'s skeleton
    inside ``gt``, and topology sensitivity, the share of ``gt``'s skeleton (``gt_skeleton``, else skeletonised
    here) inside ``pred``: a missed thin branch costs as much as a missed thick one of the same length.
    ``skeleton_f1_d2`` compares the two skeletons within 2 px (:func:`skeleton_metrics`). Both are 1 with no
    branch pixel in either mask.
    """
    from skimage.morphology import skeletonize

    g = check_mask(gt, "gt")
    p = check_mask(pred, "pred", g.shape)
    sg = skeletonize(g) if gt_skeleton is None else check_mask(gt_skeleton, "gt_skeleton", g.shape)
    sp = skeletonize(p) if p.any() else np.zeros_like(p)
    if not sg.any() and not sp.any():
        return {"cldice": 1.0, "skeleton_f1_d2": 1.0}
    tprec = _ratio(int(np.count_nonzero(sp & g)), int(np.count_nonzero(sp)))
    tsens = _ratio(int(np.count_nonzero(sg & p)), int(np.count_nonzero(sg)))
    cl = 2 * tprec * tsens / (tprec + tsens) if tprec + tsens > 0 else 0.0
    return {"cldice": cl, "skeleton_f1_d2": skeleton_metrics(sp, sg, tolerances=(2,))["f1_d2"]}


def recall_by_width(pred: np.ndarray, branch_ids: np.ndarray, skeleton: np.ndarray,
                    bins=WIDTH_BINS_PX) -> dict[str, np.ndarray]:
    """Return per apparent-width class (px, edges ``bins``) the ground-truth branch pixel counts and hits.

    A branch's apparent width is its visible area over its visible skeleton length in ``branch_ids``
    (int image, 0 = background; its mask is ``branch_ids > 0``); ``skeleton`` is the ground-truth skeleton.
    Returns ``{"gt": (K,) int, "hit": (K,) int}`` counts (sum them over samples, then recall = hit / gt).
    """
    ids = np.asarray(branch_ids)
    if ids.ndim != 2 or ids.dtype.kind not in "iu":
        raise VisionError(f"branch_ids must be a 2D integer image, got {ids.dtype} of shape {ids.shape}")
    p = check_mask(pred, "pred", ids.shape)
    sk = check_mask(skeleton, "skeleton", ids.shape)
    gt = ids > 0
    lab = ids.astype(np.int64)
    n = int(lab.max()) + 1
    area = np.bincount(lab[gt], minlength=n)
    length = np.bincount(lab[gt & sk], minlength=n)
    width = np.where(length > 0, area / np.maximum(length, 1), 0.0)  # no skeleton pixel: a speck, thinnest class
    cls = np.clip(np.searchsorted(np.asarray(bins, float), width[lab[gt]], side="right") - 1, 0, len(bins) - 2)
    k = len(bins) - 1
    return {"gt": np.bincount(cls, minlength=k), "hit": np.bincount(cls[p[gt]], minlength=k)}


def branch_metrics(
    pred: np.ndarray, branch_ids: np.ndarray, lam: float = 0.5, radius: float = 3.0, min_px: int = 10
) -> dict[str, float]:
    """Return branch-level average IoU and F1 (fractions) of mask ``pred`` against labelled branches.

    The proposal of ground-truth branch ``b`` is the set of predicted pixels whose nearest ground-truth
    branch pixel belongs to ``b`` and is at most ``radius`` px away. A branch is found (TP) when its IoU
    exceeds ``lam``, else it is missed (FN); a predicted connected component overlapping no ground-truth
    branch territory is a wrong detection (FP). Branches of fewer than ``min_px`` visible pixels are ignored.
    """
    ids = np.asarray(branch_ids)
    if ids.ndim != 2:
        raise VisionError(f"branch_ids must be a 2D label image, got shape {ids.shape}")
    p = check_mask(pred, "pred", ids.shape)
    gt = ids > 0
    labels, counts = np.unique(ids[gt], return_counts=True)
    labels = labels[counts >= min_px]
    if not gt.any():
        n_fp = cv2.connectedComponents(p.astype(np.uint8), connectivity=8)[0] - 1
        return {"branch_iou": 1.0 if n_fp == 0 else 0.0, "branch_f1": 1.0 if n_fp == 0 else 0.0,
                "branch_tp": 0, "branch_fp": int(n_fp), "branch_fn": 0}
    dist, (iv, iu) = ndimage.distance_transform_edt(~gt, return_indices=True)
    nearest = ids[iv, iu]
    near = dist <= radius
    ious = []
    for b in labels:
        g_b = ids == b
        prop = p & near & (nearest == b)
        inter = np.count_nonzero(prop & g_b)
        union = np.count_nonzero(prop | g_b)
        ious.append(_ratio(inter, union))
    ious = np.array(ious)
    tp = int(np.count_nonzero(ious > lam))
    fn = int(len(ious) - tp)
    n, comp = cv2.connectedComponents(p.astype(np.uint8), connectivity=8)
    touched = np.unique(comp[p & near])
    fp = int((n - 1) - np.count_nonzero(touched > 0))
    return {
        "branch_iou": float(ious.mean()) if len(ious) else 1.0,
        "branch_f1": _ratio(2 * tp, 2 * tp + fp + fn) if (tp + fp + fn) else 1.0,
        "branch_tp": tp,
        "branch_fp": fp,
        "branch_fn": fn,
    }


def disparity_metrics(pred: np.ndarray, gt: np.ndarray, region: np.ndarray | None = None) -> dict[str, float]:
    """Return RMSE (px), Sq-Rel (px), MAE (px), bad-pixel rates and coverage of disparity ``pred`` against ``gt``.

    Errors are over the pixels of ``region`` (default: all) where both are known (NaN = none) and ``gt`` > 0;
    ``bad_1px`` / ``bad_2px`` are the fractions of those with an error above 1 / 2 px (Middlebury's bad-1.0
    and bad-2.0 over the matched pixels), ``coverage`` the fraction of the region's known-``gt`` pixels that
    ``pred`` covers.
    """
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    if pred.shape != gt.shape or pred.ndim != 2:
        raise VisionError(f"pred and gt must be 2D disparity maps of one shape, got {pred.shape} and {gt.shape}")
    known = np.isfinite(gt) & (gt > 0)
    if region is not None:
        known &= check_mask(region, "region", gt.shape)
    both = known & np.isfinite(pred)
    n = int(np.count_nonzero(both))
    if n == 0:
        return {"rmse": float("nan"), "sqrel": float("nan"), "mae": float("nan"), "bad_1px": float("nan"),
                "bad_2px": float("nan"), "coverage": 0.0, "n": 0}
    e = pred[both] - gt[both]
    return {
        "rmse": float(np.sqrt(np.mean(e * e))),
        "sqrel": float(np.mean(e * e / gt[both])),
        "mae": float(np.mean(np.abs(e))),
        "bad_1px": float(np.mean(np.abs(e) > 1.0)),
        "bad_2px": float(np.mean(np.abs(e) > 2.0)),
        "coverage": _ratio(n, np.count_nonzero(known)),
        "n": n,
    }


def skeleton_metrics(pred: np.ndarray, gt: np.ndarray, tolerances=(0, 1, 2)) -> dict[str, float]:
    """Return skeleton precision, recall and F1 (fractions) at each tolerance d px (Euclidean): keys ``f1_d1`` ...

    A predicted pixel is correct when a ground-truth skeleton pixel lies within d px, and a ground-truth
    pixel is found when a predicted one does.
    """
    g = check_mask(gt, "gt")
    p = check_mask(pred, "pred", g.shape)
    if not g.any() or not p.any():
        empty = 1.0 if (not g.any() and not p.any()) else 0.0
        out = {}
        for d in tolerances:
            out.update({f"precision_d{d}": empty, f"recall_d{d}": empty, f"f1_d{d}": empty})
        return out
    dist_to_gt = cv2.distanceTransform((~g).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    dist_to_pred = cv2.distanceTransform((~p).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    out = {}
    for d in tolerances:
        prec = float(np.mean(dist_to_gt[p] <= d + 1e-6))
        rec = float(np.mean(dist_to_pred[g] <= d + 1e-6))
        out[f"precision_d{d}"] = prec
        out[f"recall_d{d}"] = rec
        out[f"f1_d{d}"] = 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0
    return out


def visible_skeleton(skeleton3d: np.ndarray, camera: CameraModel, depth: np.ndarray,
                     tolerance: float = 0.01) -> np.ndarray:
    """Return the bool (N,) mask of the ``skeleton3d`` rows (left optical frame, m) that the left camera sees.

    ``skeleton3d`` rows are ``x, y, z, radius, branch``; a point is visible when it lies in front of the camera,
    projects into the image and the depth map there is not nearer than its branch surface
    (``z - radius - tolerance``).
    """
    sk = np.asarray(skeleton3d, np.float64)
    if sk.ndim != 2 or sk.shape[1] < 3:
        raise VisionError(f"skeleton3d must be (N, 5) x, y, z, radius, branch; got shape {sk.shape}")
    vis = np.zeros(len(sk), bool)
    if len(sk) == 0:
        return vis
    pts, rad = sk[:, :3], (sk[:, 3] if sk.shape[1] > 3 else np.zeros(len(sk)))
    front = np.flatnonzero(pts[:, 2] > 1e-6)
    uv = camera.project(pts[front]) if len(front) else np.zeros((0, 2))
    u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    inside = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    rows = front[inside]
    dz = np.asarray(depth, np.float64)[v[inside], u[inside]]
    vis[rows] = dz >= pts[rows, 2] - rad[rows] - tolerance
    return vis


def visible_skeleton_points(
    skeleton3d: np.ndarray, camera: CameraModel, depth: np.ndarray, tolerance: float = 0.01
) -> np.ndarray:
    """Return the (N, 3) ground-truth skeleton points (left optical frame, m) that the left camera sees.

    See :func:`visible_skeleton` for when a point is visible.
    """
    vis = visible_skeleton(skeleton3d, camera, depth, tolerance)
    return np.asarray(skeleton3d, np.float64).reshape(len(vis), -1)[vis, :3]


def _tangents(skeleton3d: np.ndarray) -> np.ndarray:
    """Return unit (N, 3) tangents of skeleton rows by central differences along each branch's run of rows."""
    pts, ids = skeleton3d[:, :3], skeleton3d[:, 4] if skeleton3d.shape[1] > 4 else np.zeros(len(skeleton3d))
    n = len(pts)
    prev = np.r_[0, np.arange(n - 1)]
    nxt = np.r_[np.arange(1, n), n - 1]
    prev = np.where(ids[prev] == ids, prev, np.arange(n))
    nxt = np.where(ids[nxt] == ids, nxt, np.arange(n))
    t = pts[nxt] - pts[prev]
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 1e-9, t / norm, np.nan)


def cut_localisation(points: np.ndarray, skeleton3d: np.ndarray, visible: np.ndarray, jaw_opening_m: float,
                     depth_range_m: tuple[float, float] = CUTTING_RANGE_M) -> dict:
    """Return how far across each thin, visible ground-truth branch point the reconstruction lies (m, fractions).

    The points judged are the ``visible`` rows of ``skeleton3d`` (left optical frame, m) at depths in
    ``depth_range_m`` on branches thinner than ``jaw_opening_m``. For each, the nearest reconstructed point of
    ``points`` (N, 3) gives the distance across the branch (the offset without its component along the
    branch's tangent); it is within tolerance when at most ``(jaw_opening_m - diameter) / 2``, the lateral
    slack the jaws leave on that branch. No reconstructed point: infinitely far. Keys: ``n_points``,
    ``within_tolerance`` (share), ``median_m`` / ``p90_m`` of the distances, ``tolerance_median_m``, and the
    same judged on the distance square to the viewing ray only (``*_in_image``: what a perfect depth would
    give). The raw per-point (distance, tolerance, in-image distance) come back under ``"_rows"`` for pooling.
    """
    if not (np.isfinite(jaw_opening_m) and jaw_opening_m > 0):
        raise VisionError(f"jaw_opening_m must be a positive length (m), got {jaw_opening_m!r}")
    sk = np.asarray(skeleton3d, np.float64)
    vis = np.asarray(visible, bool)
    if sk.ndim != 2 or sk.shape[1] < 4 or vis.shape != (len(sk),):
        raise VisionError(f"skeleton3d must be (N, 5) rows with a (N,) visibility mask; got {sk.shape} and "
                          f"{vis.shape}")
    lo, hi = depth_range_m
    diameter = 2.0 * sk[:, 3]
    judged = vis & (sk[:, 2] >= lo) & (sk[:, 2] <= hi) & (diameter < jaw_opening_m)
    tangent = _tangents(sk)[judged]
    judged_pts, tol = sk[judged, :3], (jaw_opening_m - diameter[judged]) / 2.0
    rec = np.asarray(points, np.float64).reshape(-1, 3)
    if len(judged_pts) and len(rec):
        _, idx = cKDTree(rec).query(judged_pts)
        off = rec[idx] - judged_pts
        t = np.nan_to_num(tangent)
        along = np.einsum("ij,ij->i", off, t)
        across_vec = off - along[:, None] * t
        across = np.linalg.norm(across_vec, axis=1)
        # The part of it along the viewing ray (made square to the branch): what stereo depth contributes.
        ray = judged_pts / np.linalg.norm(judged_pts, axis=1, keepdims=True)
        ray = ray - np.einsum("ij,ij->i", ray, t)[:, None] * t
        ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
        in_depth = np.abs(np.einsum("ij,ij->i", across_vec, ray))
        in_image = np.sqrt(np.maximum(across**2 - in_depth**2, 0.0))
    else:
        across = in_image = np.full(len(judged_pts), np.inf)
    return localisation_summary(across, tol, in_image) | {"_rows": np.column_stack([across, tol, in_image])}


def localisation_summary(across: np.ndarray, tol: np.ndarray, in_image: np.ndarray | None = None) -> dict:
    """Return the cut-localisation summary (share, m) of distances across branches and their tolerances (m).

    ``in_image`` (m, optional) is each distance without its component along the viewing ray: judged on it
    alone, ``within_tolerance_in_image`` is the share a perfect depth would give.
    """
    across, tol = np.asarray(across, np.float64), np.asarray(tol, np.float64)
    n = len(across)
    out = {
        "n_points": int(n),
        "within_tolerance": float(np.mean(across <= tol)) if n else float("nan"),
        "median_m": float(np.percentile(across, 50, method="nearest")) if n else float("nan"),
        "p90_m": float(np.percentile(across, 90, method="nearest")) if n else float("nan"),
        "tolerance_median_m": float(np.median(tol)) if n else float("nan"),
    }
    if in_image is not None:
        in_image = np.asarray(in_image, np.float64)
        out["within_tolerance_in_image"] = float(np.mean(in_image <= tol)) if n else float("nan")
        out["median_in_image_m"] = float(np.percentile(in_image, 50, method="nearest")) if n else float("nan")
    return out


def reconstruction_metrics(points: np.ndarray, gt_points: np.ndarray, thresholds=THRESHOLDS_M) -> dict:
    """Return Table 6 (m): for each ground-truth point its nearest reconstructed point; mean/std per axis and overall.

    Also ``accuracy_<t>cm`` (fraction of reconstructed points within t of the ground truth) and
    ``completeness_<t>cm`` (fraction of ground-truth points within t of the reconstruction); distances
    are NaN when either set is empty. The raw distances come back under ``"_distances"`` for pooling.
    """
    rec = np.asarray(points, np.float64).reshape(-1, 3)
    gt = np.asarray(gt_points, np.float64).reshape(-1, 3)
    out: dict = {"n_points": int(len(rec)), "n_gt_points": int(len(gt))}
    if len(rec) == 0 or len(gt) == 0:
        for k in ("mean_m", "std_m", "x_mean_m", "y_mean_m", "z_mean_m", "x_std_m", "y_std_m", "z_std_m"):
            out[k] = float("nan")
        for t in thresholds:
            out[threshold_key("accuracy", t)] = 0.0
            out[threshold_key("completeness", t)] = 0.0
        out["_distances"] = (np.full((len(gt), 4), np.inf), np.full(len(rec), np.inf))
        return out
    d_gt, idx = cKDTree(rec).query(gt)
    comp = np.abs(rec[idx] - gt)
    d_rec, _ = cKDTree(gt).query(rec)
    out.update({
        "mean_m": float(d_gt.mean()), "std_m": float(d_gt.std()),
        "x_mean_m": float(comp[:, 0].mean()), "y_mean_m": float(comp[:, 1].mean()),
        "z_mean_m": float(comp[:, 2].mean()), "x_std_m": float(comp[:, 0].std()),
        "y_std_m": float(comp[:, 1].std()), "z_std_m": float(comp[:, 2].std()),
    })
    for t in thresholds:
        out[threshold_key("accuracy", t)] = float(np.mean(d_rec <= t))
        out[threshold_key("completeness", t)] = float(np.mean(d_gt <= t))
    out["_distances"] = (np.column_stack([comp, d_gt]), d_rec)
    return out
