"""How good a 3D plant model is against the ground truth: branches found, accuracy, tree, diameters, phantom wood.

Both plants are anything with ``branches``, each with ``id``, ``points`` (N, 3) m, ``radii`` (N,) m and
``parent`` (the plant protocol of the pruning rules: a ``Reconstruction`` in the world frame, the
simulator's ``PlantSkeleton``, or :func:`plant_from_arrays`). The truth may be in another frame: ``T_truth``
(4x4) maps it into the model's. Every centreline is resampled every ``step_m`` and each sample stands for
that much length, so shares below are shares of length. Distances are between centrelines.

* **Branches** (3D precision, recall, F1): a truth branch is *found* when at least ``found_share`` of its
  visible centreline lies within ``found_m`` of the model's; a model branch is *correct* when that share of
  it lies within ``found_m`` of the truth's. Recall counts truth branches with some visible centreline.
  ``visible`` is an optional bool per truth centreline sample (branches in order), e.g. what the survey's
  views saw; without it all is visible.
* **Accuracy / completeness** at each tolerance: the share of model length within it of the truth, and of
  visible truth length within it of the model (the 3DRMS garden challenge's pair).
* **Matching and parent correctness**: a found truth branch's match is the model branch nearest to most of
  its covered visible length; a match whose model parent lies mostly along the same truth branch (the model
  split it) is followed down to its lowest such piece. A found branch's parent is then correct when its
  truth parent is the crown and that piece is a root; or when that piece's parent covers at least
  ``min(found_m, half its length)`` of the truth parent while the piece itself covers less than half of the
  parent's covered length; or when it continues its parent from the parent's end (a dieback tip) and the
  piece is the parent's match.
* **Diameter error**: the median absolute difference (m) of model and truth diameters at the covered visible
  truth samples.
* **Phantom wood**: model length with no truth centreline within ``found_m``, split by a label from
  ``phantom_labels``: a function of world points (K, 3) returning one label each (e.g. ``"foliage"``,
  ``"neighbour"``, ``"distractor"``, ``"background"``: the simulator knows what is there), or one label per
  model centreline sample (branches in order).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from rosebot.vision.errors import VisionError

__all__ = ["DEFAULT_TOLERANCES_M", "ModelScores", "PlainBranch", "PlainPlant", "model_scores", "plant_from_arrays"]

#: Accuracy and completeness tolerances (m).
DEFAULT_TOLERANCES_M = (0.005, 0.01, 0.02)


@dataclass(frozen=True)
class PlainBranch:
    """A branch given as arrays: id, centreline (N, 3) m, radii (N,) m, parent id (None: a root)."""

    id: int
    points: np.ndarray
    radii: np.ndarray
    parent: int | None = None


@dataclass(frozen=True)
class PlainPlant:
    """A plant given as arrays: its branches, in ``frame``."""

    branches: tuple[PlainBranch, ...]
    frame: str = "world"


def plant_from_arrays(points: Sequence[np.ndarray], radii: Sequence[np.ndarray],
                      parents: Sequence[int | None], ids: Sequence[int] | None = None,
                      frame: str = "world") -> PlainPlant:
    """Return a PlainPlant from per-branch centrelines (N, 3) m, radii (N,) m and parent ids (None: root)."""
    n = len(points)
    ids = list(range(n)) if ids is None else list(ids)
    if not (len(radii) == len(parents) == len(ids) == n):
        raise VisionError(f"points, radii, parents and ids must have one entry per branch, got {len(points)}, "
                          f"{len(radii)}, {len(parents)}, {len(ids)}")
    return PlainPlant(tuple(PlainBranch(int(i), np.asarray(p, float).reshape(-1, 3), np.asarray(r, float).ravel(),
                                        None if q is None else int(q))
                            for i, p, r, q in zip(ids, points, radii, parents, strict=True)), frame)


@dataclass(frozen=True)
class ModelScores:
    """The measurements of one model against its truth (see the module docstring); lengths in m."""

    precision: float
    recall: float
    f1: float
    truth_branches: int
    found: int
    model_branches: int
    correct_model_branches: int
    accuracy: dict
    completeness: dict
    parent_correctness: float | None
    parent_correct: int
    diameter_error_m: float | None
    model_length_m: float
    visible_truth_length_m: float
    phantom_m: float
    phantom_by_label: dict
    matches: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Return the scores as a JSON-ready dict (m; tolerance keys in mm)."""
        def mm(d: dict) -> dict:
            return {f"{1000 * k:g}mm": float(v) for k, v in d.items()}

        return {"precision": self.precision, "recall": self.recall, "f1": self.f1,
                "truth_branches": self.truth_branches, "found": self.found, "model_branches": self.model_branches,
                "correct_model_branches": self.correct_model_branches, "accuracy": mm(self.accuracy),
                "completeness": mm(self.completeness), "parent_correctness": self.parent_correctness,
                "parent_correct": self.parent_correct, "diameter_error_m": self.diameter_error_m,
                "model_length_m": self.model_length_m, "visible_truth_length_m": self.visible_truth_length_m,
                "phantom_m": self.phantom_m, "phantom_by_label": dict(self.phantom_by_label),
                "matches": {str(k): int(v) for k, v in self.matches.items()}}


