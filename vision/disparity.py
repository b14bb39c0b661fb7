"""Stereo disparity (paper section 3.2): OpenCV block matching with the paper's parameters, SGBM as an option.

Disparity is ``u_left - u_right`` in pixels of the left image, float32, with OpenCV's 1/16 px sub-pixel
steps kept, and NaN where the matcher found no reliable match (``d = fx * B / z``, see camera.py).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from rosebot.vision.errors import VisionError, check_choice
from rosebot.vision.preprocess import bounding_slices, check_mask

__all__ = ["BM_BLOCK_PX", "METHODS", "check_stereo_pair", "compute_disparity", "left_band_px", "load_disparity",
           "masked_disparity", "to_grey"]

METHODS = ("bm", "sgbm")
#: Block-matching window (px): the paper's 15 (re-tuned at f = 600 px: 9-21 px changed the 3D error by < 0.1 mm).
BM_BLOCK_PX = 15


def check_stereo_pair(left: object, right: object) -> tuple[np.ndarray, np.ndarray]:
    """Return the validated pair (same shape, both (H, W, 3) RGB or both (H, W) grey, uint8), else raise."""
    for name, img in (("left", left), ("right", right)):
        if not isinstance(img, np.ndarray):
            raise VisionError(f"{name} must be a numpy image array, got {type(img).__name__}")
        if img.dtype != np.uint8:
            raise VisionError(f"{name} must be a uint8 image, got dtype {img.dtype}")
        if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
            raise VisionError(f"{name} must be (H, W, 3) RGB or (H, W) grey, got shape {img.shape}")
    if left.ndim != right.ndim:
        kinds = ["grey" if a.ndim == 2 else "colour" for a in (left, right)]
        raise VisionError(f"left is {kinds[0]} {left.shape} but right is {kinds[1]} {right.shape}; "
                           "expected both RGB (H, W, 3) or both grey (H, W)")
    if left.shape != right.shape:
        raise VisionError(f"left and right must have the same shape (a rectified pair), got {left.shape} "
                           f"and {right.shape}")
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def to_grey(img: np.ndarray) -> np.ndarray:
    """Return the uint8 grey (H, W) version of an RGB (H, W, 3) or grey image."""
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)


def left_band_px(num_disparities: int, block_size: int = BM_BLOCK_PX, min_disparity: int = 0) -> int:
    """Return the width (px) of the left band where OpenCV's matchers alone return no disparity."""
    return num_disparities + min_disparity + block_size // 2


def _matcher(method: str, num_disparities: int, block_size: int, min_disparity: int, channels: int):
    if method == "bm":
        m = cv2.StereoBM.create(numDisparities=num_disparities, blockSize=block_size)
        m.setMinDisparity(min_disparity)
        m.setPreFilterType(cv2.STEREO_BM_PREFILTER_XSOBEL)
        m.setPreFilterCap(31)
        m.setTextureThreshold(10)
        m.setUniquenessRatio(15)
        m.setSpeckleWindowSize(100)
        m.setSpeckleRange(32)
        m.setDisp12MaxDiff(1)  # the paper's left/right consistency check
        return m
    area = block_size * block_size * channels
    return cv2.StereoSGBM.create(
        minDisparity=min_disparity,
        numDisparities=num_disparities,
        blockSize=block_size,
        P1=8 * area,
        P2=32 * area,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=32,
        preFilterCap=63,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )


