"""The fused wood voxels made into a plant model: a 3D curve skeleton, its graph, and the branch tree.

:func:`skeleton_model` takes a :class:`~rosebot.vision.voxel_fusion.VoxelGrid` (world frame, m):

1. the occupied voxels (cavities filled), less components of fewer than ``min_component_voxels``, are
   thinned to a one-voxel curve skeleton by TEASAR (:func:`_teasar`: penalised shortest paths from each
   component's lowest voxel to the farthest voxels not yet covered). scikit-image's 3D ``skeletonize`` is
   not used: it returns nothing for a straight tube of even width (scikit-image issue #3757, open; a 4 x 4
   voxel bar vanishes in 0.26), which a fused cane often is; skan's graph was not used either: its numba
   code costs ~3 s of compilation in every new process, more than the whole model;
2. the skeleton's voxel tree is traced into paths between nodes: tips (one neighbour) and junctions (three
   or more; adjacent junction voxels are one node);
3. spurs (a tip's path to a junction) shorter than ``spur_m`` are pruned, repeatedly, and nodes left with
   two paths are merged away; lone pieces shorter than ``min_length_m`` go;
4. gaps are joined: a tip within ``join_m`` of another piece's tip or centreline, pointing at it (within
   ``JOIN_ANGLE_RAD``, both ways for two tips), is joined to it by a straight segment, nearest first;
5. each connected piece is a tree from its root, the lowest tip (the thickest of those within 5 mm of
   the lowest), by shortest paths; at a junction the branch continues into the path that turns least (and
   leads to the most wood) when it turns less than ``CONTINUE_ANGLE_RAD``, the others start new branches
   with the branch they leave as parent; a path closing a loop hangs from its nearer end;
6. centrelines are smoothed (a moving average over ``SMOOTH_VOXELS`` either side), every point gets a
   radius (the median width evidence of the occupied voxels within 1.5 voxels, halved; else the branch's
   median, or half a voxel) and a colour (the mean colour evidence there), both median-filtered along the branch.

:func:`volumetric_model` runs :func:`~rosebot.vision.voxel_fusion.fuse_views` and then this; the result is
a :class:`~rosebot.vision.reconstruction.Reconstruction` in the world frame: the plant model the pruning
rules read (branches base to tip with ``points``, ``radii``, ``colours``, ``parent``).
"""

from __future__ import annotations

import heapq
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rosebot.vision.errors import VisionError
from rosebot.vision.reconstruction import Branch3D, Reconstruction
from rosebot.vision.voxel_fusion import DEFAULT_VOXEL_M, Cylinder, FusionView, VoxelGrid, fuse_views

__all__ = ["CONTINUE_ANGLE_RAD", "JOIN_ANGLE_RAD", "SMOOTH_VOXELS", "SkeletonGraph", "skeleton_graph",
           "skeleton_model", "volumetric_model"]

#: A branch continues through a junction into a path turning less than this (rad); else it ends there.
CONTINUE_ANGLE_RAD = np.deg2rad(60.0)
#: A tip is joined across a gap to what lies within this angle (rad) of its direction.
JOIN_ANGLE_RAD = np.deg2rad(40.0)
#: Centrelines are smoothed by a moving average over this many skeleton points either side.
SMOOTH_VOXELS = 2
#: Directions at nodes are taken over this much centreline (m) ...
_DIRECTION_SPAN_M = 0.025
#: ... skipping this much next to the node, where the skeleton bends into the junction (m).
_DIRECTION_SKIP_M = 0.008


@dataclass(frozen=True)
class SkeletonGraph:
    """The traced skeleton: node positions (M, 3) m and paths, each a (K, 3) m polyline from node a to node b."""

    nodes: np.ndarray
    paths: tuple[tuple[int, int, np.ndarray], ...]


def _union_find(n: int):
    parent = np.arange(n)

    def find(i: int) -> int:
        root = i
        while parent[root] != root:
            root = parent[root]
        while parent[i] != root:
            parent[i], i = root, parent[i]
        return root

    def union(a: int, b: int) -> None:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)

    return find, union


