"""Evaluation of the vision pipeline on a ``rosebot dataset make`` dataset: the paper's Tables 3-6.

For every sample: segmentation by the FCSN (before and after fusion) and by the U-Net baseline; disparity
by BM (before/after fusion) and SGBM; every skeleton method on the ground-truth mask (with its run time);
and the full Algorithm 2 reconstruction against the visible ground-truth 3D skeleton (also from the
ground-truth mask, ``reconstruction_gt_mask``, to isolate the stereo and 3D stages). Per-sample scores
are averaged over samples (``*_std`` gives their spread); 3D distances are pooled over all points.
Units: fractions in [0, 1]; disparity RMSE and Sq-Rel in px; 3D distances in m; times in ms.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import cv2
import numpy as np

from rosebot.vision.dataset_io import Sample, check_fold, load_manifest, load_sample
from rosebot.vision.disparity import compute_disparity, left_band_px
from rosebot.vision.errors import VisionError
from rosebot.vision.fusion import improve_disparity
from rosebot.vision.metrics import (
    CUTTING_RANGE_M,
    THRESHOLDS_M,
    WIDTH_BINS_PX,
    WORKING_RANGE_M,
    branch_metrics,
    centreline_metrics,
    cut_localisation,
    disparity_metrics,
    localisation_summary,
    pixel_metrics,
    recall_by_width,
    reconstruction_metrics,
    skeleton_metrics,
    threshold_key,
    visible_skeleton,
)
from rosebot.vision.pipeline import PipelineResult, run_pipeline
from rosebot.vision.skeleton import SKELETON_METHODS, skeletonize_mask

__all__ = ["evaluate", "evaluate_samples", "format_tables", "write_json"]

UNITS = {"segmentation": "fraction", "disparity": "px (rmse, sqrel); fraction (coverage)",
         "skeleton": "fraction; ms", "reconstruction": "m; fraction"}


def _mean(rows: list[dict]) -> dict:
    out: dict = {}
    if not rows:
        return out
    for k in rows[0]:
        vals = np.array([r[k] for r in rows], float)
        vals = vals[np.isfinite(vals)]
        out[k] = float(vals.mean()) if vals.size else float("nan")
        if not k.startswith(("n", "branch_tp", "branch_fp", "branch_fn")):
            out[f"{k}_std"] = float(vals.std()) if vals.size else float("nan")
    return out


def _seg_scores(pred: np.ndarray, s: Sample) -> dict:
    return {**pixel_metrics(pred, s.mask), **centreline_metrics(pred, s.mask, s.skeleton),
            **branch_metrics(pred, s.branch_ids)}


def _left_band_branches(s: Sample) -> np.ndarray | None:
    """Return the sample's branch pixels in the left band OpenCV alone leaves empty (None: no branch there)."""
    band = np.zeros(s.mask.shape, bool)
    band[:, : left_band_px(s.camera.num_disparities())] = True
    band &= s.mask
    return band if np.any(band & np.isfinite(s.disparity) & (s.disparity > 0)) else None


def _disp_scores(pred: np.ndarray, s: Sample, band: np.ndarray | None) -> dict:
    full = disparity_metrics(pred, s.disparity)
    br = disparity_metrics(pred, s.disparity, s.mask)
    seen = band is not None
    bb = disparity_metrics(pred, s.disparity, band) if seen else {}
    cov = bb["coverage"] if seen else float("nan")
    return {"rmse_full": full["rmse"], "sqrel_full": full["sqrel"], "coverage_full": full["coverage"],
            "rmse_branch": br["rmse"], "sqrel_branch": br["sqrel"], "coverage_branch": br["coverage"],
            "coverage_left_band": cov,
            "correct_1px_left_band": (cov * (1.0 - bb["bad_1px"]) if bb["n"] else 0.0) if seen else float("nan")}


