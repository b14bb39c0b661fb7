"""Section 3.6 on drawn tubes: equations 1-2, Hough-perpendicular width, Orchard-Bouman colour, JSON/PLY."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.vision.branches import find_branches
from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError
from rosebot.vision.reconstruction import Reconstruction, dominant_colours, reconstruct_3d
from rosebot.vision.skeleton import skeletonize_mask

CAM = CameraModel(width=120, height=80, fx=100.0, fy=100.0, cx=59.5, cy=39.5, baseline=0.1)


def _tube(angle_deg=0.0, width=7, colour=(200, 50, 40), half_length=30.0):
    """A straight tube: the pixels whose centres lie within width/2 of a segment through (59.5, 39.5)."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    vv, uu = np.mgrid[0 : CAM.height, 0 : CAM.width].astype(float)
    along = (uu - 59.5) * c + (vv - 39.5) * s
    across = -(uu - 59.5) * s + (vv - 39.5) * c
    mask = (np.abs(across) <= width / 2) & (np.abs(along) <= half_length)
    img = np.zeros(CAM.shape + (3,), np.uint8)
    img[:] = (20, 40, 220)
    img[mask] = colour
    return img, mask


def _rec(img, mask, disparity, **kw):
    graph = find_branches(skeletonize_mask(mask))
    return reconstruct_3d(img, mask, disparity, graph, CAM, **kw), graph


def test_points_follow_equations_1_and_2():
    img, mask = _tube()
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    rec, graph = _rec(img, mask, disp)
    assert rec.reason == "" and rec.n_points == sum(b.length for b in graph.branches)
    z = CAM.fx * CAM.baseline / 20.0  # 0.5 m
    for b in rec.branches:
        np.testing.assert_allclose(b.points[:, 2], z)
        np.testing.assert_allclose(b.points[:, 0], z * (b.uv[:, 0] - CAM.cx) / CAM.fx)
        np.testing.assert_allclose(b.points[:, 1], z * (b.uv[:, 1] - CAM.cy) / CAM.fy)
        assert (b.colour == (200, 50, 40)).all()  # the branch colour, not the blue background
    assert rec.camera == CAM


@pytest.mark.parametrize("angle", [0.0, 30.0, 60.0, 90.0])
@pytest.mark.parametrize("width", [5, 9])
def test_width_is_measured_across_the_branch(angle, width):
    img, mask = _tube(angle, width)
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    rec, _ = _rec(img, mask, disp)
    w = np.concatenate([b.width_px[5:-5] for b in rec.branches])  # away from the rounded ends
    assert abs(np.median(w) - width) <= 1.0
    np.testing.assert_allclose(np.concatenate([b.width_m for b in rec.branches]),
                               np.concatenate([b.width_px for b in rec.branches]) * 0.5 / 100.0)


def test_points_without_disparity_are_left_out():
    img, mask = _tube()
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    disp[:, :60] = np.nan
    rec, _ = _rec(img, mask, disp)
    assert rec.n_points > 0 and (rec.points[:, 0] >= 0).all()
    empty, _ = _rec(img, mask, np.full(CAM.shape, np.nan, np.float32))
    assert empty.is_empty and "disparity" in empty.reason


def test_smoothing_along_the_branch_removes_a_disparity_outlier():
    img, mask = _tube()
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    disp[38:43, 50] = 40.0  # one wrong column of matches
    raw, _ = _rec(img, mask, disp)
    smooth, _ = _rec(img, mask, disp, smooth_px=3)
    assert raw.points[:, 2].min() < 0.3
    np.testing.assert_allclose(smooth.points[:, 2], 0.5)


def test_orchard_bouman_returns_the_majority_colour():
    rng = np.random.default_rng(0)
    w = np.zeros((2, 49, 3))
    w[:, :30] = (200, 10, 10)
    w[:, 30:] = (10, 10, 200)
    w[1] = w[1, ::-1]
    w += rng.normal(0, 2, w.shape)
    valid = np.ones((2, 49), bool)
    valid[1, :25] = False  # second window: only 24 valid pixels, 19 red and 5 blue... reversed order
    out = dominant_colours(w, valid, n_colours=2)
    np.testing.assert_allclose(out[0], (200, 10, 10), atol=3)
    np.testing.assert_allclose(out[1], (200, 10, 10), atol=3)


