"""HSV equalisation and standard normalisation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rosebot.vision.errors import VisionError
from rosebot.vision.preprocess import Normalizer, check_rgb, equalize_hsv


def test_equalize_hsv_spreads_value_and_keeps_hue():
    rng = np.random.default_rng(0)
    v = rng.integers(100, 140, size=(40, 60)).astype(np.uint8)
    hsv = np.dstack([np.full_like(v, 60), np.full_like(v, 200), v])  # one hue (green), low contrast
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    out = equalize_hsv(rgb)
    out_hsv = cv2.cvtColor(out, cv2.COLOR_RGB2HSV)
    assert np.ptp(out_hsv[:, :, 2]) > 200  # full range after equalisation
    lit = out_hsv[:, :, 2] > 20  # hue is undefined on black pixels
    assert np.abs(out_hsv[:, :, 0][lit].astype(int) - 60).max() <= 2


def test_normalizer_fit_and_apply_give_zero_mean_unit_std():
    rng = np.random.default_rng(1)
    imgs = [rng.integers(0, 256, size=(16, 16, 3)).astype(np.uint8) for _ in range(3)]
    norm = Normalizer.fit(imgs)
    z = np.stack([norm.apply(i) for i in imgs])
    assert np.allclose(z.reshape(-1, 3).mean(0), 0, atol=1e-4)
    assert np.allclose(z.reshape(-1, 3).std(0), 1, atol=1e-3)
    assert Normalizer.from_dict(norm.to_dict()) == norm


@pytest.mark.parametrize(
    "img, words",
    [
        (np.zeros((20, 20), np.uint8), "grey"),
        (np.zeros((20, 20, 3), np.float32), "uint8"),
        (np.zeros((20, 20, 4), np.uint8), "(H, W, 3)"),
        ([[0]], "numpy array"),
    ],
)
def test_check_rgb_names_argument_and_expectation(img, words):
    with pytest.raises(VisionError, match="left") as e:
        check_rgb(img, "left")
    assert words in str(e.value)


def test_normalizer_rejects_bad_statistics():
    with pytest.raises(VisionError):
        Normalizer(mean=(0.0, 0.0, 0.0), std=(1.0, 0.0, 1.0))
    with pytest.raises(VisionError):
        Normalizer.fit([])


def test_normalizer_apply_is_the_float32_formula_and_leaves_its_input():
    rng = np.random.default_rng(4)
    norm = Normalizer(mean=(101.3, 110.7, 90.2), std=(50.1, 55.3, 45.9))
    for img in (rng.integers(0, 256, (37, 53, 3), dtype=np.uint8),
                rng.random((16, 24, 3)).astype(np.float32) * 255,
                rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)[:, ::2]):  # a non-contiguous view
        before = img.copy()
        ref = (img.astype(np.float32) - np.float32(norm.mean)) * (1.0 / np.float32(norm.std))
        out = norm.apply(img)
        assert out.dtype == np.float32 and out.flags.c_contiguous
        np.testing.assert_array_equal(out, ref)
        np.testing.assert_array_equal(img, before)
    with pytest.raises(VisionError, match="rgb must have shape"):
        norm.apply(np.zeros((4, 4), np.uint8))