def evaluate_samples(samples, model=None, unet=None, figures: str | Path | None = None, sgbm: bool = True,
                     progress: bool = False, pipeline: dict | None = None, jaw_opening_m: float | None = None) -> dict:
    """Return the evaluation dict (see module doc) of an iterable of Samples; write figures to ``figures``.

    ``pipeline`` holds keyword arguments of :func:`~rosebot.vision.pipeline.run_pipeline` (e.g. ``refine``).
    ``jaw_opening_m`` (the cutter's jaw opening, m) adds ``cut_localisation``
    (:func:`~rosebot.vision.metrics.cut_localisation` pooled over the samples, FCSN and ground-truth mask).
    """
    if jaw_opening_m is not None and not (np.isfinite(jaw_opening_m) and jaw_opening_m > 0):
        raise VisionError(f"jaw_opening_m must be a positive length (m) or None, got {jaw_opening_m!r}")
    if figures is not None and Path(figures).exists() and not Path(figures).is_dir():
        raise VisionError(f"figures {str(figures)!r} is a file; expected a folder (created if missing)")
    refine = (pipeline or {}).get("refine", True)
    from rosebot.vision.segmentation import Segmenter, default_segmenter, load_segmenter

    fcsn = model if isinstance(model, Segmenter) else (default_segmenter() if model is None else load_segmenter(model))
    unet_seg = unet if (unet is None or isinstance(unet, Segmenter)) else load_segmenter(unet)
    seg_rows: dict[str, list] = {"fcsn": [], "fcsn_fused": [], "unet": []}
    disp_rows: dict[str, list] = {"bm": [], "bm_no_band": [], "bm_fused": [], "masked_fused": [], "sgbm": []}
    skel_rows: dict[str, list] = {m: [] for m in SKELETON_METHODS}
    dist_gt, dist_rec, dist_gt_mask, dist_rec_gt_mask, timings, by_distance = [], [], [], [], [], {}
    ids, view_dist = [], []
    localisation: dict[str, list] = {"fcsn": [], "gt_mask": []}
    by_width: dict[str, dict[str, np.ndarray]] = {}

    def count_width(method: str, pred: np.ndarray, s: Sample) -> None:
        c = recall_by_width(pred, s.branch_ids, s.skeleton)
        acc = by_width.setdefault(method, {"gt": 0, "hit": 0})
        acc["gt"] = acc["gt"] + c["gt"]
        acc["hit"] = acc["hit"] + c["hit"]

    for s in samples:
        ids.append(s.id)
        if progress:
            print(f"  sample {s.id} ({s.env})", flush=True)
        res = run_pipeline(s.left, s.right, s.camera, model=fcsn, **(pipeline or {}))
        timings.append(res.timings_ms)
        seg_rows["fcsn"].append(_seg_scores(res.mask, s))
        seg_rows["fcsn_fused"].append(_seg_scores(res.mask_fused, s))
        count_width("fcsn", res.mask, s)
        count_width("fcsn_fused", res.mask_fused, s)
        if unet_seg is not None:
            unet_mask = unet_seg.predict(s.left)
            seg_rows["unet"].append(_seg_scores(unet_mask, s))
            count_width("unet", unet_mask, s)
        band = _left_band_branches(s)
        n_disp = s.camera.num_disparities()
        disp_rows["bm"].append(_disp_scores(res.disparity, s, band))
        plain = compute_disparity(s.left, s.right, num_disparities=n_disp, recover_left_band=False)
        disp_rows["bm_no_band"].append(_disp_scores(plain, s, band))
        disp_rows["bm_fused"].append(_disp_scores(improve_disparity(res.disparity, res.mask_fused), s, band))
        if refine:
            disp_rows["masked_fused"].append(_disp_scores(res.disparity_filled, s, band))
        if sgbm:
            disp_rows["sgbm"].append(_disp_scores(compute_disparity(
                s.left, s.right, method="sgbm", num_disparities=n_disp), s, band))
        gt_disp = improve_disparity(s.disparity, s.mask)
        for m in SKELETON_METHODS:
            t0 = time.perf_counter()
            sk = skeletonize_mask(s.mask, m, disparity=gt_disp)
            ms = 1000.0 * (time.perf_counter() - t0)
            skel_rows[m].append({**skeleton_metrics(sk, s.skeleton), "ms": ms})
        visible = visible_skeleton(s.skeleton3d, s.camera, s.depth)
        gt_pts = np.asarray(s.skeleton3d, np.float64)[visible, :3]
        rm = reconstruction_metrics(res.reconstruction.points, gt_pts)
        comp, d_rec = rm.pop("_distances")
        dist_gt.append(comp)
        dist_rec.append(d_rec)
        # The stereo and 3D stages alone: Algorithm 2 from the ground-truth mask.
        res_gt = run_pipeline(s.left, s.right, s.camera, mask=s.mask, **(pipeline or {}))
        gm = reconstruction_metrics(res_gt.reconstruction.points, gt_pts)
        comp_gt, d_rec_gt = gm.pop("_distances")
        dist_gt_mask.append(comp_gt)
        dist_rec_gt_mask.append(d_rec_gt)
        if jaw_opening_m is not None:
            for key, r in (("fcsn", res), ("gt_mask", res_gt)):
                loc = cut_localisation(r.reconstruction.points, s.skeleton3d, visible, jaw_opening_m)
                localisation[key].append(loc["_rows"])
        dist = float(np.median(gt_pts[:, 2])) if len(gt_pts) else float("nan")
        view_dist.append(dist)
        if np.isfinite(dist):
            by_distance.setdefault(f"{math.floor(dist * 10) / 10:.1f}", []).append(comp[:, 3])
        if figures is not None:
            save_figure(Path(figures) / f"{s.id}.png", s, res, gt_pts)
    if not ids:
        raise VisionError("no samples to evaluate")
    out = {
        "n_samples": len(ids),
        "samples": ids,
        "units": UNITS,
        "segmentation": {k: _mean(v) for k, v in seg_rows.items() if v},
        "segmentation_by_width_px": _by_width(by_width),
        "disparity": {k: _mean(v) for k, v in disp_rows.items() if v},
        "skeleton": {k: _mean(v) for k, v in skel_rows.items()},
        "reconstruction": _pooled(dist_gt, dist_rec),
        "reconstruction_gt_mask": _pooled(dist_gt_mask, dist_rec_gt_mask),
        "reconstruction_by_distance_m": {k: {"mean_m": float(np.concatenate(v).mean()) if sum(map(len, v)) else None,
                                             "n_samples": len(v)} for k, v in sorted(by_distance.items())},
        "working_range": _working_range(view_dist, seg_rows, dist_gt, dist_rec, dist_gt_mask, dist_rec_gt_mask),
        "timings_ms": {k: float(np.median([t.get(k, np.nan) for t in timings])) for k in timings[0]},
        **({"cut_localisation": _localisation(localisation, jaw_opening_m)} if jaw_opening_m is not None else {}),
        "models": {"fcsn": dict(fcsn.config.__dict__), "unet": dict(unet_seg.config.__dict__) if unet_seg else None},
    }
    return out