def test_json_and_ply_round_trip(tmp_path):
    img, mask = _tube(30.0)
    disp = np.where(mask, 25.0, np.nan).astype(np.float32)
    rec, _ = _rec(img, mask, disp)
    rec.save_json(tmp_path / "r.json")
    rec.save_ply(tmp_path / "r.ply")
    for back in (Reconstruction.load_json(tmp_path / "r.json"), Reconstruction.load_ply(tmp_path / "r.ply")):
        assert back.roots == rec.roots and back.camera == rec.camera and len(back.branches) == len(rec.branches)
        for a, b in zip(rec.branches, back.branches, strict=True):
            assert (a.id, a.parent, a.children, a.start_node, a.end_node) == (
                b.id, b.parent, tuple(b.children), b.start_node, b.end_node)
            np.testing.assert_allclose(a.points, b.points, atol=1e-6)
            np.testing.assert_allclose(a.width_m, b.width_m, atol=1e-6)
            np.testing.assert_array_equal(a.colour, b.colour)
            np.testing.assert_allclose(a.uv, b.uv, atol=1e-3)
    ply = (tmp_path / "r.ply").read_text()
    assert f"element vertex {rec.n_points}" in ply and "element edge" in ply


def test_empty_reconstruction_round_trips_with_its_reason(tmp_path):
    rec = Reconstruction.empty("segmentation found no branch pixels", CAM)
    rec.save_json(tmp_path / "e.json")
    rec.save_ply(tmp_path / "e.ply")
    for back in (Reconstruction.load_json(tmp_path / "e.json"), Reconstruction.load_ply(tmp_path / "e.ply")):
        assert back.is_empty and back.reason == rec.reason and back.points.shape == (0, 3)


def test_bad_input():
    img, mask = _tube()
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    graph = find_branches(skeletonize_mask(mask))
    with pytest.raises(VisionError, match="camera"):
        reconstruct_3d(img[:40], mask, disp, graph, CAM)
    with pytest.raises(VisionError, match="disparity"):
        reconstruct_3d(img, mask, disp[:40], graph, CAM)
    with pytest.raises(VisionError, match="not a rosebot"):
        Reconstruction.load_ply(__file__)


def test_to_axis_moves_points_half_a_width_along_their_rays():
    img, mask = _tube(width=9)
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    surf, _ = _rec(img, mask, disp)
    axis, _ = _rec(img, mask, disp, to_axis=True)
    for a, b in zip(surf.branches, axis.branches, strict=True):
        ra, rb = np.linalg.norm(a.points, axis=1), np.linalg.norm(b.points, axis=1)
        np.testing.assert_allclose(rb - ra, a.width_m / 2, rtol=1e-9)
        np.testing.assert_allclose(b.points / rb[:, None], a.points / ra[:, None], atol=1e-12)  # same rays


def test_smooth_px_must_be_a_sane_window():
    from rosebot.vision.reconstruction import MAX_SMOOTH_PX

    img, mask = _tube()
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    graph = find_branches(skeletonize_mask(mask))
    for bad in (-1, MAX_SMOOTH_PX + 1, 1.5, None):
        with pytest.raises(VisionError, match="smooth_px must be an integer in 0..50"):
            reconstruct_3d(img, mask, disp, graph, CAM, smooth_px=bad)
    assert not reconstruct_3d(img, mask, disp, graph, CAM, smooth_px=MAX_SMOOTH_PX).is_empty


def test_image_size_error_says_what_to_do():
    img, mask = _tube()
    disp = np.where(mask, 20.0, np.nan).astype(np.float32)
    graph = find_branches(skeletonize_mask(mask))
    with pytest.raises(VisionError, match=r"left is 120x80 px but the camera model is 240x160 px; give a camera\.json"
                                          r" for this image size \(in Python: camera\.scaled\(120, 80\)\)"):
        reconstruct_3d(img, mask, disp, graph, CAM.scaled(240, 160))
