"""Input preprocessing of the segmentation network (paper section 5.1.1): HSV equalisation and standard
normalisation with the mean and standard deviation of the training set.

All images are RGB ``uint8`` arrays of shape ``(H, W, 3)`` (pixel rows, columns, channel).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from rosebot.vision.errors import VisionError

__all__ = ["Normalizer", "bounding_slices", "check_rgb", "check_mask", "equalize_hsv", "resize_rgb"]


def check_rgb(image: object, name: str) -> np.ndarray:
    """Return ``image`` as a C-contiguous (H, W, 3) uint8 RGB array, or raise VisionError naming ``name``."""
    if not isinstance(image, np.ndarray):
        raise VisionError(f"{name} must be a numpy array (H, W, 3) uint8 RGB, got {type(image).__name__}")
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        raise VisionError(f"{name} is a grey image of shape {image.shape}; expected an RGB (H, W, 3) uint8 image "
                          "(segmentation needs colour)")
    if image.ndim != 3 or image.shape[2] != 3:
        raise VisionError(f"{name} must have shape (H, W, 3) (RGB), got {image.shape}")
    if image.dtype != np.uint8:
        raise VisionError(f"{name} must be uint8 (0..255), got dtype {image.dtype}")
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise VisionError(f"{name} must be at least 8x8 pixels, got {image.shape[1]}x{image.shape[0]}")
    return np.ascontiguousarray(image)


def check_mask(mask: object, name: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Return ``mask`` as an (H, W) bool array (nonzero = True), or raise VisionError naming ``name``."""
    if not isinstance(mask, np.ndarray) or mask.ndim != 2:
        got = getattr(mask, "shape", type(mask).__name__)
        raise VisionError(f"{name} must be a 2D (H, W) mask array, got {got}")
    if shape is not None and mask.shape != tuple(shape):
        raise VisionError(f"{name} must have shape {tuple(shape)}, got {mask.shape}")
    return mask.astype(bool, copy=False) if mask.dtype == bool else mask != 0


def bounding_slices(mask: np.ndarray, pad: int = 0) -> tuple[slice, slice] | None:
    """Return (rows, cols) slices of the bounding box of ``mask`` grown by ``pad`` px, or None if it is empty."""
    rows = np.flatnonzero(mask.any(1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(0))
    h, w = mask.shape
    return (slice(max(rows[0] - pad, 0), min(rows[-1] + 1 + pad, h)),
            slice(max(cols[0] - pad, 0), min(cols[-1] + 1 + pad, w)))


def equalize_hsv(rgb: np.ndarray) -> np.ndarray:
    """Return the RGB uint8 image with its HSV value channel histogram-equalised (hue and saturation kept)."""
    rgb = check_rgb(rgb, "rgb")
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hsv[:, :, 2] = cv2.equalizeHist(np.ascontiguousarray(hsv[:, :, 2]))
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def resize_rgb(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    """Return the RGB image resampled to ``width`` x ``height`` pixels (area filter down, linear up)."""
    if rgb.shape[1] == width and rgb.shape[0] == height:
        return rgb
    shrink = width * height < rgb.shape[0] * rgb.shape[1]
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


@dataclass(frozen=True)
class Normalizer:
    """Standard normalisation ``(x - mean) / std`` per RGB channel, with statistics of the training set (0..255)."""

    mean: tuple[float, float, float]
    std: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.mean) != 3 or len(self.std) != 3:
            raise VisionError(f"Normalizer needs 3 means and 3 stds, got {self.mean!r}, {self.std!r}")
        if not all(np.isfinite(s) and s > 0 for s in self.std):
            raise VisionError(f"Normalizer.std must be positive, got {self.std!r}")

    @classmethod
    def fit(cls, images: Iterable[np.ndarray]) -> Normalizer:
        """Return the Normalizer with the per-channel mean and std (0..255 units) of the given RGB images."""
        total = np.zeros(3)
        total_sq = np.zeros(3)
        count = 0
        for img in images:
            px = check_rgb(img, "images[i]").reshape(-1, 3).astype(np.float64)
            total += px.sum(0)
            total_sq += (px * px).sum(0)
            count += px.shape[0]
        if count == 0:
            raise VisionError("images must hold at least one image to fit a Normalizer")
        mean = total / count
        std = np.sqrt(np.maximum(total_sq / count - mean * mean, 1e-6))
        return cls(mean=tuple(float(m) for m in mean), std=tuple(float(s) for s in std))

    def apply(self, rgb: np.ndarray) -> np.ndarray:
        """Return the normalised float32 image (H, W, 3): zero mean, unit std over the training set."""
        # OpenCV's per-channel scalar arithmetic: the same float32 operations as numpy's broadcast over the
        # last axis (identical values) but ~20x faster at 704x480 (0.25 against 5 ms).
        mean = np.asarray(self.mean, dtype=np.float32)
        inv_std = 1.0 / np.asarray(self.std, dtype=np.float32)
        out = np.array(rgb, dtype=np.float32, order="C")  # always a copy: the input is never changed
        if out.ndim != 3 or out.shape[2] != 3:
            raise VisionError(f"rgb must have shape (H, W, 3), got {out.shape}")
        cv2.subtract(out, (*map(float, mean), 0.0), dst=out)
        cv2.multiply(out, (*map(float, inv_std), 0.0), dst=out)
        return out

    def to_dict(self) -> dict:
        """Return the statistics as a JSON-ready dict (0..255 units)."""
        return {"mean": list(self.mean), "std": list(self.std)}

    @classmethod
    def from_dict(cls, d: dict) -> Normalizer:
        """Return a Normalizer from a dict with ``mean`` and ``std`` lists of 3 floats."""
        try:
            return cls(mean=tuple(float(x) for x in d["mean"]), std=tuple(float(x) for x in d["std"]))
        except (KeyError, TypeError) as e:
            raise VisionError(f"normalizer dict must hold 'mean' and 'std' lists of 3 floats, got {d!r}") from e