def _by_width(counts: dict[str, dict[str, np.ndarray]]) -> dict:
    """Return pooled branch-pixel recall per apparent-width class for each method, and each class's share."""
    edges = [float(b) if np.isfinite(b) else None for b in WIDTH_BINS_PX]
    classes = [f"{a:g}-{b:g}" if b is not None else f">={a:g}" for a, b in zip(edges[:-1], edges[1:], strict=True)]
    out: dict = {"classes_px": classes,
                 "width": "visible area / visible skeleton length of each ground-truth branch, px"}
    for m, c in counts.items():
        gt = np.asarray(c["gt"], float)
        out.setdefault("share", (gt / max(gt.sum(), 1.0)).tolist())
        out[m] = {"recall": [float(h / g) if g else None for h, g in zip(c["hit"], gt, strict=True)]}
    return out


def _localisation(rows: dict[str, list], jaw_opening_m: float) -> dict:
    """Return the pooled cut localisation of each reconstruction (:func:`~rosebot.vision.metrics.cut_localisation`)."""
    out: dict = {
        "definition": "visible ground-truth centreline points at depth in depth_range_m on branches thinner than "
                      "the jaws: distance (m) across the branch to the nearest reconstructed point, within "
                      "tolerance when <= (jaw_opening_m - diameter) / 2",
        "depth_range_m": list(CUTTING_RANGE_M), "jaw_opening_m": float(jaw_opening_m)}
    for key, parts in rows.items():
        r = np.concatenate(parts) if parts else np.zeros((0, 3))
        out[key] = localisation_summary(r[:, 0], r[:, 1], r[:, 2])
    return out


