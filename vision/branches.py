"""Branch search on a 2D skeleton (paper section 3.5, Algorithm 1), and the branch graph.

Algorithm 1 classifies a skeleton pixel with more than 2 (8-)neighbours as a branching node and grows a
branch from every other pixel through its non-node neighbours; a branch is therefore exactly an 8-connected
component of the non-node skeleton pixels, which is how it is computed here (OpenCV connected components,
no per-pixel recursion). Branches of ``min_length`` (3) pixels or fewer are removed; a removed branch that
touches a node is merged into it (one between two nodes joins them). Adjacent node pixels form one node.

The graph is rooted at the branch holding the lowest image pixel (the plant base, largest row ``v``);
every branch is ordered from its parent-side end to its far end. Pixel coordinates are ``(v, u)`` rows and
columns of the left image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import depth_first_order

from rosebot.vision.errors import VisionError
from rosebot.vision.preprocess import bounding_slices, check_mask

__all__ = ["Branch", "BranchGraph", "find_branches", "neighbour_count"]

_ONES = np.ones((3, 3), np.float32)
_HALF_OFFSETS = ((0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True)
class Branch:
    """One branch: ordered (N, 2) int pixels ``(v, u)``, the nodes at its ends, and its place in the tree."""

    id: int
    pixels: np.ndarray
    start_node: int | None
    end_node: int | None
    parent: int | None
    children: tuple[int, ...]

    @property
    def length(self) -> int:
        """Return the number of pixels of the branch."""
        return int(len(self.pixels))


@dataclass(frozen=True)
class BranchGraph:
    """Branches, nodes (junction centroids ``(v, u)`` in px, and their pixels) and roots of one skeleton."""

    shape: tuple[int, int]
    branches: tuple[Branch, ...]
    nodes: np.ndarray
    node_labels: np.ndarray
    roots: tuple[int, ...]

    def label_image(self) -> np.ndarray:
        """Return an int32 (H, W) image: branch id + 1 on its pixels, 0 elsewhere."""
        out = np.zeros(self.shape, np.int32)
        for b in self.branches:
            out[b.pixels[:, 0], b.pixels[:, 1]] = b.id + 1
        return out

    def branch_mask(self) -> np.ndarray:
        """Return the bool (H, W) mask of all branch pixels (the skeleton without nodes and short branches)."""
        return self.label_image() > 0


def neighbour_count(skeleton: np.ndarray) -> np.ndarray:
    """Return the int32 (H, W) count of 8-neighbours of each pixel that are skeleton pixels."""
    s = skeleton.astype(np.uint8)
    n = cv2.filter2D(s, cv2.CV_32F, _ONES, borderType=cv2.BORDER_CONSTANT)
    return n.astype(np.int32) - s


def _order_paths(labels: np.ndarray, n_comp: int) -> list[np.ndarray]:
    """Return, per component 1..n_comp-1, its pixels ordered along the path (components are paths/cycles)."""
    vs, us = np.nonzero(labels)
    if vs.size == 0:
        return [np.zeros((0, 2), int) for _ in range(n_comp - 1)]
    h, w = labels.shape
    index = np.full((h + 2, w + 2), -1, np.int64)
    index[vs + 1, us + 1] = np.arange(vs.size)
    rows, cols = [], []
    for dv, du in _HALF_OFFSETS:
        j = index[vs + 1 + dv, us + 1 + du]
        ok = j >= 0
        rows.append(np.flatnonzero(ok))
        cols.append(j[ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    n = vs.size
    degree = np.bincount(np.r_[r, c], minlength=n)
    comp = labels[vs, us]
    # Start each component at an end pixel (degree <= 1) where it has one, else anywhere (a cycle).
    start = np.full(n_comp, -1, np.int64)
    ends = np.flatnonzero(degree <= 1)
    start[comp[ends[::-1]]] = ends[::-1]
    missing = np.flatnonzero(start[1:] < 0) + 1
    if missing.size:
        first = np.full(n_comp, -1, np.int64)
        idx = np.arange(n)[::-1]
        first[comp[idx]] = idx
        start[missing] = first[missing]
    root = n  # a virtual vertex joined to every start: one depth-first pass orders all paths
    starts = start[1:]
    rr = np.r_[r, np.full(starts.size, root)]
    cc = np.r_[c, starts]
    g = csr_matrix((np.ones(rr.size, np.int8), (rr, cc)), shape=(n + 1, n + 1))
    order = depth_first_order(g, root, directed=False, return_predecessors=False)[1:]
    oc = comp[order]
    out: list[np.ndarray] = [np.zeros((0, 2), int)] * (n_comp - 1)
    cuts = np.flatnonzero(np.r_[True, oc[1:] != oc[:-1], True])
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        sel = order[a:b]
        out[int(oc[a]) - 1] = np.column_stack([vs[sel], us[sel]])
    return out


def _end_nodes(node_labels: np.ndarray, points: np.ndarray) -> list[int | None]:
    """Return per (v, u) point the node (label - 1) most common in its 3x3 window, ties to the lowest; None if none."""
    if len(points) == 0:
        return []
    padded = np.pad(node_labels, 1)
    v, u = points[:, 0] + 1, points[:, 1] + 1
    win = np.column_stack([padded[v + dv, u + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)])  # (P, 9)
    count = (win[:, :, None] == win[:, None, :]).sum(2)
    count[win <= 0] = 0
    top = int(win.max()) + 1
    best = np.argmax(count * top + (top - 1 - win), axis=1)  # most frequent label, then the lowest
    rows = np.arange(len(win))
    lab = win[rows, best]
    return [int(a) - 1 if c > 0 else None for a, c in zip(lab, count[rows, best], strict=True)]


def find_branches(skeleton: np.ndarray, min_length: int = 3) -> BranchGraph:
    """Return the BranchGraph of a one-pixel-wide bool skeleton (H, W): Algorithm 1 plus a rooted tree.

    Branches with ``min_length`` pixels or fewer are removed (the paper's rule, 3 px).
    """
    sk = check_mask(skeleton, "skeleton")
    if min_length < 0:
        raise VisionError(f"min_length must be >= 0 px, got {min_length}")
    box = bounding_slices(sk, pad=1)
    if box is None:
        return _build_tree(sk.shape, [], [], np.zeros((0, 2)), np.zeros(sk.shape, np.int32))
    return _find_in(sk, box, min_length)


def _find_in(full: np.ndarray, box: tuple[slice, slice], min_length: int) -> BranchGraph:
    """Return the BranchGraph (full-image coordinates) of the skeleton ``full`` searched inside ``box``."""
    sk = full[box]
    nb = neighbour_count(sk)
    node_px = sk & (nb > 2)
    branch_px = sk & ~node_px
    n_comp, comp, stats, _ = cv2.connectedComponentsWithStats(branch_px.astype(np.uint8), connectivity=8,
                                                              ltype=cv2.CV_32S)
    size = stats[:, cv2.CC_STAT_AREA]
    short = np.flatnonzero(size[1:] <= min_length) + 1
    if short.size:
        # A short branch touching a node becomes part of it (so one between two nodes merges them);
        # any other short branch is dropped.
        is_short = np.isin(comp, short)
        near_node = cv2.dilate(node_px.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        node_px = node_px | np.isin(comp, np.unique(comp[is_short & near_node]))
        comp[is_short] = 0
    keep = np.flatnonzero(size[1:] > min_length) + 1
    relabel = np.zeros(n_comp, np.int32)
    relabel[keep] = np.arange(1, keep.size + 1)
    comp = relabel[comp]
    n_nodes, node_labels = cv2.connectedComponents(node_px.astype(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    nodes = np.zeros((n_nodes - 1, 2))
    if n_nodes > 1:
        nv, nu = np.nonzero(node_labels)
        nl = node_labels[nv, nu] - 1
        cnt = np.bincount(nl, minlength=n_nodes - 1)
        nodes = np.column_stack([np.bincount(nl, nv, n_nodes - 1), np.bincount(nl, nu, n_nodes - 1)]) / cnt[:, None]
    paths = _order_paths(comp, keep.size + 1)
    tips = _end_nodes(node_labels, np.array([p[i] for i in (0, -1) for p in paths]).reshape(-1, 2))
    ends = list(zip(tips[: len(paths)], tips[len(paths) :], strict=True))
    # Back to full-image coordinates.
    off = np.array([box[0].start, box[1].start])
    labels = np.zeros(full.shape, np.int32)
    labels[box] = node_labels
    return _build_tree(full.shape, [p + off for p in paths], ends, nodes + off, labels)


def _build_tree(shape, paths, ends, nodes, node_labels) -> BranchGraph:
    n = len(paths)
    at_node: dict[int, list[int]] = {}
    for i, (a, b) in enumerate(ends):
        for k in {a, b} - {None}:
            at_node.setdefault(k, []).append(i)
    parent: list[int | None] = [None] * n
    children: list[list[int]] = [[] for _ in range(n)]
    entry: list[int | None] = [None] * n
    visited = np.zeros(n, bool)
    lowest = np.array([p[:, 0].max() for p in paths]) if n else np.zeros(0)
    roots = []
    oriented = list(paths)
    start_end = list(ends)
    while not visited.all():
        cand = np.flatnonzero(~visited)
        r = int(cand[np.argmax(lowest[cand])])
        roots.append(r)
        visited[r] = True
        if oriented[r][0, 0] < oriented[r][-1, 0]:  # the root starts at its lowest end (the plant base)
            oriented[r] = oriented[r][::-1]
            start_end[r] = start_end[r][::-1]
        queue = [r]
        while queue:
            b = queue.pop(0)
            for k in (start_end[b][1], start_end[b][0]):
                if k is None:
                    continue
                for c in at_node.get(k, []):
                    if visited[c]:
                        continue
                    visited[c] = True
                    parent[c] = b
                    children[b].append(c)
                    entry[c] = k
                    if start_end[c][0] != k and start_end[c][1] == k:
                        oriented[c] = oriented[c][::-1]
                        start_end[c] = start_end[c][::-1]
                    queue.append(c)
    branches = tuple(
        Branch(id=i, pixels=oriented[i].astype(np.int32), start_node=start_end[i][0], end_node=start_end[i][1],
               parent=parent[i], children=tuple(children[i]))
        for i in range(n)
    )
    return BranchGraph(shape=tuple(shape), branches=branches, nodes=nodes, node_labels=node_labels,
                       roots=tuple(roots))