def _voxel_graph(coords: np.ndarray) -> list[set[int]]:
    """Return the 26-neighbour adjacency of skeleton voxels (N, 3) int, less the long side of every triangle."""
    n = len(coords)
    adj: list[set[int]] = [set() for _ in range(n)]
    if n < 2:
        return adj
    pairs = cKDTree(coords).query_pairs(1.75, output_type="ndarray")
    for a, b in pairs:
        adj[a].add(int(b))
        adj[b].add(int(a))
    d2 = np.sum((coords[pairs[:, 0]] - coords[pairs[:, 1]]) ** 2, axis=1)
    for (a, b), L in zip(pairs[d2 > 1], d2[d2 > 1], strict=True):
        common = adj[a] & adj[b]
        for c in common:
            if np.sum((coords[a] - coords[c]) ** 2) < L and np.sum((coords[b] - coords[c]) ** 2) < L:
                adj[a].discard(int(b))
                adj[b].discard(int(a))
                break
    return adj


def skeleton_graph(skeleton: np.ndarray, origin: np.ndarray, voxel_m: float) -> SkeletonGraph:
    """Return the SkeletonGraph (m) of a bool 3D skeleton volume whose voxel (0, 0, 0) starts at ``origin`` (m)."""
    coords = np.argwhere(skeleton)
    return _trace(origin + (coords + 0.5) * voxel_m, _voxel_graph(coords))


def _trace(pos: np.ndarray, adj: list[set[int]]) -> SkeletonGraph:
    """Return the SkeletonGraph of skeleton voxels at ``pos`` (N, 3) m with adjacency ``adj`` (neighbour sets)."""
    n = len(pos)
    deg = np.array([len(a) for a in adj], dtype=np.int64)
    is_node = deg != 2
    find, union = _union_find(n)
    for i in np.flatnonzero(deg >= 3):
        for j in adj[i]:
            if deg[j] >= 3:
                union(int(i), j)
    node_of = -np.ones(n, np.int64)
    roots: dict[int, int] = {}
    for i in np.flatnonzero(is_node & (deg > 0)):
        r = find(int(i))
        if r not in roots:
            roots[r] = len(roots)
        node_of[i] = roots[r]
    members: list[list[int]] = [[] for _ in roots]
    for i in np.flatnonzero(node_of >= 0):
        members[node_of[i]].append(int(i))
    nodes = np.array([pos[m].mean(0) for m in members]).reshape(-1, 3)
    paths: list[tuple[int, int, np.ndarray]] = []
    used: set[tuple[int, int]] = set()

    def walk(start: int, nxt: int) -> None:
        chain = [start]
        prev, cur = start, nxt
        used.add((min(prev, cur), max(prev, cur)))
        while node_of[cur] < 0:
            chain.append(cur)
            step = [k for k in adj[cur] if k != prev]
            if not step:
                break
            prev, cur = cur, step[0]
            e = (min(prev, cur), max(prev, cur))
            if e in used:
                return
            used.add(e)
        chain.append(cur)
        a, b = int(node_of[start]), int(node_of[cur]) if node_of[cur] >= 0 else -1
        if b < 0 or (a == b and len(chain) <= 2):
            return
        p = pos[chain]
        p[0], p[-1] = nodes[a], nodes[b]
        paths.append((a, b, p))

    for i in np.flatnonzero(node_of >= 0):
        for j in adj[i]:
            if node_of[j] >= 0 and node_of[j] == node_of[i]:
                continue  # inside one junction
            if (min(i, j), max(i, j)) not in used:
                walk(int(i), int(j))
    # Loops without any node: cut each at one voxel, which becomes a node.
    seen_loop = np.zeros(n, bool)
    for i in np.flatnonzero((deg == 2) & (node_of < 0)):
        if seen_loop[i] or all((min(i, j), max(i, j)) in used for j in adj[i]):
            continue
        chain, prev, cur = [int(i)], -1, int(i)
        while True:
            seen_loop[cur] = True
            step = [k for k in adj[cur] if k != prev and not (k == i and len(chain) < 3)]
            if not step:
                break
            prev, cur = cur, step[0]
            if cur == i:
                break
            chain.append(cur)
        for a, b in zip(chain, chain[1:] + [chain[0]], strict=True):
            used.add((min(a, b), max(a, b)))
        if len(chain) >= 3:
            k = len(nodes)
            nodes = np.vstack([nodes, pos[i]])
            p = pos[chain + [int(i)]]
            paths.append((k, k, p))
    return SkeletonGraph(nodes=nodes, paths=tuple(paths))