def _working_range(view_dist, seg_rows, dist_gt, dist_rec, dist_gt_mask, dist_rec_gt_mask) -> dict:
    """Return segmentation and 3D scores over the samples seen from the robot's working range (WORKING_RANGE_M)."""
    lo, hi = WORKING_RANGE_M
    idx = [i for i, d in enumerate(view_dist) if np.isfinite(d) and lo <= d < hi]
    return {
        "range_m": [lo, hi],
        "distance": "median depth (m, left optical z) of the visible ground-truth skeleton of a sample",
        "n_samples": len(idx),
        "segmentation": {k: _mean([v[i] for i in idx]) for k, v in seg_rows.items() if v and idx},
        "reconstruction": _pooled([dist_gt[i] for i in idx], [dist_rec[i] for i in idx]),
        "reconstruction_gt_mask": _pooled([dist_gt_mask[i] for i in idx], [dist_rec_gt_mask[i] for i in idx]),
    }


def _pooled(dist_gt: list[np.ndarray], dist_rec: list[np.ndarray]) -> dict:
    g = np.concatenate(dist_gt) if dist_gt else np.zeros((0, 4))
    r = np.concatenate(dist_rec) if dist_rec else np.zeros(0)
    out: dict = {"n_gt_points": int(len(g)), "n_points": int(len(r))}
    if len(g) == 0:
        return out
    # Ground-truth points of a sample with an empty reconstruction have no nearest point: infinite distance.
    finite = np.isfinite(g[:, 3])
    gf = g[finite]
    for i, ax in enumerate("xyz"):
        out[f"{ax}_mean_m"] = float(gf[:, i].mean()) if len(gf) else float("nan")
        out[f"{ax}_std_m"] = float(gf[:, i].std()) if len(gf) else float("nan")
    out["mean_m"] = float(gf[:, 3].mean()) if len(gf) else float("nan")
    out["std_m"] = float(gf[:, 3].std()) if len(gf) else float("nan")
    out["median_m"] = float(np.median(gf[:, 3])) if len(gf) else float("nan")
    for t in THRESHOLDS_M:
        out[threshold_key("accuracy", t)] = float(np.mean(r <= t)) if len(r) else 0.0
        out[threshold_key("completeness", t)] = float(np.mean(g[:, 3] <= t))
    return out


