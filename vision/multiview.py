"""Several views of one plant made into one plant model: reconstructions fused in a common z-up frame.

Each view's :class:`~rosebot.vision.reconstruction.Reconstruction` is first moved into the common frame
(``Reconstruction.transformed`` with the camera pose, e.g. from the robot's forward kinematics). Fusion
resamples every branch every ``step_m`` and takes branches longest first: a branch whose points mostly lie
within ``merge_distance_m`` (or the two radii) of one fused branch is the same branch seen again and is
averaged into it (points binned by arc length along it, widths and colours averaged, new ends kept); a
branch that only starts along a fused one grows from it (its shared part is dropped, the fused branch is its
parent); any other is a new branch. Fused branches are smoothed along their length (a moving average over
``SMOOTH_WINDOW_M``). Every fused branch runs base to tip: from the end at its parent, or
from its lower end for a root. Parents are found again geometrically: the branch nearest (within
``attach_distance_m``) to a branch's base, whose own base is lower.

``cut_model`` applies a cut to such a model: the branch ends at the cut and everything attached above it
goes, as the simulator's ground truth does when the jaws close.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from rosebot.vision.errors import VisionError
from rosebot.vision.reconstruction import Branch3D, Reconstruction

__all__ = ["SMOOTH_WINDOW_M", "crop_to_cylinder", "cut_model", "fuse_reconstructions"]

#: Fused branches are smoothed along their length over this window (m): views' depth noise averages out.
SMOOTH_WINDOW_M = 0.025
#: Fragments are joined when their ends face each other within this angle (rad).
JOIN_ANGLE_RAD = np.deg2rad(35.0)


def _arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]) if len(points) else \
        np.zeros(0)


def _resample(b: Branch3D, step: float) -> dict:
    """Return a branch as arrays resampled every ``step`` m of arc: points, widths (m), colours (0..255)."""
    p = np.asarray(b.points, dtype=float)
    arc = _arc(p)
    if len(p) < 2 or arc[-1] <= 0:
        return {"points": p[:1].copy(), "width": np.asarray(b.width_m, float)[:1].copy(),
                "colour": np.asarray(b.colour, float)[:1].copy(), "weight": np.ones(min(1, len(p)))}
    s = np.linspace(0.0, arc[-1], max(2, int(np.ceil(arc[-1] / step)) + 1))
    pts = np.column_stack([np.interp(s, arc, p[:, k]) for k in range(3)])
    width = np.interp(s, arc, np.asarray(b.width_m, float))
    colour = np.column_stack([np.interp(s, arc, np.asarray(b.colour, float)[:, k]) for k in range(3)])
    return {"points": pts, "width": width, "colour": colour, "weight": np.ones(len(s))}


def _split_at_gaps(b: Branch3D, max_gap: float) -> list[Branch3D]:
    """Return the pieces of ``b`` between jumps longer than ``max_gap`` (m) from one point to the next."""
    p = np.asarray(b.points, dtype=float)
    ok = np.all(np.isfinite(p), axis=1)
    if len(p) < 2:
        return [b]
    gap = np.linalg.norm(np.diff(p, axis=0), axis=1)
    cuts = np.flatnonzero((gap > max_gap) | ~ok[1:] | ~ok[:-1]) + 1
    out = []
    for a, e in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(p)]]), strict=True):
        idx = np.arange(a, e)
        idx = idx[ok[idx]]
        if len(idx) >= 2:
            out.append(replace(b, points=p[idx], uv=np.asarray(b.uv)[idx], width_m=np.asarray(b.width_m)[idx],
                               width_px=np.asarray(b.width_px)[idx], colour=np.asarray(b.colour)[idx]))
    return out


def _param(points: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Return each point of ``q`` as an arc length along polyline ``points``, extrapolated past its ends (m)."""
    arc = _arc(points)
    if len(points) < 2:
        return np.zeros(len(q))
    a, ab = points[:-1], np.diff(points, axis=0)
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.einsum("kij,ij->ki", q[:, None, :] - a[None], ab) / L2[None]
    tc = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(a[None] + tc[..., None] * ab[None] - q[:, None, :], axis=2)
    i = np.argmin(d, axis=1)
    ti = t[np.arange(len(q)), i]
    first, last = i == 0, i == len(ab) - 1
    ti = np.where(first & (ti < 0), ti, np.where(last & (ti > 1), ti, np.clip(ti, 0, 1)))
    return arc[i] + ti * np.sqrt(L2[i])