def _teasar(vol: np.ndarray, scale: float = 1.5, const: float = 2.0) -> tuple[np.ndarray, list[set[int]]]:
    """Return (voxel indices (K, 3), tree adjacency) of a TEASAR curve skeleton of the bool volume ``vol``.

    Per 26-connected component, from its root (the lowest voxel, the deepest inside of those): shortest paths
    through the voxels, each step costing its length times a penalty that is 1 on the medial axis and grows
    toward the surface (``1 + 100 (1 - d / d_max)^4``, ``d`` the chessboard depth of a voxel inside the wood);
    the voxel farthest (in plain path length) from the root that no path covers yet is joined to the skeleton
    along its path, and the voxels within ``scale * d + const`` voxels of that path are covered; until all are.
    """
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    coords = np.argwhere(vol)
    n = len(coords)
    if n == 0:
        return np.zeros((0, 3), np.int64), []
    index = np.full(vol.shape, -1, np.int64)
    index[tuple(coords.T)] = np.arange(n)
    depth = ndimage.distance_transform_cdt(vol, metric="chessboard")[tuple(coords.T)].astype(float)
    labels, _ = ndimage.label(vol, structure=np.ones((3, 3, 3)))
    comp = labels[tuple(coords.T)]
    d_max = ndimage.maximum(depth, comp, index=np.arange(comp.max() + 1))
    penalty = 1.0 + 100.0 * (1.0 - depth / np.maximum(np.asarray(d_max)[comp], 1.0)) ** 4
    rows, cols, lens = [], [], []
    shape = np.asarray(vol.shape)
    for off in np.array([o for o in np.ndindex(3, 3, 3) if o > (1, 1, 1)]) - 1:
        q = coords + off
        ok = np.all((q >= 0) & (q < shape), axis=1)
        j = np.full(n, -1)
        j[ok] = index[tuple(q[ok].T)]
        has = j >= 0
        rows.append(np.flatnonzero(has))
        cols.append(j[has])
        lens.append(np.full(int(has.sum()), float(np.linalg.norm(off))))
    r, c, L = np.concatenate(rows), np.concatenate(cols), np.concatenate(lens)
    plain = coo_matrix((np.concatenate([L, L]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n))
    w = L * 0.5 * (penalty[r] + penalty[c])
    cost = coo_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n))
    roots = []
    for k in np.unique(comp):
        members = np.flatnonzero(comp == k)
        z = coords[members, 2]
        low = members[z == z.min()]
        roots.append(int(low[np.argmax(depth[low])]))
    far = dijkstra(plain.tocsr(), indices=roots, min_only=True)
    _, pred, _ = dijkstra(cost.tocsr(), indices=roots, min_only=True, return_predecessors=True)
    tree = cKDTree(coords)
    covered = np.zeros(n, bool)
    in_skel = np.zeros(n, bool)
    in_skel[roots] = True
    adj: dict[int, set[int]] = {int(x): set() for x in roots}
    covered[roots] = True
    masked = np.where(np.isfinite(far), far, -1.0)
    while True:
        t = int(np.argmax(np.where(covered, -1.0, masked)))
        if covered[t]:
            break
        path = [t]
        while not in_skel[path[-1]] and pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        for a, b in zip(path[:-1], path[1:], strict=False):
            adj.setdefault(a, set()).add(b)
            adj.setdefault(b, set()).add(a)
        in_skel[path] = True
        covered[path] = True
        for nb in tree.query_ball_point(coords[path], scale * depth[path] + const):
            covered[nb] = True
    keep = np.flatnonzero(in_skel)
    new = {int(v): i for i, v in enumerate(keep)}
    return coords[keep], [{new[u] for u in adj.get(int(v), set())} for v in keep]


def _length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def _direction_out(p: np.ndarray, span: float = _DIRECTION_SPAN_M, skip: float = _DIRECTION_SKIP_M) -> np.ndarray:
    """Return the unit direction a polyline leaves its first point: the chord from ``skip`` to ``span`` m along it."""
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] < 2 * skip:
        skip = 0.0
    a = int(min(np.searchsorted(arc, skip), len(p) - 1))
    k = int(min(np.searchsorted(arc, span), len(p) - 1))
    d = p[k] - p[a] if k > a else p[-1] - p[0]
    n = float(np.linalg.norm(d))
    return d / n if n > 1e-12 else np.zeros(3)