def evaluate(data: str | Path, model=None, unet=None, fold: int | None = None, figures=None, limit: int | None = None,
             progress: bool = True, pipeline: dict | None = None, jaw_opening_m: float | None = None) -> dict:
    """Return the evaluation of the dataset at ``data`` (all samples, or those of ``fold``), see module doc.

    ``fold`` must be one of the manifest's folds and ``limit`` (the first N samples) >= 1; both are checked
    before any sample is loaded.
    """
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit < 1):
        raise VisionError(f"limit must be an integer >= 1 (or None: every sample), got {limit!r}")
    manifest = load_manifest(data)
    check_fold(fold, [manifest], "fold")
    entries = [e for e in manifest.get("samples", []) if fold is None or int(e["fold"]) == fold]
    if limit is not None:
        entries = entries[:limit]
    if not entries:
        raise VisionError(f"dataset {str(data)!r} has no samples" + (f" in fold {fold}" if fold is not None else ""))
    samples = (load_sample(data, e) for e in entries)
    out = evaluate_samples(samples, model=model, unet=unet, figures=figures, progress=progress, pipeline=pipeline,
                           jaw_opening_m=jaw_opening_m)
    out["data"] = str(data)
    out["pipeline"] = pipeline or {}
    out["fold"] = fold
    out["manifest_seed"] = manifest.get("seed")
    return out


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(result: dict, path: str | Path) -> None:
    """Write the evaluation dict as JSON (NaN written as null) at ``path``; returns None."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(_clean(result), indent=1))


def format_tables(result: dict) -> str:
    """Return the evaluation as plain-text tables in the layout of the paper's Tables 3-6."""
    def pct(v):
        return "   -  " if v is None or not np.isfinite(v) else f"{100 * v:6.2f}"

    def num(v, f="{:8.4f}"):
        return "    -   " if v is None or not np.isfinite(v) else f.format(v)

    lines = [f"samples: {result['n_samples']}", "", "Segmentation (Table 3, %)",
             f"{'method':12s} {'prec':>6s} {'recall':>6s} {'F1':>6s} {'IoU':>6s} {'brIoU':>6s} {'brF1':>6s} "
             f"{'clDice':>6s} {'skF1@2':>6s}"]
    for m, r in result["segmentation"].items():
        lines.append(f"{m:12s} " + " ".join(pct(r.get(k)) for k in ("precision", "recall", "f1", "iou", "branch_iou",
                                                                     "branch_f1", "cldice", "skeleton_f1_d2")))
    bw = result.get("segmentation_by_width_px", {})
    if bw.get("share"):
        lines += ["", "Recall by apparent branch width (px; share of ground-truth branch pixels)",
                  f"{'method':12s} " + " ".join(f"{c:>7s}" for c in bw["classes_px"])]
        lines.append(f"{'share':12s} " + " ".join(f" {pct(v)}" for v in bw["share"]))
        for m in ("fcsn", "fcsn_fused", "unet"):
            if m in bw:
                lines.append(f"{m:12s} " + " ".join(f" {pct(v)}" for v in bw[m]["recall"]))
    lines += ["", "Disparity (Table 4, px; coverage %; band: branch pixels in the left band OpenCV leaves empty)",
              f"{'method':12s} {'RMSE full':>9s} {'SqRel full':>10s} {'RMSE br':>8s} {'SqRel br':>8s} {'cov br':>6s} "
              f"{'cov band':>8s} {'1px band':>8s}"]
    for m, r in result["disparity"].items():
        lines.append(f"{m:12s} {num(r['rmse_full'], '{:9.4f}')} {num(r['sqrel_full'], '{:10.4f}')} "
                     f"{num(r['rmse_branch'])} {num(r['sqrel_branch'])} {pct(r['coverage_branch'])} "
                     f"  {pct(r.get('coverage_left_band'))}   {pct(r.get('correct_1px_left_band'))}")
    lines += ["", "Skeleton on ground-truth masks (Table 5, %)",
              f"{'method':12s} {'P d0':>6s} {'P d1':>6s} {'P d2':>6s} {'R d0':>6s} {'R d1':>6s} {'R d2':>6s} "
              f"{'F1 d0':>6s} {'F1 d1':>6s} {'F1 d2':>6s} {'ms':>7s}"]
    for m, r in result["skeleton"].items():
        vals = [r[f"{k}_d{d}"] for k in ("precision", "recall", "f1") for d in (0, 1, 2)]
        lines.append(f"{m:12s} " + " ".join(pct(v) for v in vals) + f" {r['ms']:7.1f}")
    rc = result["reconstruction"]
    lines += ["", "3D reconstruction (Table 6, m): min distance from ground-truth skeleton points",
              f"{'axis':8s} {'mean':>8s} {'std':>8s}"]
    for ax in ("x", "y", "z"):
        lines.append(f"{ax + ' axis':8s} {num(rc.get(f'{ax}_mean_m'))} {num(rc.get(f'{ax}_std_m'))}")
    lines.append(f"{'overall':8s} {num(rc.get('mean_m'))} {num(rc.get('std_m'))}   (median {num(rc.get('median_m'))})")
    lines.append("threshold  " + " ".join(f"{t * 100:>5g}cm" for t in THRESHOLDS_M))
    lines.append("accuracy   " + " ".join(pct(rc.get(threshold_key("accuracy", t))) + " " for t in THRESHOLDS_M))
    lines.append("complete.  " + " ".join(pct(rc.get(threshold_key("completeness", t))) + " " for t in THRESHOLDS_M))
    g = result.get("reconstruction_gt_mask", {})
    if g:
        lines.append(f"from the ground-truth mask: mean {num(g.get('mean_m'))} m, median {num(g.get('median_m'))} m, "
                     f"accuracy@1cm {pct(g.get('accuracy_1cm'))} %, "
                     f"completeness@1cm {pct(g.get('completeness_1cm'))} %")
    w = result.get("working_range", {})
    if w.get("n_samples"):
        lo, hi = w["range_m"]
        lines += ["", f"Working range {lo:.2f}-{hi:.2f} m ({w['n_samples']} samples):"]
        for m, r in w["segmentation"].items():
            lines.append(f"  {m:12s} pixel F1 {pct(r.get('f1'))} %  precision {pct(r.get('precision'))} %  "
                         f"recall {pct(r.get('recall'))} %")
        for key, name in (("reconstruction", "3D"), ("reconstruction_gt_mask", "3D from the ground-truth mask")):
            r = w[key]
            lines.append(f"  {name}: mean {num(r.get('mean_m'))} m, median {num(r.get('median_m'))} m, "
                         f"completeness@1cm {pct(r.get('completeness_1cm'))} %")
    cl = result.get("cut_localisation")
    if cl:
        lo, hi = cl["depth_range_m"]
        lines += ["", f"Cut localisation ({lo:.2f}-{hi:.2f} m, branches thinner than the "
                      f"{100 * cl['jaw_opening_m']:.1f} cm jaws): distance across the branch"]
        for key, name in (("fcsn", "FCSN + Algorithm 2"), ("gt_mask", "from the ground-truth mask")):
            r = cl[key]
            lines.append(f"  {name:27s} {r['n_points']:6d} points  within tolerance {pct(r['within_tolerance'])} %  "
                         f"median {num(r['median_m'])} m  p90 {num(r['p90_m'])} m  "
                         f"(tolerance median {num(r['tolerance_median_m'])} m; in the image alone "
                         f"{pct(r.get('within_tolerance_in_image'))} %)")
    lines += ["", "Median stage times (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in result["timings_ms"].items())]
    return "\n".join(lines)


def save_figure(path: Path, s: Sample, res: PipelineResult, gt_pts: np.ndarray) -> None:
    """Write one evaluation picture: image, FP (red) / FN (blue) overlay, skeletons, and 3D over ground truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    pred, gt = res.mask_fused, s.mask
    over = np.full(gt.shape + (3,), 255, np.uint8)
    over[pred & gt] = 0
    over[pred & ~gt] = (255, 0, 0)
    over[~pred & gt] = (0, 0, 255)
    sk = (s.left * 0.5).astype(np.uint8)
    k = np.ones((2, 2), np.uint8)
    sk[cv2.dilate(s.skeleton.astype(np.uint8), k) > 0] = (255, 0, 255)
    sk[cv2.dilate(res.skeleton.astype(np.uint8), k) > 0] = (0, 255, 0)
    fig = plt.figure(figsize=(16, 4.2))
    for i, (img, title) in enumerate([(s.left, f"{s.id} ({s.env})"), (over, "FCSN+fusion: FP red, FN blue"),
                                      (sk, "skeleton: ours green, GT magenta")]):
        ax = fig.add_subplot(1, 4, i + 1)
        ax.imshow(img)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    ax = fig.add_subplot(1, 4, 4, projection="3d")
    if len(gt_pts):
        ax.scatter(gt_pts[:, 0], gt_pts[:, 2], -gt_pts[:, 1], s=1, c="red", label="ground truth")
    pts = res.reconstruction.points
    if len(gt_pts) and len(pts):
        keep = np.all((pts > gt_pts.min(0) - 0.05) & (pts < gt_pts.max(0) + 0.05), axis=1)
        pts = pts[keep]
    if len(pts):
        ax.scatter(pts[:, 0], pts[:, 2], -pts[:, 1], s=1, c="blue", label="reconstruction")
    if len(gt_pts):  # frame the plant: far false positives would squash it into a dot
        lo, hi = gt_pts.min(0) - 0.05, gt_pts.max(0) + 0.05
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[2], hi[2])
        ax.set_zlim(-hi[1], -lo[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("-y (m)")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("3D: ours blue, GT red", fontsize=9)
    fig.tight_layout()
    fig.savefig(str(path), dpi=80)
    plt.close(fig)