def compute_disparity(
    left: np.ndarray,
    right: np.ndarray,
    method: str = "bm",
    num_disparities: int = 64,
    block_size: int | None = None,
    min_disparity: int = 0,
    recover_left_band: bool = True,
) -> np.ndarray:
    """Return the left-image disparity (H, W) float32 in pixels (1/16 px steps), NaN where unmatched.

    ``method`` is ``"bm"`` (the paper: 15 px window, 64 disparities) or ``"sgbm"`` (5 px window by default);
    a camera's own range is :meth:`CameraModel.num_disparities <rosebot.vision.camera.CameraModel.num_disparities>`.
    OpenCV's matchers return nothing in the left band of ``num_disparities + min_disparity - 1`` columns
    plus half the window, where some candidates would fall left of the right image (19 % of a 720 px image
    at 128). ``recover_left_band=True`` (not in the paper) pads both images on the left by edge replication,
    so that a band pixel whose match does lie in the right image gets it (measured on 40 views of the
    default dataset at f = 600: band coverage 0.4 % -> 36 %, correct to 1 px 0.4 % -> 30 %, at ~3 ms).
    """
    check_choice("method", method, METHODS)
    left, right = check_stereo_pair(left, right)
    if block_size is None:
        block_size = BM_BLOCK_PX if method == "bm" else 5
    if num_disparities <= 0 or num_disparities % 16:
        raise VisionError(f"num_disparities must be a positive multiple of 16, got {num_disparities}")
    lo = 5 if method == "bm" else 1
    if block_size % 2 == 0 or not (lo <= block_size <= 255):
        raise VisionError(f"block_size must be odd and in {lo}..255 for method={method!r}, got {block_size}")
    if min_disparity < 0:
        raise VisionError(f"min_disparity must be >= 0, got {min_disparity}")
    h, w = left.shape[:2]
    if w <= num_disparities + min_disparity + block_size or h <= block_size:
        raise VisionError(f"images of {w}x{h} px are too small for num_disparities={num_disparities} and "
                           f"block_size={block_size}; expected width > {num_disparities + min_disparity + block_size}")
    if method == "bm":
        a, b = to_grey(left), to_grey(right)
        channels = 1
    else:
        a, b = left, right
        channels = 1 if left.ndim == 2 else 3
    pad = left_band_px(num_disparities, block_size, min_disparity) if recover_left_band else 0
    if pad:
        a = cv2.copyMakeBorder(a, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        b = cv2.copyMakeBorder(b, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = _matcher(method, num_disparities, block_size, min_disparity, channels).compute(a, b)[:, pad:]
    disp = raw.astype(np.float32) * np.float32(1.0 / 16.0)
    disp[raw < min_disparity * 16] = np.nan  # OpenCV marks unmatched pixels with (minDisparity - 1) * 16
    return disp


def masked_disparity(
    left: np.ndarray,
    right: np.ndarray,
    mask: np.ndarray,
    num_disparities: int = 64,
    radius: int = 2,
    uniqueness: float = 0.05,
    min_support: int = 4,
    search: tuple[int, int] | None = None,
) -> np.ndarray:
    """Return disparity (H, W) float32 px on ``mask`` pixels by segmentation-masked block matching, NaN elsewhere.

    Not in the paper: a 15 px block-matching window over a 2-3 px wide branch is mostly background, so
    BM often returns the background's disparity on thin branches. Here the cost of disparity ``d`` at a
    branch pixel is the mean absolute grey difference ``|L(p) - R(p - d)|`` over the *branch* pixels of the
    ``(2 radius + 1)²`` window only (the left mask selects the support, as in adaptive-support-weight
    matching). Winner-take-all with a parabola fit gives sub-pixel values; a pixel is NaN when its best
    cost is not ``uniqueness`` better than every cost beyond ±1 px, or its window holds fewer than
    ``min_support`` branch pixels. ``search = (lo, hi)`` limits the candidates to ``lo <= d < hi`` px
    (default: ``0 .. num_disparities``). The default 5x5 window (``radius=2``) was re-tuned at f = 600 px on
    ground-truth masks of 40 training views: 3D mean 0.79 -> 0.69 cm and cut localisation 84.8 -> 86.4 %
    against the 9x9 window chosen at f = 300 px.
    """
    left, right = check_stereo_pair(left, right)
    m = check_mask(mask, "mask", left.shape[:2])
    if num_disparities <= 0:
        raise VisionError(f"num_disparities must be positive, got {num_disparities}")
    if radius < 1:
        raise VisionError(f"radius must be >= 1 px, got {radius}")
    lo, hi = (0, num_disparities) if search is None else (int(search[0]), int(search[1]))
    if not (0 <= lo < hi <= num_disparities):
        raise VisionError(f"search must satisfy 0 <= lo < hi <= num_disparities={num_disparities}, got {search}")
    h, w = m.shape
    out = np.full((h, w), np.nan, np.float32)
    box = bounding_slices(m, pad=radius)
    if box is None:
        return out
    rs, cs = box
    n_d = num_disparities
    lg = to_grey(left)[rs, cs]
    rg = cv2.copyMakeBorder(to_grey(right), 0, 0, n_d, 0, cv2.BORDER_CONSTANT, value=0)
    m8 = m[rs, cs].astype(np.uint8)
    k = (2 * radius + 1, 2 * radius + 1)
    support = cv2.boxFilter(m8, cv2.CV_32F, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    mv, mu = np.nonzero(m8)
    if mv.size == 0:
        return out
    flat = mv * m8.shape[1] + mu
    ww = lg.shape[1]
    n_c = hi - lo
    cost = np.empty((n_c, mv.size), np.float32)
    col = mu + cs.start
    rg = rg[rs]
    # Window sums of |L - R| <= (2 radius + 1)^2 * 255 fit uint16 for radius <= 7: OpenCV's integer box
    # filter is ~2x faster than the float one and the sums are the same integers.
    depth = cv2.CV_16U if (2 * radius + 1) ** 2 * 255 < 2**16 else cv2.CV_32F
    for i in range(n_c):
        d = lo + i
        c0 = cs.start + n_d - d
        diff = cv2.multiply(cv2.absdiff(lg, rg[:, c0 : c0 + ww]), m8)
        cost[i] = cv2.boxFilter(diff, depth, k, normalize=False, borderType=cv2.BORDER_CONSTANT).ravel()[flat]
        cost[i, col < d] = np.inf  # the match would lie left of the right image
    cost /= np.maximum(support.ravel()[flat], 1e-6)[None]
    idx = np.arange(mv.size)
    best = cost.argmin(0)
    c_best = cost[best, idx]
    c_lo = cost[np.maximum(best - 1, 0), idx]
    c_hi = cost[np.minimum(best + 1, n_c - 1), idx]
    with np.errstate(invalid="ignore"):  # inf - inf next to candidates left of the right image
        curv = c_lo - 2 * c_best + c_hi
    inner = (best > 0) & (best < n_c - 1) & np.isfinite(curv) & (curv > 1e-6)
    offset = np.zeros(mv.size, np.float32)
    offset[inner] = np.clip(0.5 * (c_lo[inner] - c_hi[inner]) / curv[inner], -0.5, 0.5)
    for o in (-1, 0, 1):
        cost[np.clip(best + o, 0, n_c - 1), idx] = np.inf
    second = cost.min(0)
    edge = ((best == 0) & (lo > 0)) | ((best == n_c - 1) & (hi < n_d))  # the minimum may lie outside search
    ok = np.isfinite(c_best) & (second * (1.0 - uniqueness) > c_best) & (support[mv, mu] >= min_support) & ~edge
    vals = np.full(mv.size, np.nan, np.float32)
    vals[ok] = (lo + best + offset)[ok]
    out[mv + rs.start, col] = vals
    return out


def load_disparity(path: str | Path) -> np.ndarray:
    """Return a disparity map (H, W) float32 in pixels, NaN where unknown, read from a file.

    ``.npy``: float pixels as ``rosebot vision disparity`` and datasets write them (NaN or inf unknown);
    ``.pfm``: Middlebury ground truth (inf unknown); ``.png``: 16-bit KITTI ground truth (disparity x 256,
    0 unknown). Negative values count as unknown in every format.
    """
    p = Path(path)
    if not p.is_file():
        raise VisionError(f"disparity file {str(p)!r} does not exist")
    kind = p.suffix.lower()
    if kind == ".npy":
        try:
            d = np.load(p, allow_pickle=False)
        except ValueError as e:
            raise VisionError(f"{str(p)!r} is not a numeric .npy array: {e}") from e
    elif kind in (".pfm", ".png"):
        d = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if d is None:
            raise VisionError(f"could not read {str(p)!r} as a {kind[1:].upper()} image")
        if kind == ".png":
            if d.dtype != np.uint16 or d.ndim != 2:
                raise VisionError(f"{str(p)!r} must be a 16-bit single-channel PNG (KITTI: disparity x 256, "
                                   f"0 = unknown), got {d.dtype} of shape {d.shape}")
            d = np.where(d > 0, d.astype(np.float32) / np.float32(256.0), np.float32(np.nan))
    else:
        raise VisionError(f"disparity file {str(p)!r}: expected .npy, .pfm (Middlebury) or .png (KITTI 16-bit)")
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2 or d.dtype.kind not in "fiu":
        raise VisionError(f"{str(p)!r} must hold a 2D numeric disparity map, got {d.dtype} of shape {d.shape}")
    d = d.astype(np.float32)
    d[~np.isfinite(d) | (d < 0)] = np.nan
    return d