def _plant_branches(plant: object, name: str) -> list:
    if not hasattr(plant, "branches"):
        raise VisionError(f"{name} must be a plant (with branches of id, points, radii, parent), got "
                          f"{type(plant).__name__}")
    out = []
    for b in plant.branches:
        for attr in ("id", "points", "radii", "parent"):
            if not hasattr(b, attr):
                raise VisionError(f"{name}: a branch ({type(b).__name__}) has no {attr!r}")
        p, r = np.asarray(b.points, float), np.asarray(b.radii, float)
        if p.ndim != 2 or p.shape[1] != 3 or r.shape != (len(p),):
            raise VisionError(f"{name}: branch {b.id} needs points (N, 3) m and radii (N,) m, got {p.shape}, {r.shape}")
        out.append(b)
    return out


def _resample(p: np.ndarray, r: np.ndarray, step: float):
    """Return (points (K, 3), radii (K,), length weight (K,) m, source sample index (K,)) every ``step`` m."""
    if len(p) == 1:
        return p.copy(), r.copy(), np.zeros(1), np.zeros(1, np.int64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    L = float(arc[-1])
    if L <= 0:
        return p[:1].copy(), r[:1].copy(), np.zeros(1), np.zeros(1, np.int64)
    n = max(2, int(np.ceil(L / step)) + 1)
    s = np.linspace(0.0, L, n)
    q = np.column_stack([np.interp(s, arc, p[:, k]) for k in range(3)])
    rr = np.interp(s, arc, r)
    w = np.full(n, L / (n - 1))
    w[0] = w[-1] = 0.5 * L / (n - 1)
    src = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(p) - 1)
    nxt = np.minimum(src + 1, len(p) - 1)
    src = np.where(np.abs(arc[nxt] - s) < np.abs(s - arc[src]), nxt, src)  # the nearer original sample
    return q, rr, w, src


def _dense(branches: list, step: float, T: np.ndarray | None = None):
    """Return the concatenated dense samples of branches: points, radii, weights, branch index, source index."""
    pts, rad, wts, own, src = [], [], [], [], []
    base = 0
    for i, b in enumerate(branches):
        p = np.asarray(b.points, float)
        if T is not None:
            p = p @ T[:3, :3].T + T[:3, 3]
        q, r, w, s = _resample(p, np.asarray(b.radii, float), step)
        pts.append(q)
        rad.append(r)
        wts.append(w)
        own.append(np.full(len(q), i))
        src.append(s + base)
        base += len(p)
    if not pts:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return (np.vstack(pts), np.concatenate(rad), np.concatenate(wts), np.concatenate(own).astype(np.int64),
            np.concatenate(src).astype(np.int64))


