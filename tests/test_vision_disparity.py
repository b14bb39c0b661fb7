"""Block matching on synthetic pairs with a known disparity, and the bad-input contract."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rosebot.vision.disparity import compute_disparity
from rosebot.vision.errors import VisionError


def _textured(h=120, w=200, seed=0):
    rng = np.random.default_rng(seed)
    g = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), 1.2)
    g = ((g - g.min()) / np.ptp(g) * 255).astype(np.uint8)
    return np.dstack([g, np.roll(g, 3, 1), 255 - g])


def _shifted(img, d):
    """Right image of a fronto-parallel plane: right(u) = left(u + d)."""
    h, w = img.shape[:2]
    mx, my = np.meshgrid(np.arange(w, dtype=np.float32) + d, np.arange(h, dtype=np.float32))
    return cv2.remap(img, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


@pytest.mark.parametrize("method", ["bm", "sgbm"])
@pytest.mark.parametrize("d_true", [20.0, 12.5])
def test_known_shift_is_recovered_with_subpixel_precision(method, d_true):
    left = _textured()
    d = compute_disparity(left, _shifted(left, d_true), method=method)
    assert d.dtype == np.float32 and d.shape == left.shape[:2]
    core = d[20:-20, 90:-20]
    assert np.isfinite(core).mean() > 0.9
    assert abs(np.nanmedian(core) - d_true) < 0.25
    frac = np.nanmedian(core) % 1.0
    if d_true % 1:  # half-pixel shift: the 1/16 px steps are kept, not rounded to whole pixels
        assert 0.2 < frac < 0.8


@pytest.mark.parametrize("method", ["bm", "sgbm"])
def test_the_left_band_is_recovered_where_its_match_is_in_the_right_image(method):
    left = _textured()
    right = _shifted(left, 20.0)
    plain = compute_disparity(left, right, method=method, recover_left_band=False)
    assert np.isnan(plain[:, :40]).all()  # OpenCV: nothing left of numDisparities (+ half the window)
    d = compute_disparity(left, right, method=method)
    band = d[20:-20, 20:64]  # matches at u - 20 >= 0: inside the right image
    assert np.mean(np.abs(band - 20.0) < 0.5) > 0.95
    found = d[20:-20, :64][np.isfinite(d[20:-20, :64])]
    assert np.mean(np.abs(found - 20.0) < 0.5) > 0.95  # what the band returns is right, not padding
    np.testing.assert_array_equal(d[:, 80:], plain[:, 80:])  # away from the band nothing changes


def test_unmatched_pixels_are_nan():
    flat = np.full((120, 200, 3), 128, np.uint8)  # no texture: nothing to match, with or without the band
    assert np.isnan(compute_disparity(flat, flat)).all()
    assert np.isnan(compute_disparity(flat, flat, recover_left_band=False)).all()


def test_grey_pairs_work_too():
    left = cv2.cvtColor(_textured(), cv2.COLOR_RGB2GRAY)
    d = compute_disparity(left, _shifted(left, 16.0))
    assert abs(np.nanmedian(d[20:-20, 90:-20]) - 16.0) < 0.25


@pytest.mark.parametrize(
    "left, right, kwargs, words",
    [
        (np.zeros((100, 200, 3), np.uint8), np.zeros((100, 190, 3), np.uint8), {}, "same shape"),
        (np.zeros((100, 200, 3), np.uint8), np.zeros((100, 200), np.uint8), {}, "grey"),
        (np.zeros((100, 200, 3), np.float32), np.zeros((100, 200, 3), np.float32), {}, "uint8"),
        (np.zeros((100, 200, 3), np.uint8), np.zeros((100, 200, 3), np.uint8), {"num_disparities": 50}, "multiple"),
        (np.zeros((100, 200, 3), np.uint8), np.zeros((100, 200, 3), np.uint8), {"block_size": 4}, "odd"),
        (np.zeros((30, 60, 3), np.uint8), np.zeros((30, 60, 3), np.uint8), {}, "too small"),
        (np.zeros((100, 200, 3), np.uint8), np.zeros((100, 200, 3), np.uint8), {"method": "dispnet"}, "bm"),
    ],
)
def test_bad_input_raises_rosebot_error(left, right, kwargs, words):
    with pytest.raises(VisionError, match=words):
        compute_disparity(left, right, **kwargs)


def _thin_bar_pair(d_bg=10.0, d_bar=30.0, width=3):
    """A textured background at d_bg and a thin textured vertical bar at d_bar in front of it."""
    h, w = 120, 220
    bg = _textured(h, w + 64, seed=1)
    bar_tex = _textured(h, 16, seed=2)[:, :width]
    u0 = 140
    def view(shift_bg, shift_bar):
        img = np.ascontiguousarray(_shifted(bg, shift_bg)[:, :w])
        img[:, u0 - int(shift_bar) : u0 - int(shift_bar) + width] = bar_tex
        return img
    left = view(0.0, 0.0)
    right = view(d_bg, d_bar)
    mask = np.zeros((h, w), bool)
    mask[:, u0 : u0 + width] = True
    return left, right, mask


def test_masked_matching_finds_a_thin_branch_in_front_of_texture():
    from rosebot.vision.disparity import masked_disparity

    left, right, mask = _thin_bar_pair()
    dm = masked_disparity(left, right, mask, radius=4)
    assert np.isnan(dm[~mask]).all()
    rows = slice(10, -10)
    got = dm[rows][mask[rows]]
    assert np.isfinite(got).mean() > 0.9
    assert np.nanmedian(np.abs(got - 30.0)) < 0.3
    bm = compute_disparity(left, right)[rows][mask[rows]]
    bm_err = np.where(np.isfinite(bm), np.abs(bm - 30.0), np.inf)
    assert np.mean(np.abs(got - 30.0) < 1) > np.mean(bm_err < 1)  # BM's 15 px window sees mostly background
    limited = masked_disparity(left, right, mask, radius=4, search=(20, 40))
    assert np.nanmedian(np.abs(limited[rows][mask[rows]] - 30.0)) < 0.3
    with pytest.raises(VisionError, match="search"):
        masked_disparity(left, right, mask, search=(40, 20))
