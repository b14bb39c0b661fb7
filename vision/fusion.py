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

from rosebot.vision.errors import VisionError
from rosebot.vision.preprocess import bounding_slices, check_mask

__all__ = ["branch_disparity", "disparity_blobs", "improve_disparity", "improve_segmentation"]


def _check_disparity(disparity: object, shape: tuple[int, int] | None = None) -> np.ndarray:
    if not isinstance(disparity, np.ndarray) or disparity.ndim != 2 or disparity.dtype.kind != "f":
        got = (getattr(disparity, "shape", type(disparity).__name__), getattr(disparity, "dtype", None))
        raise VisionError(f"disparity must be a 2D float array (pixels, NaN = unknown), got {got}")
    if shape is not None and disparity.shape != tuple(shape):
        raise VisionError(f"disparity must have the mask's shape {tuple(shape)}, got {disparity.shape}")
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
    h, w = m.shape
    # Nearest fragment pixel of every pixel; where two neighbouring pixels are nearest to different fragments
    # (a Voronoi edge), their two nearest pixels are a candidate closest pair of those fragments.
    dist, lab = cv2.distanceTransformWithLabels((~m).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    nearest = np.flatnonzero(m)[lab - 1]  # flat index of the nearest mask pixel (OpenCV numbers them in raster order)
    owner = comp.ravel()[nearest].reshape(h, w)
    owner[dist > max_gap / 2 + 1] = -1  # too far from any fragment to lie between two within max_gap
    nearest = nearest.reshape(h, w)
    pairs = []
    for dv, du in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = (slice(0, h - dv), slice(max(-du, 0), w - max(du, 0)))
        b = (slice(dv, h), slice(max(du, 0), w - max(-du, 0)))
        oa, ob = owner[a], owner[b]
        edge = (oa != ob) & (oa >= 0) & (ob >= 0)
        pairs.append(np.column_stack([nearest[a][edge], nearest[b][edge]]))
    c = np.concatenate(pairs)
    if len(c) == 0:
        return out
    flat_comp, flat_blobs = comp.ravel(), blobs.ravel()
    swap = flat_comp[c[:, 0]] > flat_comp[c[:, 1]]
    c[swap] = c[swap][:, ::-1]
    same_blob = (flat_blobs[c[:, 0]] > 0) & (flat_blobs[c[:, 0]] == flat_blobs[c[:, 1]])
    c = c[same_blob]
    pv, pu = np.divmod(c[:, 0], w)
    qv, qu = np.divmod(c[:, 1], w)
    gap = np.hypot(pv - qv, pu - qu)
    keep = gap <= max_gap
    c, pv, pu, qv, qu, gap = c[keep], pv[keep], pu[keep], qv[keep], qu[keep], gap[keep]
    if len(c) == 0:
        return out
    fa, fb = flat_comp[c[:, 0]], flat_comp[c[:, 1]]
    order = np.lexsort((gap, fb, fa))  # per fragment pair, the closest candidate first
    first = np.r_[True, (fa[order][1:] != fa[order][:-1]) | (fb[order][1:] != fb[order][:-1])]
    sel = order[first]
    fa, fb, pv, pu, qv, qu, gap = fa[sel], fb[sel], pv[sel], pu[sel], qv[sel], qu[sel], gap[sel]
    line_ok = _lines_inside(pv, pu, qv, qu, blobs, m)
    local_half = cv2.dilate(cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3), np.ones((7, 7), np.uint8))
    uf = _UnionFind(n)
    bridge = np.zeros(m.shape, np.uint8)
    for k in np.argsort(gap, kind="stable"):
        if not line_ok[k]:
            continue
        a, b = int(fa[k]), int(fb[k])
        if not uf.union(a, b):
            continue  # already connected through shorter joins
        # Bridge with the convex hull of the two fragment ends (their pixels within one local branch width
        # of the connection's end points): as wide and as oriented as the branch there.
        p, q = (int(pv[k]), int(pu[k])), (int(qv[k]), int(qu[k]))
        cap = np.concatenate([_end_cap(comp, a, *p, 2 * local_half[p] + 1),
                              _end_cap(comp, b, *q, 2 * local_half[q] + 1)])
        cv2.fillConvexPoly(bridge, cv2.convexHull(cap), 1)
    return out | bridge.astype(bool)


def _lines_inside(pv, pu, qv, qu, blobs: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Return for each segment p-q (pixel rows/columns) whether all its pixels lie in p's blob or the mask."""
    n = np.maximum(np.abs(qv - pv), np.abs(qu - pu)).astype(int) + 1  # integer end points: no rounding needed
    seg = np.repeat(np.arange(len(n)), n)
    i = np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)
    div = np.maximum(n - 1, 1)[seg]
    t = np.where(i == n[seg] - 1, np.where(n[seg] > 1, 1.0, 0.0), i * (1.0 / div))  # = np.linspace(0, 1, n)
    rr = np.rint(pv[seg] + t * (qv - pv)[seg]).astype(int)
    cc = np.rint(pu[seg] + t * (qu - pu)[seg]).astype(int)
    inside = (blobs[rr, cc] == blobs[pv, pu][seg]) | m[rr, cc]
    return np.bincount(seg, weights=~inside, minlength=len(n)) == 0


def _end_cap(comp: np.ndarray, label: int, v: int, u: int, radius: float) -> np.ndarray:
    """Return the (N, 2) int32 (u, v) pixels of fragment ``label`` within ``radius`` px of pixel (v, u)."""
    r = int(np.ceil(radius))
    v0, u0 = max(v - r, 0), max(u - r, 0)
    vv, uu = np.nonzero(comp[v0 : v + r + 1, u0 : u + r + 1] == label)
    vv += v0
    uu += u0
    keep = np.hypot(vv - v, uu - u) <= radius
    return np.column_stack([uu[keep], vv[keep]]).astype(np.int32)


def improve_disparity(disparity: np.ndarray, mask: np.ndarray, radius: int = 5, power: float = 2.0) -> np.ndarray:
    """Return the disparity (H, W) float32 px with branch holes filled by IDW of branch neighbours.

    A pixel of ``mask`` without disparity gets ``sum(w_k d_k) / sum(w_k)``, ``w_k = 1 / r_k**power``, over the
    valid-disparity mask pixels ``k`` within ``radius`` px (square window); without any it stays NaN.
    Pixels outside the mask keep their input value.
    """
    m = check_mask(mask, "mask")
    d = _check_disparity(disparity, m.shape)
    if radius < 1:
        raise VisionError(f"radius must be >= 1 px, got {radius}")
    if power <= 0:
        raise VisionError(f"power must be positive, got {power}")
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