class _Graph:
    """A mutable multigraph of nodes (positions, m) and paths (polylines, m) for pruning and joining."""

    def __init__(self, g: SkeletonGraph) -> None:
        self.nodes = [np.asarray(x, float) for x in g.nodes]
        self.edges: dict[int, list] = {}
        self._next = 0
        for a, b, p in g.paths:
            self.add(a, b, p)

    def add(self, a: int, b: int, p: np.ndarray) -> int:
        self.edges[self._next] = [a, b, np.asarray(p, float)]
        self._next += 1
        return self._next - 1

    def degree(self) -> dict[int, int]:
        deg: dict[int, int] = {}
        for a, b, _ in self.edges.values():
            deg[a] = deg.get(a, 0) + 1
            deg[b] = deg.get(b, 0) + 1
        return deg

    def incident(self) -> dict[int, list[int]]:
        inc: dict[int, list[int]] = {}
        for e, (a, b, _) in self.edges.items():
            inc.setdefault(a, []).append(e)
            if b != a:
                inc.setdefault(b, []).append(e)
        return inc

    def merge_degree_two(self) -> None:
        """Join the two paths of every node that has exactly two (and is no loop's only node)."""
        changed = True
        while changed:
            changed = False
            deg, inc = self.degree(), self.incident()
            for nd, es in inc.items():
                if deg.get(nd) != 2 or len(es) != 2:
                    continue
                e1, e2 = es
                a1, b1, p1 = self.edges[e1]
                a2, b2, p2 = self.edges[e2]
                if a1 == b1 or a2 == b2:
                    continue
                p1 = p1 if b1 == nd else p1[::-1]
                s1 = a1 if b1 == nd else b1
                p2 = p2 if a2 == nd else p2[::-1]
                s2 = b2 if a2 == nd else a2
                del self.edges[e1], self.edges[e2]
                self.add(s1, s2, np.vstack([p1, p2[1:]]))
                changed = True
                break

    def prune(self, spur_m: float, min_length_m: float) -> None:
        """Remove spurs shorter than ``spur_m`` and lone paths shorter than ``min_length_m``, until none is left."""
        while True:
            deg = self.degree()
            drop = []
            for e, (a, b, p) in self.edges.items():
                L = _length(p)
                da, db = deg[a], deg[b]
                if a != b and da == 1 and db == 1 and L < min_length_m:
                    drop.append(e)
                elif a != b and ((da == 1 and db >= 3) or (db == 1 and da >= 3)) and L < spur_m:
                    drop.append(e)
            if not drop:
                break
            for e in drop:
                del self.edges[e]
            self.merge_degree_two()

    def components(self) -> dict[int, int]:
        find, union = _union_find(len(self.nodes))
        for a, b, _ in self.edges.values():
            union(a, b)
        return {i: find(i) for i in range(len(self.nodes))}

    def join_gaps(self, join_m: float, angle: float) -> None:
        """Join tips across gaps shorter than ``join_m`` to tips or paths they point at (see the module doc)."""
        deg, inc = self.degree(), self.incident()
        tips = [nd for nd, k in deg.items() if k == 1]
        if not tips or join_m <= 0:
            return
        out_dir = {}
        for t in tips:
            a, b, p = self.edges[inc[t][0]]
            q = p[::-1] if b == t else p
            out_dir[t] = -_direction_out(q)  # pointing out of the tip, away from its own path
        cos_a = np.cos(angle)
        comp = self.components()
        cands = []
        tip_pos = np.array([self.nodes[t] for t in tips])
        tree = cKDTree(tip_pos)
        for i, j in tree.query_pairs(join_m):
            ti, tj = tips[i], tips[j]
            if comp[ti] == comp[tj]:
                continue
            gap = self.nodes[tj] - self.nodes[ti]
            d = float(np.linalg.norm(gap))
            if d > 1e-9 and (np.dot(gap / d, out_dir[ti]) < cos_a or np.dot(-gap / d, out_dir[tj]) < cos_a):
                continue
            cands.append((d, 0, ti, tj, -1, -1))
        # Tips pointing at another piece's centreline (a shoot whose base was not seen).
        owner, index, pts = [], [], []
        for e, (_, _, p) in self.edges.items():
            owner += [e] * len(p)
            index += list(range(len(p)))
            pts.append(p)
        allp = np.vstack(pts)
        owner_a, index_a = np.asarray(owner), np.asarray(index)
        ptree = cKDTree(allp)
        for t in tips:
            for k in ptree.query_ball_point(self.nodes[t], join_m):
                e = int(owner_a[k])
                a, b, p = self.edges[e]
                if comp[a] == comp[t]:
                    continue
                gap = allp[k] - self.nodes[t]
                d = float(np.linalg.norm(gap))
                if d > 1e-9 and np.dot(gap / d, out_dir[t]) < cos_a:
                    continue
                cands.append((d, 1, t, -1, e, int(index_a[k])))
        cands.sort(key=lambda c: (c[0], c[1]))
        done: set[int] = set()
        split_edges: set[int] = set()
        for _d, kind, t, t2, e, k in cands:
            if t in done or (kind == 0 and t2 in done) or (kind == 1 and e in split_edges):
                continue
            comp = self.components()
            if kind == 0:
                if comp[t] == comp[t2]:
                    continue
                self.add(t, t2, np.vstack([self.nodes[t], self.nodes[t2]]))
                done.update((t, t2))
                continue
            if e not in self.edges:
                continue
            a, b, p = self.edges[e]
            if comp[a] == comp[t]:
                continue
            if k == 0 or k == len(p) - 1:
                target = a if k == 0 else b
            else:
                target = len(self.nodes)
                self.nodes.append(p[k].copy())
                del self.edges[e]
                self.add(a, target, p[: k + 1])
                self.add(target, b, p[k:])
                split_edges.add(e)
            self.add(t, target, np.vstack([self.nodes[t], self.nodes[target]]))
            done.add(t)


