"""Skeletonisation of the branch mask (paper section 3.4 and 5.3), with scikit-image.

Methods: ``zhang_suen`` (the paper's choice, :func:`skimage.morphology.skeletonize`), ``thin`` (parallel
thinning, :func:`skimage.morphology.thin`), ``medial_axis`` (:func:`skimage.morphology.medial_axis`) and
``voxel_3d``: the mask is lifted to a voxel grid (row, column, disparity layer) and thinned in 3D (Lee's
method, 26-neighbourhood), then projected back to the image.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from skimage.morphology import medial_axis, skeletonize, thin

from rosebot.vision.errors import VisionError, check_choice
from rosebot.vision.preprocess import bounding_slices, check_mask

__all__ = ["SKELETON_METHODS", "skeletonize_mask"]

SKELETON_METHODS = ("zhang_suen", "thin", "medial_axis", "voxel_3d")


def _voxel_skeleton(mask: np.ndarray, disparity: np.ndarray, layer_px: float) -> np.ndarray:
    valid = mask & np.isfinite(disparity)
    out = np.zeros(mask.shape, bool)
    if not valid.any():
        return out
    vs, us = np.nonzero(valid)
    v0, v1, u0, u1 = vs.min(), vs.max() + 1, us.min(), us.max() + 1
    layer = np.floor(disparity[vs, us] / layer_px).astype(int)
    layer -= layer.min()
    vol = np.zeros((v1 - v0 + 2, u1 - u0 + 2, int(layer.max()) + 3), bool)  # one voxel of padding
    vol[vs - v0 + 1, us - u0 + 1, layer + 1] = True
    sk = skeletonize(vol)  # 3D input: Lee's method
    # scikit-image issue #3757: Lee's 3D thinning deletes some objects of even thickness entirely. A voxel
    # component left without any skeleton voxel gets the 2D (Zhang-Suen) skeleton of its projection.
    comp, n = ndimage.label(vol, structure=np.ones((3, 3, 3), bool))
    if n:
        kept = np.zeros(n + 1, bool)
        kept[comp[sk]] = True
        lost = ~kept
        lost[0] = False
        if lost[1:].any():
            sk |= (skeletonize(lost[comp].any(axis=2))[:, :, None] & lost[comp])
    sv, su, _ = np.nonzero(sk)
    out[sv + v0 - 1, su + u0 - 1] = True
    return out


def skeletonize_mask(
    mask: np.ndarray, method: str = "zhang_suen", disparity: np.ndarray | None = None, layer_px: float = 1.0,
    rng: int | np.random.Generator = 0,
) -> np.ndarray:
    """Return the one-pixel-wide bool skeleton (H, W) of a branch mask by ``method``.

    ``voxel_3d`` needs ``disparity`` (px, NaN = unknown); its layers are ``layer_px`` disparity pixels thick.
    ``rng`` (a seed or Generator) orders ``medial_axis``'s tie-breaking, which is random in scikit-image;
    the default seed makes it repeatable. The other methods are deterministic.
    """
    check_choice("method", method, SKELETON_METHODS)
    m = check_mask(mask, "mask")
    if method in ("zhang_suen", "thin", "medial_axis"):
        out = np.zeros(m.shape, bool)
        box = bounding_slices(m, pad=1)  # thinning is local: the bounding box gives the same skeleton, faster
        if box is not None:
            if method == "medial_axis":
                out[box] = medial_axis(m[box], rng=rng)
            else:
                out[box] = (skeletonize if method == "zhang_suen" else thin)(m[box])
        return out
    if disparity is None:
        raise VisionError("method='voxel_3d' needs disparity= (H, W) float pixels")
    if not isinstance(disparity, np.ndarray) or disparity.shape != m.shape:
        raise VisionError(f"disparity must have the mask's shape {m.shape}, got {getattr(disparity, 'shape', None)}")
    if layer_px <= 0:
        raise VisionError(f"layer_px must be positive, got {layer_px}")
    return _voxel_skeleton(m, disparity.astype(np.float32, copy=False), float(layer_px))