def _merge(f: dict, b: dict, step: float) -> dict:
    """Return fused branch ``f`` with branch ``b`` averaged in: binned by arc length along ``f``."""
    s = np.concatenate([_param(f["points"], f["points"]), _param(f["points"], b["points"])])
    w = np.concatenate([f["weight"], b["weight"]])
    pts = np.vstack([f["points"], b["points"]])
    width = np.concatenate([f["width"], b["width"]])
    colour = np.vstack([f["colour"], b["colour"]])
    bins = np.floor((s - s.min()) / step).astype(int)
    out = {"points": [], "width": [], "colour": [], "weight": []}
    for k in np.unique(bins):
        m = bins == k
        ww = w[m]
        out["points"].append((pts[m] * ww[:, None]).sum(0) / ww.sum())
        out["width"].append(float((width[m] * ww).sum() / ww.sum()))
        out["colour"].append((colour[m] * ww[:, None]).sum(0) / ww.sum())
        out["weight"].append(float(ww.sum()))
    return {k: np.asarray(v) for k, v in out.items()}  # no "clean" key: smoothed again


def fuse_reconstructions(reconstructions: Sequence[Reconstruction], frame: str | None = None,
                         model: Reconstruction | None = None, merge_distance_m: float = 0.012,
                         min_overlap: float = 0.6, step_m: float = 0.005, attach_distance_m: float = 0.02,
                         min_length_m: float = 0.03, max_gap_m: float = 0.015,
                         join_distance_m: float = 0.025) -> Reconstruction:
    """Return one Reconstruction (m, in the views' common z-up ``frame``) fusing the branches of every view.

    See the module docstring. ``model``, a fusion made before (e.g. the plant model before a new look), is
    taken as fused already: the views' branches are merged into it, and only what changes is smoothed again.
    A view's branch is first split where two consecutive points lie more than ``max_gap_m`` apart (a depth
    outlier or a jump across a gap is no branch); after merging, fragments whose ends face each other within
    ``join_distance_m`` are joined into one branch, and branches shorter than ``min_length_m`` are dropped.
    """
    recs = list(reconstructions) + ([model] if model is not None else [])
    for k, r in enumerate(recs):
        if not isinstance(r, Reconstruction):
            raise VisionError(f"reconstructions[{k}] must be a Reconstruction, got {type(r).__name__}")
        if not r.z_up:
            raise VisionError(f"reconstructions[{k}] is in the camera frame; move every view into one z-up frame "
                              "first (Reconstruction.transformed with the camera pose)")
    frames = {r.frame for r in recs}
    if frame is None:
        if len(frames) > 1:
            raise VisionError(f"the reconstructions are in different frames {sorted(frames)}; fuse one frame at once")
        frame = frames.pop() if frames else "world"
    elif frames - {frame}:
        raise VisionError(f"frame={frame!r} but reconstructions are in {sorted(frames)}")
    for name, v in (("merge_distance_m", merge_distance_m), ("step_m", step_m), ("attach_distance_m",
                                                                                 attach_distance_m)):
        if not (np.isfinite(v) and v > 0):
            raise VisionError(f"{name} must be > 0 (m), got {v!r}")
    if not 0 < min_overlap <= 1:
        raise VisionError(f"min_overlap must be in (0, 1], got {min_overlap!r}")
    views = recs[:-1] if model is not None else recs
    pieces = [_resample(b, step_m) for r in views for b in r.branches for b in _split_at_gaps(b, max_gap_m)
              if len(b.points) >= 2]
    pieces.sort(key=lambda p: -float(_arc(p["points"])[-1]) if len(p["points"]) > 1 else 0.0)
    fused: list[dict] = []
    if model is not None:  # already fused, smoothed and joined: kept as it is unless a view changes it
        fused = [{"points": np.asarray(b.points, float), "width": np.asarray(b.width_m, float),
                  "colour": np.asarray(b.colour, float), "weight": np.full(len(b.points), 2.0), "clean": True}
                 for b in model.branches if len(b.points) >= 2]
    for b in pieces:
        if not fused:
            fused.append(b)
            continue
        owner = np.concatenate([np.full(len(f["points"]), i) for i, f in enumerate(fused)])
        tree = cKDTree(np.vstack([f["points"] for f in fused]))
        radii = np.concatenate([0.5 * f["width"] for f in fused])
        d, k = tree.query(b["points"])
        near = d <= np.maximum(merge_distance_m, 0.5 * b["width"] + radii[k])
        if near.mean() >= min_overlap:
            target = int(np.bincount(owner[k[near]]).argmax())
            fused[target] = _merge(fused[target], b, step_m)
            continue
        if near.any() and not near.all():
            # Starts (or ends) along a fused branch: keep the part off it (its parent is found later).
            far = np.flatnonzero(~near)
            keep = slice(max(far[0] - 1, 0), far[-1] + 2)
            b = {key: v[keep] for key, v in b.items()}
        fused.append(b)
    fused = _join_fragments([f for f in fused if len(f["points"]) >= 2], join_distance_m, JOIN_ANGLE_RAD)
    keep = [f for f in fused if _arc(f["points"])[-1] >= min_length_m]
    return _as_reconstruction(keep, frame, attach_distance_m, step_m)