def _smooth(p: np.ndarray, k: int) -> np.ndarray:
    """Return a polyline smoothed by a moving average over ``k`` points either side, its ends kept."""
    if k < 1 or len(p) < 3:
        return p
    pad = np.vstack([np.repeat(p[:1], k, 0), p, np.repeat(p[-1:], k, 0)])
    ker = np.ones(2 * k + 1) / (2 * k + 1)
    out = np.column_stack([np.convolve(pad[:, j], ker, mode="valid") for j in range(3)])
    out[0], out[-1] = p[0], p[-1]
    return out


def _median_filter(x: np.ndarray, half: int) -> np.ndarray:
    """Return ``x`` (N,) or (N, C), all finite, median-filtered over ``half`` samples either side."""
    if len(x) < 3 or half < 1:
        return x
    idx = np.clip(np.arange(len(x))[:, None] + np.arange(-half, half + 1)[None], 0, len(x) - 1)
    return np.median(x[idx], axis=1)


def _wood_below(root: int, kids: dict) -> dict[int, float]:
    """Return {node: centreline length (m) of the tree below it} for the tree ``kids`` (node -> child paths)."""
    sub: dict[int, float] = {}
    order, stack = [], [root]
    while stack:
        x = stack.pop()
        order.append(x)
        stack += [c for _, _, c in kids.get(x, []) if c is not None and c not in sub]
    for x in reversed(order):
        sub[x] = sum(_length(q) + (sub.get(c, 0.0) if c is not None else 0.0) for _, q, c in kids.get(x, []))
    return sub


