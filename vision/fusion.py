"""Combining segmentation and disparity (paper section 3.3).

* :func:`improve_segmentation` (S' of Algorithm 2): segmented fragments that lie in one disparity "blob"
  (a connected region of valid, smoothly varying block-matching disparity) are joined by a straight line of
  connection when such a line between their pixels stays inside the blob.
* :func:`improve_disparity` (D'): branch pixels without disparity get the inverse-distance-weighted mean of
  the valid disparities of the branch pixels around them; those with no such neighbour stay NaN (dropped).
"""

from __future__ import annotations

import cv2
import numpy as np

from rosebot.vision.errors import RosebotError
from rosebot.vision.preprocess import bounding_slices, check_mask

__all__ = ["branch_disparity", "disparity_blobs", "improve_disparity", "improve_segmentation"]


def _check_disparity(disparity: object, shape: tuple[int, int] | None = None) -> np.ndarray:
    if not isinstance(disparity, np.ndarray) or disparity.ndim != 2 or disparity.dtype.kind != "f":
        got = (getattr(disparity, "shape", type(disparity).__name__), getattr(disparity, "dtype", None))
        raise RosebotError(f"disparity must be a 2D float array (pixels, NaN = unknown), got {got}")
    if shape is not None and disparity.shape != tuple(shape):
        raise RosebotError(f"disparity must have the mask's shape {tuple(shape)}, got {disparity.shape}")
    return disparity.astype(np.float32, copy=False)