def _end_tangent(p: np.ndarray, at_start: bool, span: int = 4) -> np.ndarray:
    """Return the unit direction a polyline leaves its start (pointing out of it) or its end."""
    q = p[: span + 1] if at_start else p[-span - 1:]
    d = (q[0] - q[-1]) if at_start else (q[-1] - q[0])
    n = float(np.linalg.norm(d))
    return d / n if n > 1e-9 else np.zeros(3)


def _join_fragments(fused: list[dict], distance: float, angle: float) -> list[dict]:
    """Return the branches with fragments joined end to end: ends nearer than ``distance`` (m) that continue each
    other (their directions and the gap between them within ``angle`` rad), nearest pairs first."""
    n = len(fused)
    if n < 2:
        return fused
    pos = np.array([[f["points"][0], f["points"][-1]] for f in fused]).reshape(-1, 3)  # end k of i: row 2i + k
    out_dir = np.array([[_end_tangent(f["points"], True), _end_tangent(f["points"], False)]
                        for f in fused]).reshape(-1, 3)
    cos_a = np.cos(angle)
    pairs = []
    for u, v in cKDTree(pos).query_pairs(distance):
        if u // 2 == v // 2:
            continue
        gap = pos[v] - pos[u]
        d = float(np.linalg.norm(gap))
        if float(np.dot(out_dir[u], -out_dir[v])) < cos_a:  # the two ends must point at each other
            continue
        if d > 1e-6 and (float(np.dot(gap / d, out_dir[u])) < cos_a or float(np.dot(-gap / d, out_dir[v])) < cos_a):
            continue
        pairs.append((d, u, v))
    group = list(range(n))

    def root(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    link: dict[int, int] = {}  # end row -> the end row it is joined to
    for _, u, v in sorted(pairs):
        if u in link or v in link or root(u // 2) == root(v // 2):
            continue
        link[u], link[v] = v, u
        group[root(u // 2)] = root(v // 2)
    if not link:
        return fused
    out, seen = [], set()
    for i in range(n):
        if i in seen:
            continue
        # Walk to one end of i's chain, then along it, orienting each fragment as it is met.
        j, entry = i, 0
        while (2 * j + entry) in link:
            nxt = link[2 * j + entry]
            j, entry = nxt // 2, 1 - nxt % 2
            if j == i:
                break
        chain, cur, enter = [], j, entry  # ``enter``: the end of ``cur`` the chain comes in by
        while True:
            seen.add(cur)
            f = fused[cur]
            chain.append(f if enter == 0 else {k: (v[::-1] if k != "clean" else v) for k, v in f.items()})
            leave = 2 * cur + (1 - enter)
            if leave not in link:
                break
            nxt = link[leave]
            cur, enter = nxt // 2, nxt % 2
            if cur in seen:
                break
        out.append({k: np.concatenate([c[k] for c in chain]) for k in ("points", "width", "colour", "weight")}
                   if len(chain) > 1 else chain[0])
    return out


def _smooth(f: dict, step: float, window_m: float = SMOOTH_WINDOW_M) -> dict:
    """Return branch arrays smoothed along the branch (moving average over ``window_m``), resampled every ``step``."""
    p = f["points"]
    k = int(round(window_m / step)) // 2
    if f.get("clean") or len(p) < 3 or k < 1:
        return f
    pad = np.vstack([np.repeat(p[:1], k, axis=0), p, np.repeat(p[-1:], k, axis=0)])
    kernel = np.ones(2 * k + 1) / (2 * k + 1)
    sm = np.column_stack([np.convolve(pad[:, j], kernel, mode="valid") for j in range(3)])
    sm[0], sm[-1] = p[0], p[-1]
    arc = _arc(sm)
    if arc[-1] <= 0:
        return f
    s = np.linspace(0.0, arc[-1], max(2, int(np.ceil(arc[-1] / step)) + 1))
    out = {"points": np.column_stack([np.interp(s, arc, sm[:, j]) for j in range(3)])}
    src = np.linspace(0.0, arc[-1], len(p))
    out["width"] = np.interp(s, src, f["width"])
    out["colour"] = np.column_stack([np.interp(s, src, f["colour"][:, j]) for j in range(3)])
    out["weight"] = np.interp(s, src, f["weight"])
    return out


def _as_reconstruction(fused: list[dict], frame: str, attach_distance_m: float, step_m: float) -> Reconstruction:
    """Return the Reconstruction of fused branch arrays: smoothed, oriented base to tip, with parents and children."""
    fused = [_smooth(f, step_m) for f in fused]
    n = len(fused)
    ends = [(f["points"][0], f["points"][-1]) for f in fused]
    # A branch's base: its end nearest another branch (within attach distance), else its lower end.
    parent: list[int | None] = [None] * n
    for i in range(n):
        best = None
        for end_k in (0, 1):
            e = ends[i][end_k]
            for j in range(n):
                if j == i:
                    continue
                d = float(np.min(np.linalg.norm(fused[j]["points"] - e, axis=1)))
                if d <= attach_distance_m and (best is None or d < best[0]):
                    best = (d, j, end_k)
        if best is not None and min(ends[best[1]][0][2], ends[best[1]][1][2]) < ends[i][best[2]][2]:
            parent[i] = best[1]
            if best[2] == 1:
                fused[i] = {k: (v[::-1] if k != "clean" else v) for k, v in fused[i].items()}
        elif ends[i][1][2] < ends[i][0][2]:
            fused[i] = {k: (v[::-1] if k != "clean" else v) for k, v in fused[i].items()}
    # Break any cycle: follow parents; a branch met twice loses its parent.
    for i in range(n):
        seen, j = set(), i
        while parent[j] is not None:
            if j in seen:
                parent[j] = None
                break
            seen.add(j)
            j = parent[j]
    children = [tuple(c for c in range(n) if parent[c] == i) for i in range(n)]
    branches = tuple(
        Branch3D(id=i, points=f["points"], uv=np.full((len(f["points"]), 2), np.nan), width_m=f["width"],
                 width_px=np.full(len(f["points"]), np.nan), colour=np.clip(np.round(f["colour"]), 0, 255).astype(
                     np.uint8), parent=parent[i], children=children[i])
        for i, f in enumerate(fused))
    roots = tuple(i for i in range(n) if parent[i] is None)
    return Reconstruction(branches=branches, nodes=np.zeros((0, 3)), roots=roots, frame=frame,
                          reason="" if branches else "no branch was seen in any view")


def cut_model(model: Reconstruction, branch_id: int, point: np.ndarray) -> Reconstruction:
    """Return ``model`` after a cut of branch ``branch_id`` at ``point`` (model frame, m): what was above is gone.

    The branch keeps its samples up to the nearest centreline point; its children attached beyond it, and
    their descendants, are removed. A cut at the very base removes the whole branch.
    """
    ids = {b.id: b for b in model.branches}
    if branch_id not in ids:
        raise VisionError(f"branch_id={branch_id!r} is not a branch of the model; ids are {sorted(ids)}")
    b = ids[branch_id]
    p = np.asarray(b.points, dtype=float)
    q = np.asarray(point, dtype=float).reshape(1, 3)
    s_cut = float(_param(p, q)[0])
    arc = _arc(p)
    removed: set[int] = set()

    def drop(i: int) -> None:
        removed.add(i)
        for c in ids[i].children:
            if c in ids and c not in removed:
                drop(c)

    for c in b.children:
        if c in ids:
            s_attach = float(_param(p, np.asarray(ids[c].points, float)[:1])[0])
            if s_attach > s_cut:
                drop(c)
    keep_n = int(np.searchsorted(arc, s_cut, side="right"))
    if keep_n < 2:  # cut at its base: the whole branch goes
        drop(branch_id)
    out = []
    for x in model.branches:
        if x.id in removed:
            continue
        kids = tuple(c for c in x.children if c not in removed)
        if x.id == branch_id:
            x = replace(x, points=p[:keep_n], uv=np.asarray(x.uv)[:keep_n], width_m=np.asarray(x.width_m)[:keep_n],
                        width_px=np.asarray(x.width_px)[:keep_n], colour=np.asarray(x.colour)[:keep_n], children=kids)
        elif kids != tuple(x.children):
            x = replace(x, children=kids)
        out.append(x)
    roots = tuple(r for r in model.roots if r not in removed)
    return replace(model, branches=tuple(out), roots=roots)


def crop_to_cylinder(rec: Reconstruction, centre_xy: Sequence[float], radius_m: float, z_range_m: Sequence[float],
                     min_points: int = 3) -> Reconstruction:
    """Return ``rec`` (a z-up frame, m) keeping only what lies in a vertical cylinder: the plant being pruned.

    A branch leaving the cylinder is split where it leaves; pieces of fewer than ``min_points`` points go.
    Parents and children are dropped (the fusion finds them again).
    """
    if not rec.z_up:
        raise VisionError("crop_to_cylinder needs a z-up frame; move the reconstruction out of the camera frame first")
    if not (np.isfinite(radius_m) and radius_m > 0):
        raise VisionError(f"radius_m must be > 0 (m), got {radius_m!r}")
    z0, z1 = (float(v) for v in z_range_m)
    if not z0 < z1:
        raise VisionError(f"z_range_m must be (low, high) with low < high (m), got {z_range_m!r}")
    c = np.asarray(centre_xy, dtype=float)
    out, next_id = [], 0
    for b in rec.branches:
        p = np.asarray(b.points, dtype=float)
        inside = (np.linalg.norm(p[:, :2] - c, axis=1) <= radius_m) & (p[:, 2] >= z0) & (p[:, 2] <= z1)
        inside &= np.all(np.isfinite(p), axis=1)
        if not inside.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
        for a, e in zip(edges[::2], edges[1::2], strict=True):
            if e - a < min_points:
                continue
            out.append(replace(b, id=next_id, points=p[a:e], uv=np.asarray(b.uv)[a:e],
                               width_m=np.asarray(b.width_m)[a:e], width_px=np.asarray(b.width_px)[a:e],
                               colour=np.asarray(b.colour)[a:e], parent=None, children=(), start_node=None,
                               end_node=None))
            next_id += 1
    return replace(rec, branches=tuple(out), roots=tuple(range(len(out))), nodes=np.zeros((0, 3)))