def _trees(g: _Graph, radius_at) -> list[tuple[np.ndarray, int | None, int, int]]:
    """Return branches as (points (K, 3) m base to tip, parent branch index or None, start node, end node)."""
    inc = g.incident()
    deg = g.degree()
    comp = g.components()
    by_comp: dict[int, list[int]] = {}
    for nd in deg:
        by_comp.setdefault(comp[nd], []).append(nd)
    branches: list[list] = []  # [points list, parent, start node, end node]
    for nodes in sorted(by_comp.values(), key=lambda ns: min(g.nodes[n][2] for n in ns)):
        tips = [n for n in nodes if deg[n] == 1] or nodes
        zs = np.array([g.nodes[n][2] for n in tips])
        low = [n for n, z in zip(tips, zs, strict=True) if z <= zs.min() + 0.005]
        root = max(low, key=lambda n: (radius_at(g.nodes[n]), -g.nodes[n][2]))
        # Shortest paths from the root (Dijkstra over nodes), the tree's edges.
        dist = {root: 0.0}
        pred: dict[int, int] = {}
        heap = [(0.0, root)]
        while heap:
            d, n = heapq.heappop(heap)
            if d > dist.get(n, np.inf):
                continue
            for e in inc.get(n, []):
                a, b, p = g.edges[e]
                m = b if a == n else a
                nd_ = d + _length(p)
                if nd_ < dist.get(m, np.inf) - 1e-12:
                    dist[m] = nd_
                    pred[m] = e
                    heapq.heappush(heap, (nd_, m))
        tree_edges = set(pred.values())
        # Children of a node: tree edges leaving it, and loop-closing edges hanging from their nearer end.
        kids: dict[int, list[tuple[int, np.ndarray, int | None]]] = {}
        for e in {e for n in nodes for e in inc.get(n, [])}:
            a, b, p = g.edges[e]
            if e in tree_edges:
                child = b if pred.get(b) == e and a != b else a
                start = a if child == b else b
                q = p if start == a else p[::-1]
                kids.setdefault(start, []).append((e, q, child))
            else:
                start = a if dist.get(a, np.inf) <= dist.get(b, np.inf) else b
                q = p if start == a else p[::-1]
                kids.setdefault(start, []).append((e, q, None))
        sub = _wood_below(root, kids)
        stack: list[tuple[int, int | None, list, int]] = []  # (node, parent branch, incoming points or [], start)
        for e, q, c in kids.get(root, []):
            stack.append((e, None, q, c, root))
        while stack:
            e, parent, q, child, start = stack.pop()
            pts = [q]
            bi = len(branches)
            branches.append([None, parent, start, child if child is not None else -1])
            cur_child, cur_q = child, q
            while cur_child is not None and kids.get(cur_child):
                options = kids[cur_child]
                d_in = -_direction_out(cur_q[::-1])
                best, best_score = None, np.inf
                total = max(sum(_length(oq) + (sub.get(oc, 0.0) if oc is not None else 0.0) for _, oq, oc in options),
                            1e-9)
                for k, (_, oq, oc) in enumerate(options):
                    ang = float(np.arccos(np.clip(np.dot(d_in, _direction_out(oq)), -1.0, 1.0)))
                    share = (_length(oq) + (sub.get(oc, 0.0) if oc is not None else 0.0)) / total
                    score = ang + 0.5 * (1.0 - share)
                    if ang < CONTINUE_ANGLE_RAD and score < best_score:
                        best, best_score = k, score
                for k, (oe, oq, oc) in enumerate(options):
                    if k != best:
                        stack.append((oe, bi, oq, oc, cur_child))
                if best is None:
                    break
                _, oq, oc = options[best]
                pts.append(oq[1:])
                branches[bi][3] = oc if oc is not None else -1
                cur_child, cur_q = oc, oq
            branches[bi][0] = np.vstack(pts)
    return [(b[0], b[1], b[2], b[3]) for b in branches]


def _check_params(**kw) -> None:
    for name, v in kw.items():
        if not (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and np.isfinite(v)
                and v >= 0):
            raise VisionError(f"{name} must be a finite length >= 0 (m), got {v!r}")


