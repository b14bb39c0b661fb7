"""Section 3.3 on hand-drawn arrays: joining fragments in one disparity blob, IDW disparity filling."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.vision.errors import VisionError
from rosebot.vision.fusion import branch_disparity, disparity_blobs, improve_disparity, improve_segmentation


def _bar_with_gap(gap=(20, 26)):
    mask = np.zeros((20, 50), bool)
    mask[8:12, 5:45] = True
    mask[:, gap[0] : gap[1]] = False
    return mask


def test_fragments_in_one_blob_are_joined_by_a_line():
    mask = _bar_with_gap()
    disp = np.full(mask.shape, np.nan, np.float32)
    disp[6:14, 3:47] = 30.0  # one BM blob covering the whole branch, a little wider
    out = improve_segmentation(mask, disp)
    assert out[8:12, 20:26].mean() > 0.7  # the gap is bridged
    assert out[mask].all()  # nothing removed
    assert not out[:5].any() and not out[15:].any()  # nothing far from the branch added


def test_fragments_with_different_disparity_stay_apart():
    mask = _bar_with_gap()
    disp = np.full(mask.shape, np.nan, np.float32)
    disp[6:14, 3:23] = 30.0
    disp[6:14, 23:47] = 40.0  # a depth jump: two blobs
    out = improve_segmentation(mask, disp)
    assert np.array_equal(out, mask)


def test_fragments_farther_than_max_gap_stay_apart():
    mask = _bar_with_gap((10, 40))
    disp = np.full(mask.shape, np.nan, np.float32)
    disp[6:14, 3:47] = 30.0
    assert np.array_equal(improve_segmentation(mask, disp, max_gap=20), mask)
    assert not np.array_equal(improve_segmentation(mask, disp, max_gap=40), mask)


def test_a_line_leaving_the_blob_is_not_drawn():
    mask = _bar_with_gap()
    disp = np.full(mask.shape, np.nan, np.float32)
    disp[6:14, 3:47] = 30.0
    disp[:, 22:24] = np.nan  # the blob is cut between the fragments
    assert np.array_equal(improve_segmentation(mask, disp), mask)


def test_disparity_blobs_split_at_jumps():
    disp = np.full((5, 10), 10.0, np.float32)
    disp[:, 5:] = 20.0
    labels = disparity_blobs(disp, tolerance=1.0)
    assert labels[2, 1] != labels[2, 8] and labels[2, 1] > 0 and labels[2, 8] > 0
    assert (labels[:, 4:6] == 0).all()  # the discontinuity itself belongs to no blob


def test_idw_fills_holes_from_branch_neighbours_only():
    mask = np.zeros((9, 9), bool)
    mask[4, :] = True
    disp = np.full((9, 9), 50.0, np.float32)  # background disparity next to the branch
    disp[4, :] = 10.0
    disp[4, 4] = np.nan
    out = improve_disparity(disp, mask, radius=2)
    assert out[4, 4] == pytest.approx(10.0)  # the 50 px background around is not used
    assert np.array_equal(out[mask & np.isfinite(disp)], disp[mask & np.isfinite(disp)])


def test_idw_weights_by_inverse_distance():
    mask = np.zeros((1, 7), bool)
    mask[0, :] = True
    disp = np.full((1, 7), np.nan, np.float32)
    disp[0, 2] = 10.0  # 1 px from the hole at column 3
    disp[0, 5] = 40.0  # 2 px away
    out = improve_disparity(disp, mask, radius=2, power=2.0)
    assert out[0, 3] == pytest.approx((10 / 1 + 40 / 4) / (1 + 1 / 4), rel=1e-5)


def test_pixels_without_neighbours_are_dropped():
    mask = np.zeros((20, 20), bool)
    mask[2, 2:18] = True
    disp = np.full((20, 20), np.nan, np.float32)
    disp[2, 2:4] = 7.0
    out = improve_disparity(disp, mask, radius=3)
    assert np.isfinite(out[2, 4:7]).all() and np.isnan(out[2, 8:]).all()
    only = branch_disparity(out, mask)
    assert np.isnan(only[~mask]).all()


def test_bad_input():
    with pytest.raises(VisionError, match="disparity"):
        improve_disparity(np.zeros((4, 4), np.uint8), np.zeros((4, 4), bool))
    with pytest.raises(VisionError, match="shape"):
        improve_segmentation(np.zeros((4, 4), bool), np.zeros((5, 4), np.float32))
    with pytest.raises(VisionError, match="mask"):
        improve_disparity(np.zeros((4, 4), np.float32), np.zeros((4, 4, 3), bool))


def test_vectorised_line_check_rasterises_as_linspace():
    from rosebot.vision.fusion import _lines_inside

    rng = np.random.default_rng(7)
    blobs = rng.integers(0, 3, (40, 60)).astype(np.int32)
    mask = rng.random((40, 60)) < 0.2
    p = rng.integers(0, 40, (300, 2))
    q = np.clip(p + rng.integers(-12, 13, (300, 2)), 0, [39, 59])
    q[:5] = p[:5]  # zero-length segments
    ok = _lines_inside(p[:, 0], p[:, 1], q[:, 0], q[:, 1], blobs, mask)
    for k in range(len(p)):
        n = int(np.abs(q[k] - p[k]).max()) + 1
        t = np.linspace(0.0, 1.0, n)
        px = np.rint(p[k][None] + t[:, None] * (q[k] - p[k])[None]).astype(int)
        ref = ((blobs[px[:, 0], px[:, 1]] == blobs[p[k][0], p[k][1]]) | mask[px[:, 0], px[:, 1]]).all()
        assert ok[k] == ref, k
    assert ok.any() and not ok.all()
