"""The evaluation metrics on arrays whose scores can be counted by hand."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError
from rosebot.vision.metrics import (
    branch_metrics,
    disparity_metrics,
    pixel_metrics,
    reconstruction_metrics,
    skeleton_metrics,
    visible_skeleton_points,
)


def test_pixel_metrics_by_hand():
    gt = np.zeros((4, 5), bool)
    gt[1, :4] = True  # 4 branch pixels
    pred = np.zeros((4, 5), bool)
    pred[1, 1:5] = True  # 3 right, 1 wrong, 1 missed
    m = pixel_metrics(pred, gt)
    assert m == pytest.approx({"precision": 0.75, "recall": 0.75, "f1": 0.75, "iou": 3 / 5})
    assert pixel_metrics(gt, gt)["f1"] == 1.0
    assert pixel_metrics(np.zeros_like(gt), np.zeros_like(gt))["f1"] == 1.0
    assert pixel_metrics(np.zeros_like(gt), gt)["recall"] == 0.0


def test_branch_metrics_count_found_missed_and_wrong_branches():
    ids = np.zeros((30, 30), np.int32)
    ids[5, 2:28] = 1  # branch 1: horizontal
    ids[10:28, 15] = 2  # branch 2: vertical
    pred = ids == 1  # branch 1 found exactly
    pred[20:23, 2:5] = True  # a wrong detection far from any branch
    m = branch_metrics(pred, ids, radius=2, min_px=5)
    assert m["branch_tp"] == 1 and m["branch_fn"] == 1 and m["branch_fp"] == 1
    assert m["branch_iou"] == pytest.approx(0.5)  # 1.0 and 0.0
    assert m["branch_f1"] == pytest.approx(2 / 4)
    perfect = branch_metrics(ids > 0, ids)
    assert perfect["branch_iou"] == 1.0 and perfect["branch_f1"] == 1.0


def test_branch_iou_uses_each_branch_territory():
    ids = np.zeros((20, 20), np.int32)
    ids[5, 2:18] = 1
    ids[12, 2:18] = 2
    pred = np.zeros((20, 20), bool)
    pred[4:7, 2:18] = True  # branch 1 three times too thick (16 of 48 right)
    pred[12, 2:18] = True
    m = branch_metrics(pred, ids, lam=0.5, radius=3)
    assert m["branch_iou"] == pytest.approx((16 / 48 + 1.0) / 2)
    assert m["branch_tp"] == 1 and m["branch_fn"] == 1


def test_disparity_metrics_by_hand():
    gt = np.array([[10.0, 20.0, np.nan], [40.0, 10.0, 10.0]])
    pred = np.array([[11.0, 18.0, 5.0], [np.nan, 10.0, 13.0]])
    m = disparity_metrics(pred, gt)
    e = np.array([1.0, -2.0, 0.0, 3.0])
    assert m["rmse"] == pytest.approx(np.sqrt(np.mean(e**2)))
    assert m["sqrel"] == pytest.approx(np.mean(e**2 / np.array([10, 20, 10, 10])))
    assert m["coverage"] == pytest.approx(4 / 5) and m["n"] == 4
    region = np.zeros_like(gt, bool)
    region[0, 0] = True
    assert disparity_metrics(pred, gt, region)["rmse"] == pytest.approx(1.0)
    assert np.isnan(disparity_metrics(np.full_like(gt, np.nan), gt)["rmse"])


def test_skeleton_metrics_tolerance():
    gt = np.zeros((10, 20), bool)
    gt[5, 2:18] = True
    pred = np.zeros_like(gt)
    pred[6, 2:18] = True  # one pixel off everywhere
    m = skeleton_metrics(pred, gt)
    assert m["f1_d0"] == 0.0 and m["f1_d1"] == 1.0 and m["f1_d2"] == 1.0
    pred2 = np.zeros_like(gt)
    pred2[5, 2:10] = True  # half the skeleton, exactly
    m2 = skeleton_metrics(pred2, gt)
    assert m2["precision_d0"] == 1.0 and m2["recall_d0"] == pytest.approx(0.5)
    assert m2["f1_d0"] == pytest.approx(2 / 3)


def test_reconstruction_metrics_of_a_shifted_copy():
    gt = np.column_stack([np.linspace(0, 0.2, 21), np.zeros(21), np.full(21, 0.5)])
    rec = gt + np.array([0.0, 0.0, 0.004])  # 4 mm too far
    m = reconstruction_metrics(rec, gt)
    assert m["mean_m"] == pytest.approx(0.004) and m["z_mean_m"] == pytest.approx(0.004)
    assert m["x_mean_m"] == pytest.approx(0.0) and m["std_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["accuracy_1cm"] == 1.0 and m["completeness_1cm"] == 1.0
    half = reconstruction_metrics(rec[:10], gt)
    assert half["completeness_1cm"] == pytest.approx(11 / 21, abs=0.05)
    empty = reconstruction_metrics(np.zeros((0, 3)), gt)
    assert np.isnan(empty["mean_m"]) and empty["completeness_10cm"] == 0.0


def test_visible_skeleton_points_drop_hidden_and_outside_points():
    cam = CameraModel(width=40, height=30, fx=40.0, fy=40.0, cx=19.5, cy=14.5, baseline=0.03)
    depth = np.full((30, 40), 2.0)
    depth[:, :20] = 0.3  # something near covers the left half
    sk = np.array([[0.1, 0.0, 1.0, 0.005, 1], [-0.1, 0.0, 1.0, 0.005, 1], [5.0, 0.0, 1.0, 0.005, 1]])
    vis = visible_skeleton_points(sk, cam, depth)
    np.testing.assert_allclose(vis, [[0.1, 0.0, 1.0]])


def test_working_range_scores_only_the_near_views():
    from rosebot.vision.evaluate import _working_range
    from rosebot.vision.metrics import WORKING_RANGE_M

    lo, hi = WORKING_RANGE_M
    views = [lo + 0.01, hi + 0.2, float("nan"), hi - 0.01]
    seg = {"fcsn": [{"f1": 0.9}, {"f1": 0.1}, {"f1": 0.5}, {"f1": 0.7}]}
    gt = [np.array([[0.0, 0.0, 0.0, d]]) for d in (0.01, 0.5, 0.5, 0.03)]  # x, y, z errors and distance (m)
    rec = [np.array([d]) for d in (0.01, 0.5, 0.5, 0.03)]
    w = _working_range(views, seg, gt, rec, gt, rec)
    assert w["n_samples"] == 2 and w["range_m"] == [lo, hi]
    assert w["segmentation"]["fcsn"]["f1"] == pytest.approx(0.8)
    assert w["reconstruction"]["mean_m"] == pytest.approx(0.02)
    assert w["reconstruction"]["completeness_1cm"] == pytest.approx(0.5)


def test_recall_by_width_by_hand():
    from rosebot.vision.metrics import recall_by_width

    ids = np.zeros((20, 30), np.int32)
    ids[2, 2:22] = 1  # 1 px wide, 20 px long
    ids[6:16, 5:25] = 2  # 10 px wide, 20 px long
    sk = np.zeros_like(ids, bool)
    sk[2, 2:22] = True
    sk[11, 5:25] = True
    pred = np.zeros_like(sk)
    pred[2, 2:12] = True  # half the thin branch
    pred[6:16, 5:10] = True  # a quarter of the thick one
    pred[0, :] = True  # false positives do not count
    c = recall_by_width(pred, ids, sk, bins=(0.0, 2.5, 8.0, np.inf))
    assert c["gt"].tolist() == [20, 0, 200] and c["hit"].tolist() == [10, 0, 50]
    with pytest.raises(VisionError, match="branch_ids"):
        recall_by_width(pred, ids.astype(float), sk)


def test_threshold_keys_name_half_centimetres_too():
    from rosebot.vision.metrics import THRESHOLDS_M, threshold_key

    assert threshold_key("accuracy", 0.005) == "accuracy_0.5cm"
    assert threshold_key("completeness", 0.01) == "completeness_1cm"
    assert threshold_key("accuracy", 0.03) == "accuracy_3cm"
    m = reconstruction_metrics(np.zeros((1, 3)), np.array([[0.0, 0.0, 0.007]]))
    assert m["accuracy_0.5cm"] == 0.0 and m["accuracy_1cm"] == 1.0
    assert {threshold_key("accuracy", t) for t in THRESHOLDS_M} <= set(m)


def _branch(z=0.25, radius=0.002, n=21, branch=1):
    """A straight branch along x at depth z (left optical frame, m): rows x, y, z, radius, id."""
    x = np.linspace(-0.05, 0.05, n)
    return np.column_stack([x, np.zeros(n), np.full(n, z), np.full(n, radius), np.full(n, branch)])


def test_cut_localisation_measures_across_the_branch_only():
    from rosebot.vision.metrics import cut_localisation

    sk = _branch()
    vis = np.ones(len(sk), bool)
    # Offset 3 mm across (y) and 2.5 mm along (x, half a sample step): only the 3 mm count.
    rec = sk[:, :3] + np.array([0.0025, 0.003, 0.0])
    r = cut_localisation(rec, sk, vis, jaw_opening_m=0.014)
    assert r["n_points"] == len(sk)
    assert r["median_m"] == pytest.approx(0.003, abs=1e-9)
    assert r["tolerance_median_m"] == pytest.approx((0.014 - 0.004) / 2)  # 5 mm of slack on a 4 mm branch
    assert r["within_tolerance"] == 1.0
    far = cut_localisation(sk[:, :3] + np.array([0.0, 0.006, 0.0]), sk, vis, jaw_opening_m=0.014)
    assert far["within_tolerance"] == 0.0  # 6 mm across a 4 mm branch: the jaws would miss it
    none = cut_localisation(np.zeros((0, 3)), sk, vis, jaw_opening_m=0.014)
    assert none["within_tolerance"] == 0.0 and np.isinf(none["median_m"])


def test_cut_localisation_judges_only_thin_visible_branches_in_the_cutting_range():
    from rosebot.vision.metrics import CUTTING_RANGE_M, cut_localisation

    lo, hi = CUTTING_RANGE_M
    sk = np.concatenate([_branch(z=0.25, branch=1), _branch(z=hi + 0.1, branch=2),
                         _branch(z=0.25, radius=0.008, branch=3), _branch(z=lo + 0.01, branch=4)])
    vis = np.ones(len(sk), bool)
    vis[-21:-10] = False  # half of branch 4 is hidden
    r = cut_localisation(sk[:, :3], sk, vis, jaw_opening_m=0.014)
    assert r["n_points"] == 21 + 10  # branch 1 and the seen half of branch 4; not the far one, not the 16 mm one
    with pytest.raises(VisionError, match="jaw_opening_m"):
        cut_localisation(sk[:, :3], sk, vis, jaw_opening_m=0.0)


def test_cut_localisation_splits_depth_from_the_image_plane():
    from rosebot.vision.metrics import cut_localisation

    sk = _branch(z=0.25)  # along x, in front of the camera: the viewing ray is ~z, square to it
    vis = np.ones(len(sk), bool)
    r = cut_localisation(sk[:, :3] + np.array([0.0, 0.0, 0.006]), sk, vis, jaw_opening_m=0.014)  # 6 mm too far
    assert r["within_tolerance"] == 0.0 and r["within_tolerance_in_image"] == 1.0
    assert r["median_in_image_m"] < 1e-3
    r = cut_localisation(sk[:, :3] + np.array([0.0, 0.006, 0.0]), sk, vis, jaw_opening_m=0.014)  # 6 mm aside
    assert r["within_tolerance_in_image"] < 0.2 and r["median_in_image_m"] == pytest.approx(0.006, abs=5e-4)