def skeleton_model(grid: VoxelGrid, spur_m: float = 0.012, join_m: float = 0.016, min_length_m: float = 0.02,
                   min_component_voxels: int = 6, crown_m: float = 0.05, frame: str = "world") -> Reconstruction:
    """Return the Reconstruction (``frame``, the grid's world frame, m) of the grid's occupied voxels (module doc).

    Lengths are metres: spurs shorter than ``spur_m`` are pruned, gaps up to ``join_m`` joined, lone pieces
    shorter than ``min_length_m`` and components of fewer than ``min_component_voxels`` voxels dropped.
    Branches starting less than ``crown_m`` above the lowest wood grow from the crown: they are roots.
    """
    from scipy import ndimage

    if not isinstance(grid, VoxelGrid):
        raise VisionError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
    _check_params(spur_m=spur_m, join_m=join_m, min_length_m=min_length_m, crown_m=crown_m)
    if isinstance(min_component_voxels, bool) or not isinstance(min_component_voxels, (int, np.integer)) or \
            min_component_voxels < 1:
        raise VisionError(f"min_component_voxels must be an integer >= 1, got {min_component_voxels!r}")
    if not isinstance(frame, str) or not frame:
        raise VisionError(f"frame must name the grid's z-up frame, got {frame!r}")
    occ = grid.occupied
    if not occ.any():
        return Reconstruction(frame=frame, reason=f"no voxel was fused as wood from {grid.n_views} views")
    ijk = grid.indices[occ]
    lo = ijk.min(0) - 2
    vol = np.zeros(ijk.max(0) - lo + 3, bool)
    vol[tuple((ijk - lo).T)] = True
    vol = ndimage.binary_fill_holes(vol)  # a cavity (voxels no view saw as wood, enclosed by wood) is a loop
    labels, n_lab = ndimage.label(vol, structure=np.ones((3, 3, 3)))
    if n_lab:
        sizes = np.bincount(labels.ravel())
        small = sizes < min_component_voxels
        small[0] = False
        vol[small[labels]] = False
    origin = grid.origin + lo * grid.voxel_m
    sk_ijk, sk_adj = _teasar(vol)
    g = _Graph(_trace(origin + (sk_ijk + 0.5) * grid.voxel_m, sk_adj))
    g.merge_degree_two()
    g.prune(spur_m, min_length_m)
    g.join_gaps(join_m, JOIN_ANGLE_RAD)
    g.merge_degree_two()
    # Evidence near each point: width and colour of the occupied voxels within 1.5 voxels.
    centres = grid.centres[occ]
    width = np.append(grid.width_m[occ], np.nan)  # index len(centres): "no neighbour"
    colour = np.vstack([grid.colour[occ], np.full((1, 3), np.nan)])
    tree = cKDTree(centres)

    def evidence(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (radius (K,) m, colour (K, 3) RGB) of the evidence near points (K, 3); NaN where there is none."""
        _, nb = tree.query(p, k=8, distance_upper_bound=1.5 * grid.voxel_m)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return 0.5 * np.nanmedian(width[nb], axis=1), np.nanmean(colour[nb], axis=1)

    def radius_at(p: np.ndarray) -> float:
        r = evidence(np.asarray(p, float).reshape(1, 3))[0][0]
        return float(r) if np.isfinite(r) else 0.0

    raw = _trees(g, radius_at)
    if raw:  # the crown: what starts this near the lowest wood grows from it, as the basal canes do
        z0 = min(float(p[:, 2].min()) for p, _, _, _ in raw)
        raw = [(p, None if p[0, 2] <= z0 + crown_m else parent, s, e) for p, parent, s, e in raw]
    branches = []
    for i, (p, parent, _, _) in enumerate(raw):
        p = _smooth(p, SMOOTH_VOXELS)
        r, col = evidence(p)
        r = np.where(np.isfinite(r), r, np.nanmedian(r) if np.isfinite(r).any() else 0.5 * grid.voxel_m)
        r = _median_filter(r, 3)
        col = np.where(np.isfinite(col), col, np.nanmean(col, axis=0) if np.isfinite(col).any() else 128.0)
        col = _median_filter(col, 3)
        branches.append(Branch3D(id=i, points=p, uv=np.full((len(p), 2), np.nan), width_m=2.0 * r,
                                 width_px=np.full(len(p), np.nan),
                                 colour=np.clip(np.rint(col), 0, 255).astype(np.uint8), parent=parent))
    children = [tuple(j for j, (_, par, _, _) in enumerate(raw) if par == i) for i in range(len(raw))]
    nodes = np.array(g.nodes, float).reshape(-1, 3)
    node_ids = {}
    out = []
    for b, ch, (_, _, s, e) in zip(branches, children, raw, strict=True):
        for n in (s, e):
            if n >= 0 and n not in node_ids:
                node_ids[n] = len(node_ids)
        out.append(Branch3D(id=b.id, points=b.points, uv=b.uv, width_m=b.width_m, width_px=b.width_px,
                            colour=b.colour, parent=b.parent, children=ch, start_node=node_ids.get(s),
                            end_node=node_ids.get(e) if e >= 0 else None))
    used = np.array([nodes[n] for n in sorted(node_ids, key=node_ids.get)]).reshape(-1, 3)
    roots = tuple(b.id for b in out if b.parent is None)
    return Reconstruction(branches=tuple(out), nodes=used, roots=roots, frame=frame,
                          reason="" if out else "the fused wood left no branch after pruning")


def volumetric_model(views: Sequence[FusionView], bounds: Cylinder, voxel_m: float = DEFAULT_VOXEL_M,
                     fusion: dict | None = None, skeleton: dict | None = None) -> Reconstruction:
    """Return the world-frame plant model (Reconstruction, m) of ``views``: voxel fusion, then the 3D skeleton.

    ``fusion`` and ``skeleton`` are keyword arguments of :func:`~rosebot.vision.voxel_fusion.fuse_views` and
    :func:`skeleton_model`.
    """
    grid = fuse_views(views, bounds, voxel_m=voxel_m, **(fusion or {}))
    return skeleton_model(grid, **(skeleton or {}))