def disparity_blobs(disparity: np.ndarray, tolerance: float = 1.0) -> np.ndarray:
    """Return int32 blob labels (H, W) of the disparity map: 8-connected valid regions without jumps > tolerance px.

    Label 0 is for invalid pixels and for pixels on a disparity discontinuity.
    """
    d = _check_disparity(disparity)
    valid = np.isfinite(d)
    k = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(np.where(valid, d, -1e6).astype(np.float32), k)
    lo = cv2.erode(np.where(valid, d, 1e6).astype(np.float32), k)
    smooth = valid & ((hi - lo) <= tolerance)
    _, labels = cv2.connectedComponents(smooth.astype(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    return labels


def _line_pixels(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = int(np.ceil(np.abs(q - p).max())) + 1
    t = np.linspace(0.0, 1.0, n)
    pts = np.rint(p[None] + t[:, None] * (q - p)[None]).astype(int)
    return pts[:, 0], pts[:, 1]


class _UnionFind:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, a: int) -> int:
        while self.parent[a] != a:
            self.parent[a] = self.parent[self.parent[a]]
            a = self.parent[a]
        return a

    def union(self, a: int, b: int) -> bool:
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self.parent[rb] = ra
        return True


def improve_segmentation(
    mask: np.ndarray,
    disparity: np.ndarray,
    max_gap: float = 40.0,
    tolerance: float = 1.0,
) -> np.ndarray:
    """Return the bool mask (H, W) with fragments of one disparity blob joined by lines of connection.

    Two fragments (8-connected components of ``mask``) are joined when the straight segment between their
    closest pixels, at most ``max_gap`` px long, lies inside one disparity blob (see :func:`disparity_blobs`)
    or the mask; the bridge is the convex hull of the two fragment ends, so it is as wide as the branch
    there. Pairs are joined shortest gap first; fragments already connected are not joined again.
    """
    m = check_mask(mask, "mask")
    d = _check_disparity(disparity, m.shape)
    out = m.copy()
    box = bounding_slices(m, pad=int(np.ceil(max_gap)) + 2)  # nothing is joined farther out than max_gap
    if box is not None:
        out[box] = _join_fragments(m[box], d[box], max_gap, tolerance)
    return out


def _join_fragments(m: np.ndarray, d: np.ndarray, max_gap: float, tolerance: float) -> np.ndarray:
    n, comp = cv2.connectedComponents(m.astype(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    out = m.copy()
    if n <= 2:
        return out
    blobs = disparity_blobs(d, tolerance)
    # Nearest fragment pixel of every pixel; where two neighbouring pixels are nearest to different fragments
    # (a Voronoi edge), their two nearest pixels are a candidate closest pair of those fragments.
    dist, lab = cv2.distanceTransformWithLabels((~m).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    zv, zu = np.nonzero(m)  # OpenCV numbers the mask pixels 1.. in raster order
    iv, iu = zv[lab - 1], zu[lab - 1]
    near = dist <= max_gap / 2 + 1
    owner = comp[iv, iu]
    cand = []
    for dv, du in ((0, 1), (1, 0), (1, 1), (1, -1)):
        h, w = m.shape
        a = (slice(0, h - dv), slice(max(-du, 0), w - max(du, 0)))
        b = (slice(dv, h), slice(max(du, 0), w - max(-du, 0)))
        edge = (owner[a] != owner[b]) & near[a] & near[b]
        cand.append(np.column_stack([owner[a][edge], owner[b][edge], iv[a][edge], iu[a][edge], iv[b][edge],
                                     iu[b][edge]]))
    c = np.concatenate(cand)
    if len(c) == 0:
        return out
    swap = c[:, 0] > c[:, 1]
    c[swap] = c[swap][:, [1, 0, 4, 5, 2, 3]]
    gap = np.hypot(c[:, 2] - c[:, 4], c[:, 3] - c[:, 5])
    same_blob = (blobs[c[:, 2], c[:, 3]] > 0) & (blobs[c[:, 2], c[:, 3]] == blobs[c[:, 4], c[:, 5]])
    keep = (gap <= max_gap) & same_blob
    c, gap = c[keep], gap[keep]
    if len(c) == 0:
        return out
    order = np.lexsort((gap, c[:, 1], c[:, 0]))  # per fragment pair, the closest candidate first
    c, gap = c[order], gap[order]
    first = np.r_[True, (c[1:, 0] != c[:-1, 0]) | (c[1:, 1] != c[:-1, 1])]
    c, gap = c[first], gap[first]
    local_half = cv2.dilate(cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3), np.ones((7, 7), np.uint8))
    uf = _UnionFind(n)
    bridge = np.zeros(m.shape, np.uint8)
    for k in np.argsort(gap, kind="stable"):
        a, b, pv, pu, qv, qu = (int(x) for x in c[k])
        if uf.find(a) == uf.find(b):
            continue
        blob = blobs[pv, pu]
        rr, cc = _line_pixels(np.array([pv, pu], float), np.array([qv, qu], float))
        if not ((blobs[rr, cc] == blob) | m[rr, cc]).all():
            continue
        uf.union(a, b)
        # Bridge with the convex hull of the two fragment ends (their pixels within one local branch width
        # of the connection's end points): as wide and as oriented as the branch there.
        cap = np.concatenate([_end_cap(comp, a, pv, pu, 2 * local_half[pv, pu] + 1),
                              _end_cap(comp, b, qv, qu, 2 * local_half[qv, qu] + 1)])
        cv2.fillConvexPoly(bridge, cv2.convexHull(cap[:, ::-1].astype(np.int32)), 1)
    return out | bridge.astype(bool)


def _end_cap(comp: np.ndarray, label: int, v: int, u: int, radius: float) -> np.ndarray:
    r = int(np.ceil(radius))
    v0, u0 = max(v - r, 0), max(u - r, 0)
    pts = np.argwhere(comp[v0 : v + r + 1, u0 : u + r + 1] == label) + np.array([v0, u0])
    return pts[np.hypot(pts[:, 0] - v, pts[:, 1] - u) <= radius]


def improve_disparity(disparity: np.ndarray, mask: np.ndarray, radius: int = 5, power: float = 2.0) -> np.ndarray:
    """Return the disparity (H, W) float32 px with branch holes filled by IDW of branch neighbours.

    A pixel of ``mask`` without disparity gets ``sum(w_k d_k) / sum(w_k)``, ``w_k = 1 / r_k**power``, over the
    valid-disparity mask pixels ``k`` within ``radius`` px (square window); without any it stays NaN.
    Pixels outside the mask keep their input value.
    """
    m = check_mask(mask, "mask")
    d = _check_disparity(disparity, m.shape)
    if radius < 1:
        raise RosebotError(f"radius must be >= 1 px, got {radius}")
    if power <= 0:
        raise RosebotError(f"power must be positive, got {power}")
    out = d.copy()
    box = bounding_slices(m, pad=radius)  # the window never reaches farther than radius from the mask
    if box is None:
        return out
    m, d = m[box], d[box]
    valid = np.isfinite(d)
    holes = m & ~valid
    if not holes.any():
        return out
    src = m & valid
    yy, xx = np.mgrid[-radius : radius + 1, -radius : radius + 1].astype(np.float32)
    r = np.hypot(yy, xx)
    r[radius, radius] = np.inf
    kernel = (1.0 / r**power).astype(np.float32)
    num = cv2.filter2D(np.where(src, d, 0).astype(np.float32), -1, kernel, borderType=cv2.BORDER_CONSTANT)
    den = cv2.filter2D(src.astype(np.float32), -1, kernel, borderType=cv2.BORDER_CONSTANT)
    fill = holes & (den > 1e-6)
    sub = out[box]
    sub[fill] = num[fill] / den[fill]
    return out


def branch_disparity(disparity: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Return the disparity (H, W) float32 px kept only on ``mask`` pixels, NaN elsewhere (paper figure 13)."""
    m = check_mask(mask, "mask")
    d = _check_disparity(disparity, m.shape)
    return np.where(m, d, np.float32(np.nan)).astype(np.float32)
