"""Algorithm 2 end to end on synthetic stereo scenes with exact ground truth, and the bad-input contract."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.vision import reconstruct
from rosebot.vision.errors import VisionError
from rosebot.vision.metrics import reconstruction_metrics, visible_skeleton_points
from rosebot.vision.pipeline import run_pipeline
from rosebot.vision.synthetic import make_scene


@pytest.fixture(scope="module")
def scene():
    return make_scene(seed=4, width=360, height=240, distance=0.45, n_branches=6)


def test_ground_truth_mask_gives_millimetre_reconstruction(scene):
    res = run_pipeline(scene.left, scene.right, scene.camera, mask=scene.mask)
    rec = res.reconstruction
    assert not rec.is_empty and rec.reason == ""
    assert set(res.timings_ms) == {"segment", "disparity", "fuse", "refine", "skeleton", "branches", "reconstruct_3d"}
    gt = visible_skeleton_points(scene.skeleton3d, scene.camera, scene.depth)
    m = reconstruction_metrics(rec.points, gt)
    assert m["accuracy_1cm"] > 0.8  # most points within 1 cm of the true branch axis
    assert np.median(np.linalg.norm(rec.points - rec.points.mean(0), axis=1)) < 0.3
    # Every branch of the tree knows its parent, and children point back.
    for b in rec.branches:
        for c in b.children:
            assert rec.branches[c].parent == b.id
    assert len(rec.roots) >= 1


def test_fusion_and_refinement_can_be_switched_off(scene):
    res = run_pipeline(scene.left, scene.right, scene.camera, mask=scene.mask, fuse=False, refine=False)
    assert np.array_equal(res.mask_fused, scene.mask)
    assert np.array_equal(res.disparity_branch, np.where(scene.mask, res.disparity, np.nan), equal_nan=True)
    assert "refine" not in res.timings_ms


def test_shipped_model_runs_end_to_end(scene):
    rec = reconstruct(scene.left, scene.right, scene.camera)
    assert rec.camera == scene.camera
    assert rec.is_empty or rec.n_points > 0


def test_matching_beside_segmentation_gives_the_same_result(scene):
    par = run_pipeline(scene.left, scene.right, scene.camera, parallel=True)
    seq = run_pipeline(scene.left, scene.right, scene.camera)
    assert np.array_equal(par.mask, seq.mask)
    assert np.array_equal(par.disparity, seq.disparity, equal_nan=True)
    assert np.array_equal(par.reconstruction.points, seq.reconstruction.points)
    assert "segment+disparity" in par.timings_ms and "segment+disparity" not in seq.timings_ms


def test_empty_mask_gives_an_empty_reconstruction_with_a_reason(scene):
    rec = reconstruct(scene.left, scene.right, scene.camera, mask=np.zeros(scene.mask.shape, bool))
    assert rec.is_empty and "no branch" in rec.reason


def test_all_invalid_disparity_gives_an_empty_reconstruction(scene):
    flat = np.full_like(scene.left, 90)
    rec = reconstruct(flat, flat, scene.camera, mask=scene.mask)
    assert rec.is_empty and "disparity" in rec.reason


def test_bad_inputs_raise_rosebot_errors(scene):
    left, right, cam = scene.left, scene.right, scene.camera
    with pytest.raises(VisionError, match="same shape"):
        reconstruct(left, right[:, :-8], cam, mask=scene.mask)
    with pytest.raises(VisionError, match="grey"):
        reconstruct(left, right[:, :, 0], cam, mask=scene.mask)
    with pytest.raises(VisionError, match="camera"):
        reconstruct(left[:-16], right[:-16], cam, mask=scene.mask[:-16])
    with pytest.raises(VisionError, match="camera must be"):
        reconstruct(left, right, {"fx": 1.0}, mask=scene.mask)
    with pytest.raises(VisionError, match="mask"):
        reconstruct(left, right, cam, mask=scene.mask[:-1])


@pytest.mark.parametrize("grey", ["2d", "1ch"])
def test_grey_arrays_are_refused_before_any_work(scene, grey, monkeypatch):
    monkeypatch.setattr("rosebot.vision.pipeline.compute_disparity", _never)
    g = scene.left.mean(2).astype(np.uint8)
    g = g if grey == "2d" else g[:, :, None]
    for left, right, name in ((g, scene.right, "left"), (scene.left, g, "right")):
        with pytest.raises(VisionError, match=rf"{name} is a grey image .*expected an RGB \(H, W, 3\) uint8 image"):
            run_pipeline(left, right, scene.camera)


def _never(*args, **kwargs):
    raise AssertionError("the pipeline started although its arguments were bad")


@pytest.mark.parametrize("smooth_px", [-5, 51, 100000, 2.5, True])
def test_smooth_px_is_bounded_and_checked_before_any_work(scene, smooth_px, monkeypatch):
    monkeypatch.setattr("rosebot.vision.pipeline.compute_disparity", _never)
    with pytest.raises(VisionError, match=r"smooth_px must be an integer in 0\.\.50"):
        run_pipeline(scene.left, scene.right, scene.camera, mask=scene.mask, smooth_px=smooth_px)


def test_image_size_message_says_what_to_do_from_the_command_line_and_python(scene):
    cam = scene.camera.scaled(720, 480)
    with pytest.raises(VisionError) as e:
        run_pipeline(scene.left, scene.right, cam, mask=scene.mask)
    msg = str(e.value)
    assert "left is 360x240 px but the camera model is 720x480 px" in msg
    assert "give a camera.json for this image size" in msg and "camera.scaled(360, 240)" in msg


def test_the_matching_range_comes_from_the_camera_and_reaches_near_branches():
    """Branches ~0.3 m away at f = 787.5 px: 72-85 px of disparity, beyond the paper's 64, inside the camera's 160."""
    near = make_scene(seed=5, width=720, height=480, distance=0.35, n_branches=6)
    d_true = near.disparity[near.mask & np.isfinite(near.disparity)]
    assert 64 < np.percentile(d_true, 1) and np.max(d_true) < near.camera.num_disparities()
    res = run_pipeline(near.left, near.right, near.camera, mask=near.mask)
    assert np.nanmax(res.disparity[near.mask]) > 64
    gt = visible_skeleton_points(near.skeleton3d, near.camera, near.depth)
    assert reconstruction_metrics(res.reconstruction.points, gt)["accuracy_1cm"] > 0.8