def _nearest(tree_points: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if len(tree_points) == 0:
        return np.full(len(query), np.inf), np.zeros(len(query), np.int64)
    d, k = cKDTree(tree_points).query(query)
    return np.asarray(d), np.asarray(k, np.int64)


def _root_parent(b, ids: set[int]) -> int | None:
    p = b.parent
    if p is None:
        return None
    p = int(p)
    return p if p in ids and p != int(b.id) else None


def model_scores(model: object, truth: object, T_truth: np.ndarray | None = None,
                 visible: np.ndarray | None = None,
                 phantom_labels: Callable[[np.ndarray], Sequence[str]] | Sequence[str] | None = None,
                 tolerances_m: Sequence[float] = DEFAULT_TOLERANCES_M, found_m: float = 0.01,
                 found_share: float = 0.5, step_m: float = 0.002) -> ModelScores:
    """Return the ModelScores of ``model`` against ``truth`` (model frame; ``T_truth`` maps truth into it, m)."""
    mb = _plant_branches(model, "model")
    tb = _plant_branches(truth, "truth")
    if T_truth is not None:
        T_truth = np.asarray(T_truth, float)
        if T_truth.shape != (4, 4) or not np.all(np.isfinite(T_truth)):
            raise VisionError(f"T_truth must be a finite 4x4 transform, got shape {T_truth.shape}")
    n_truth_samples = sum(len(np.asarray(b.points)) for b in tb)
    if visible is not None:
        visible = np.asarray(visible)
        if visible.shape != (n_truth_samples,) or visible.dtype != bool:
            raise VisionError(f"visible must be a bool array of one entry per truth centreline sample "
                              f"({n_truth_samples}), got {visible.dtype} {visible.shape}")
    for name, v in (("found_m", found_m), ("step_m", step_m)):
        if not (np.isfinite(v) and v > 0):
            raise VisionError(f"{name} must be > 0 (m), got {v!r}")
    if not 0 < found_share <= 1:
        raise VisionError(f"found_share must be in (0, 1], got {found_share!r}")
    tol = tuple(float(t) for t in tolerances_m)
    if not tol or any(not (np.isfinite(t) and t > 0) for t in tol):
        raise VisionError(f"tolerances_m must be positive lengths (m), got {tolerances_m!r}")
    n_model_samples = sum(len(np.asarray(b.points)) for b in mb)
    if phantom_labels is not None and not callable(phantom_labels) and len(phantom_labels) != n_model_samples:
        raise VisionError(f"phantom_labels must be a function of points or one label per model centreline sample "
                          f"({n_model_samples}), got {len(phantom_labels)} labels")

    tp, tr, tw, town, tsrc = _dense(tb, step_m, T_truth)
    mp, mr, mw, mown, msrc = _dense(mb, step_m)
    tvis = np.ones(len(tp), bool) if visible is None else visible[tsrc]
    d_t2m, k_t2m = _nearest(mp, tp)
    d_m2t, k_m2t = _nearest(tp, mp)
    n_tb, n_mb = len(tb), len(mb)

    # Branches found (truth) and correct (model).
    vis_len = np.bincount(town, weights=tw * tvis, minlength=n_tb)
    cov = d_t2m <= found_m
    cov_vis_len = np.bincount(town, weights=tw * (tvis & cov), minlength=n_tb)
    considered = vis_len > 0
    found = considered & (cov_vis_len >= found_share * np.maximum(vis_len, 1e-12))
    m_len = np.bincount(mown, weights=mw, minlength=n_mb)
    m_near = np.bincount(mown, weights=mw * (d_m2t <= found_m), minlength=n_mb)
    correct = (m_len > 0) & (m_near >= found_share * np.maximum(m_len, 1e-12))
    n_considered, n_found = int(considered.sum()), int(found.sum())
    n_model = int((m_len > 0).sum()) if n_mb else 0
    recall = n_found / n_considered if n_considered else (1.0 if n_model == 0 else 0.0)
    precision = int(correct.sum()) / n_model if n_model else (1.0 if n_considered == 0 else 0.0)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0

    # Accuracy and completeness.
    total_m = float(mw.sum())
    total_vis = float((tw * tvis).sum())
    accuracy = {t: float((mw * (d_m2t <= t)).sum() / total_m) if total_m > 0 else 0.0 for t in tol}
    completeness = {t: float((tw * tvis * (d_t2m <= t)).sum() / total_vis) if total_vis > 0 else 0.0 for t in tol}

    # Matching: truth branch -> the model branch covering most of its visible length.
    m_of = mown[k_t2m] if len(mp) else np.zeros(len(tp), np.int64)
    cover = np.zeros((n_tb, max(n_mb, 1)))  # covered length (all samples) of truth i by model j
    if n_mb:
        np.add.at(cover, (town[cov], m_of[cov]), tw[cov])
    cover_vis = np.zeros_like(cover)
    if n_mb:
        sel = cov & tvis
        np.add.at(cover_vis, (town[sel], m_of[sel]), tw[sel])
    match = {i: int(np.argmax(cover_vis[i])) for i in np.flatnonzero(found)}
    t_ids = [int(b.id) for b in tb]
    t_index = {bid: i for i, bid in enumerate(t_ids)}
    m_ids = [int(b.id) for b in mb]
    m_index = {bid: j for j, bid in enumerate(m_ids)}
    t_len = np.bincount(town, weights=tw, minlength=n_tb)

    # Parent correctness. A truth branch the model split into pieces is followed down its own pieces first.
    near_m = d_m2t <= found_m
    mcover = np.zeros((max(n_mb, 1), n_tb))  # model length of j within found_m of truth i
    if len(mp):
        np.add.at(mcover, (mown[near_m], town[k_m2t[near_m]]), mw[near_m])
    t_id_set, m_id_set = set(t_ids), set(m_ids)
    n_right = 0
    for i, j in match.items():
        tparent = _root_parent(tb[i], t_id_set)
        seen = {j}
        mparent = _root_parent(mb[j], m_id_set)
        while mparent is not None and m_index[mparent] not in seen and \
                mcover[m_index[mparent], i] >= 0.5 * max(m_len[m_index[mparent]], 1e-12):
            seen.add(m_index[mparent])
            j = m_index[mparent]
            mparent = _root_parent(mb[j], m_id_set)
        if tparent is None:
            n_right += mparent is None
            continue
        pi = t_index[tparent]
        p_cov = cover[pi].sum()
        if mparent is not None:
            mpj = m_index[mparent]
            if cover[pi, mpj] >= min(found_m, 0.5 * t_len[pi]) and cover[pi, j] < 0.5 * max(p_cov, 1e-12):
                n_right += 1
                continue
        first = np.asarray(tb[i].points, float)[0]
        last = np.asarray(tb[pi].points, float)[-1]
        if p_cov > 0 and np.linalg.norm(first - last) <= found_m and int(np.argmax(cover[pi])) == j:
            n_right += 1  # a continuation of its parent (a dieback tip): one model branch for both is right
    parent_correctness = n_right / len(match) if match else None

    # Diameters at covered visible truth samples.
    sel = cov & tvis
    diameter_error = float(np.median(np.abs(2 * mr[k_t2m[sel]] - 2 * tr[sel]))) if sel.any() and len(mp) else None

    # Phantom wood.
    ph = d_m2t > found_m
    phantom = float(mw[ph].sum())
    by_label: dict[str, float] = {}
    if ph.any():
        if phantom_labels is None:
            labels = np.array(["unlabelled"] * int(ph.sum()), dtype=object)
        elif callable(phantom_labels):
            labels = np.asarray(list(phantom_labels(mp[ph])), dtype=object)
            if len(labels) != int(ph.sum()):
                raise VisionError(f"phantom_labels returned {len(labels)} labels for {int(ph.sum())} points")
        else:
            labels = np.asarray(list(phantom_labels), dtype=object)[msrc[ph]]
        for lab, w in zip(labels, mw[ph], strict=True):
            by_label[str(lab)] = by_label.get(str(lab), 0.0) + float(w)
    return ModelScores(precision=float(precision), recall=float(recall), f1=float(f1),
                       truth_branches=n_considered, found=n_found, model_branches=n_model,
                       correct_model_branches=int(correct.sum()), accuracy=accuracy, completeness=completeness,
                       parent_correctness=parent_correctness, parent_correct=int(n_right),
                       diameter_error_m=diameter_error, model_length_m=total_m, visible_truth_length_m=total_vis,
                       phantom_m=phantom, phantom_by_label=by_label,
                       matches={t_ids[i]: m_ids[j] for i, j in match.items()})
