"""How good the survey's plant model is against the bush's ground truth, phantom wood labelled by the scene.

:func:`plant_model_quality` measures a world-frame plant model (the episode's survey, per-view or volumetric)
against the initial ground-truth skeleton with :func:`rosebot.vision.model_metrics.model_scores`: 3D branch
precision / recall / F1 (a truth branch is found when >= 50 % of its visible centreline lies within 1 cm of
the model), accuracy and completeness at 0.5 / 1 / 2 cm, parent correctness, diameter error, and phantom wood
(model length with no truth centreline within 1 cm). A truth sample is visible when it lies inside at least
one survey view's frustum (the episode's ``centreline_in_view``; occlusion is ignored).

Phantom wood is split by what the scene has within ``LABEL_DISTANCE_M`` (1 cm) of each phantom sample, the
nearest surface deciding (:func:`scene_surfaces` snapshots the compiled MuJoCo scene after the survey):

* ``foliage``: a leaf, flower, sepal or hip of the bush;
* ``bush``: the bush's own bark, prickles or graft union, but more than 1 cm from its centreline (wood seen
  off its place: a depth error);
* ``neighbour``: a neighbouring bush of the bed (wood, leaves or flowers);
* ``distractor``: the garden's branch-like objects (:data:`DISTRACTORS`: stakes and their wires, twigs,
  training wires and vine eyes, fence pickets and rails, the hose, the support hoop, plant labels);
* ``background``: nothing of those within 1 cm (ground, walls, hedges, pots, weeds, or empty space).

:func:`aggregate_quality` sums the blocks of several plants (counts and lengths summed, shares weighted by
the lengths they are shares of). World frame, metres.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rosebot.sim.errors import SimError

if TYPE_CHECKING:
    import mujoco

__all__ = ["DISTRACTORS", "LABEL_DISTANCE_M", "PHANTOM_LABELS", "PLANT_MODELS", "SceneSurfaces", "aggregate_quality",
           "geom_category", "phantom_labeller", "plant_model_quality", "quality_line", "scene_surfaces"]

#: How an episode's survey makes its plant model (``EpisodeConfig.plant_model``; here, light to import, for the
#: command line): ``per-view`` (each view's reconstruction, fused:
#: :func:`rosebot.vision.multiview.fuse_reconstructions`) or ``volumetric`` (every view's mask and stereo depth
#: fused in a world-frame voxel grid inside the bush's cylinder, then the 3D skeleton:
#: :func:`rosebot.vision.skeleton3d.volumetric_model`).
PLANT_MODELS = ("per-view", "volumetric")

#: Phantom wood is labelled by the nearest surface within this distance (m); beyond it, ``background``.
LABEL_DISTANCE_M = 0.01
#: The phantom labels, in the order reports list them.
PHANTOM_LABELS = ("foliage", "bush", "neighbour", "distractor", "background")
#: The garden's branch-like objects (``env/<name><k>`` geoms of :mod:`rosebot.sim.world.environments`).
DISTRACTORS = ("stake", "stake_wire", "twig", "wire", "vine_eye", "picket", "rail", "hose", "hoop_leg", "hoop_ring",
               "label_stake", "label_tag")
#: The bush's own parts that are not foliage: branch meshes (``branch<id>``, per cable segment ``branch<id>.<j>``
#: in a compliant plant), its cables' capsules (``wood/<id>.<j>``), prickles and the graft union.
_BUSH_PARTS = ("branch", "wood/", "prickles", "crown")
_BASE_NAME = re.compile(r"^([a-z_]*?)[\d_]*$")


def geom_category(name: str, plant_index: int = 0) -> str:
    """Return the phantom label a scene geom named ``name`` stands for (``background`` for all else)."""
    if name.startswith(f"plant{plant_index}/"):
        part = name.split("/", 1)[1]
        if part.startswith("branch") and "/" in part:  # a compliant segment's extra: branch<id>.<j>/<kind>
            part = part.rsplit("/", 1)[1]
        return "bush" if part.startswith(_BUSH_PARTS) else "foliage"
    if name.startswith("env/neighbour"):
        return "neighbour"
    if name.startswith("env/"):
        m = _BASE_NAME.match(name[4:].split("/")[0])
        if m and m.group(1) in DISTRACTORS:
            return "distractor"
    return "background"


@dataclass(frozen=True)
class SceneSurfaces:
    """The labelled surfaces near the bush (world frame, m): mesh triangles and primitive geoms.

    ``triangles`` (T, 3, 3) with ``triangle_label`` (T,) indices into :data:`PHANTOM_LABELS`; ``primitives``
    as (label index, MuJoCo geom type, world position (3,), rotation (3, 3), size (3,)).
    """

    triangles: np.ndarray
    triangle_label: np.ndarray
    primitives: tuple


def scene_surfaces(model: mujoco.MjModel, geom_xpos: np.ndarray, geom_xmat: np.ndarray, centre_xy: Sequence[float],
                   radius_m: float, top_m: float, plant_index: int = 0, margin_m: float = 0.05) -> SceneSurfaces:
    """Return the SceneSurfaces (world frame, m) of every non-background geom within ``margin_m`` of the cylinder
    of ``radius_m`` about ``centre_xy`` from the ground to ``top_m`` (the bush's space).

    ``geom_xpos`` (ngeom, 3) and ``geom_xmat`` (ngeom, 9) are the geoms' world poses (``MjData``'s, taken when
    the scene was as it is to be judged: after the survey, before any cut).
    """
    import mujoco
    cx, cy = float(centre_xy[0]), float(centre_xy[1])
    tris, labs, prims = [], [], []
    for i in range(model.ngeom):
        label = geom_category(model.geom(i).name, plant_index)
        if label == "background":
            continue
        li = PHANTOM_LABELS.index(label)
        pos, R = np.array(geom_xpos[i], float), np.array(geom_xmat[i], float).reshape(3, 3)
        size = model.geom_size[i].copy()
        gtype = int(model.geom_type[i])
        if gtype == mujoco.mjtGeom.mjGEOM_MESH:
            k = int(model.geom_dataid[i])
            va, vn = int(model.mesh_vertadr[k]), int(model.mesh_vertnum[k])
            fa, fn = int(model.mesh_faceadr[k]), int(model.mesh_facenum[k])
            v = model.mesh_vert[va:va + vn].astype(float) @ R.T + pos
            t = v[model.mesh_face[fa:fa + fn]]
            c = t.mean(axis=1)
            reach = np.linalg.norm(t - c[:, None], axis=2).max(axis=1)
            near = (np.hypot(c[:, 0] - cx, c[:, 1] - cy) <= radius_m + margin_m + reach) & (
                c[:, 2] <= top_m + margin_m + reach)
            tris.append(t[near])
            labs.append(np.full(int(near.sum()), li, np.int64))
        else:
            extent = float(np.linalg.norm(size)) if gtype != mujoco.mjtGeom.mjGEOM_PLANE else np.inf
            if np.hypot(pos[0] - cx, pos[1] - cy) <= radius_m + margin_m + extent:
                prims.append((li, gtype, pos, R, size))
    return SceneSurfaces(triangles=np.concatenate(tris) if tris else np.zeros((0, 3, 3)),
                         triangle_label=np.concatenate(labs) if labs else np.zeros(0, np.int64),
                         primitives=tuple(prims))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the distance (m) of points p (N, 3) to segments a-b (N, 3)."""
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Return the distance (m) of points p (N, 3) to triangles (a, b, c) (N, 3 each): to the plane, else an edge."""
    ab, ac, ap = b - a, c - a, p - a
    d00, d01, d11 = (np.einsum("ij,ij->i", x, y) for x, y in ((ab, ab), (ab, ac), (ac, ac)))
    d20, d21 = np.einsum("ij,ij->i", ap, ab), np.einsum("ij,ij->i", ap, ac)
    den = d00 * d11 - d01 * d01
    ok = den > 1e-30
    den = np.where(ok, den, 1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = ok & (v >= 0) & (w >= 0) & (v + w <= 1)
    n = np.cross(ab, ac)
    plane = np.abs(np.einsum("ij,ij->i", ap, n)) / np.maximum(np.linalg.norm(n, axis=1), 1e-30)
    edges = np.minimum(np.minimum(_segment_distance(p, a, b), _segment_distance(p, b, c)), _segment_distance(p, c, a))
    return np.where(inside, plane, edges)


def _primitive_distance(p: np.ndarray, gtype: int, pos: np.ndarray, R: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Return the distance (m) of world points p (N, 3) to a solid primitive geom (0 inside it)."""
    import mujoco
    q = (p - pos) @ R  # in the geom's frame
    G = mujoco.mjtGeom
    if gtype == G.mjGEOM_SPHERE:
        return np.maximum(np.linalg.norm(q, axis=1) - size[0], 0.0)
    if gtype == G.mjGEOM_CAPSULE:
        z = np.clip(q[:, 2], -size[1], size[1])
        return np.maximum(np.linalg.norm(q - np.column_stack([0 * z, 0 * z, z]), axis=1) - size[0], 0.0)
    if gtype == G.mjGEOM_CYLINDER:
        dr = np.maximum(np.hypot(q[:, 0], q[:, 1]) - size[0], 0.0)
        return np.hypot(dr, np.maximum(np.abs(q[:, 2]) - size[1], 0.0))
    if gtype == G.mjGEOM_BOX:
        return np.linalg.norm(np.maximum(np.abs(q) - size, 0.0), axis=1)
    if gtype == G.mjGEOM_ELLIPSOID:  # a lower bound: the scaled radius times the smallest semi-axis
        return np.maximum(np.linalg.norm(q / size, axis=1) - 1.0, 0.0) * float(np.min(size))
    if gtype == G.mjGEOM_PLANE:
        half = np.where(size[:2] > 0, size[:2], np.inf)
        out = np.maximum(np.abs(q[:, :2]) - half, 0.0)
        return np.sqrt(np.sum(out ** 2, axis=1) + q[:, 2] ** 2)
    raise SimError(f"geom type {gtype} has no point distance here")


def phantom_labeller(surfaces: SceneSurfaces, distance_m: float = LABEL_DISTANCE_M):
    """Return a function of world points (K, 3) m returning one :data:`PHANTOM_LABELS` name each: the label of
    the nearest surface of ``surfaces`` within ``distance_m``, else ``background``."""
    from scipy.spatial import cKDTree

    if not (np.isfinite(distance_m) and distance_m > 0):
        raise SimError(f"distance_m must be > 0 (m), got {distance_m!r}")
    tris, tlab = surfaces.triangles, surfaces.triangle_label
    centre = tris.mean(axis=1) if len(tris) else np.zeros((0, 3))
    reach = np.linalg.norm(tris - centre[:, None], axis=2).max(axis=1) if len(tris) else np.zeros(0)

    def label(points: np.ndarray) -> list[str]:
        p = np.asarray(points, float).reshape(-1, 3)
        best = np.full(len(p), np.inf)
        lab = np.full(len(p), PHANTOM_LABELS.index("background"))
        if len(p) == 0:
            return []
        tree = cKDTree(p)
        lo, hi = p.min(0) - distance_m, p.max(0) + distance_m
        sel = np.flatnonzero(np.all((centre + reach[:, None] >= lo) & (centre - reach[:, None] <= hi), axis=1))
        if len(sel):
            hits = tree.query_ball_point(centre[sel], reach[sel] + distance_m)
            ti = np.repeat(sel, [len(h) for h in hits])
            pi = np.fromiter((j for h in hits for j in h), np.int64, count=len(ti))
            if len(ti):
                d = _triangle_distance(p[pi], tris[ti, 0], tris[ti, 1], tris[ti, 2])
                order = np.lexsort((d, pi))  # per point, its nearest triangle first
                first = order[np.r_[True, pi[order][1:] != pi[order][:-1]]]
                best[pi[first]] = d[first]
                lab[pi[first]] = tlab[ti[first]]
        for li, gtype, pos, R, size in surfaces.primitives:
            d = _primitive_distance(p, gtype, pos, R, size)
            closer = d < best
            best[closer] = d[closer]
            lab[closer] = li
        lab[best > distance_m] = PHANTOM_LABELS.index("background")
        return [PHANTOM_LABELS[i] for i in lab]

    return label


def plant_model_quality(model, skeleton, T_world_plant: np.ndarray, visible: np.ndarray | None,
                        surfaces: SceneSurfaces | None, **extra) -> dict:
    """Return the JSON-ready quality block of a world-frame plant ``model`` against the ground-truth ``skeleton``
    (plant frame, placed by ``T_world_plant``): see the module docstring; lengths in m, ``extra`` added as given."""
    from rosebot.vision.model_metrics import model_scores

    if model is None:
        raise SimError("model is None: no plant model to measure (the oracle's is the ground truth)")
    labeller = phantom_labeller(surfaces) if surfaces is not None else None
    s = model_scores(model, skeleton, T_truth=np.asarray(T_world_plant, float), visible=visible,
                     phantom_labels=labeller).to_dict()
    s.pop("matches")
    by_label = {k: float(s["phantom_by_label"].get(k, 0.0)) for k in PHANTOM_LABELS}
    by_label.update({k: float(v) for k, v in s["phantom_by_label"].items() if k not in by_label})
    s["phantom_by_label"] = by_label
    return {**extra, **s}


def _tolerance_keys(blocks: list[dict], name: str) -> list[str]:
    keys: list[str] = []
    for b in blocks:
        keys += [k for k in b[name] if k not in keys]
    return keys


def aggregate_quality(blocks: Sequence[dict | None]) -> dict | None:
    """Return the quality of several plants' blocks summed (None when none has one): branch and tree counts summed,
    accuracy weighted by model length, completeness by visible truth length, the median of the diameter errors
    (m), phantom lengths summed (m) and per plant; no wall time (the machine's: aggregates stay reproducible)."""
    bs = [b for b in blocks if b is not None]
    if not bs:
        return None
    n_model = sum(b["model_branches"] for b in bs)
    n_truth = sum(b["truth_branches"] for b in bs)
    found = sum(b["found"] for b in bs)
    correct = sum(b["correct_model_branches"] for b in bs)
    precision = correct / n_model if n_model else (1.0 if n_truth == 0 else 0.0)
    recall = found / n_truth if n_truth else (1.0 if n_model == 0 else 0.0)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    m_len = sum(b["model_length_m"] for b in bs)
    v_len = sum(b["visible_truth_length_m"] for b in bs)
    acc = {k: (sum(b["accuracy"].get(k, 0.0) * b["model_length_m"] for b in bs) / m_len if m_len > 0 else 0.0)
           for k in _tolerance_keys(bs, "accuracy")}
    comp = {k: (sum(b["completeness"].get(k, 0.0) * b["visible_truth_length_m"] for b in bs) / v_len
                if v_len > 0 else 0.0) for k in _tolerance_keys(bs, "completeness")}
    diam = [b["diameter_error_m"] for b in bs if b["diameter_error_m"] is not None]
    phantom = sum(b["phantom_m"] for b in bs)
    labels = list(PHANTOM_LABELS) + sorted({k for b in bs for k in b["phantom_by_label"]} - set(PHANTOM_LABELS))
    by_label = {k: float(sum(b["phantom_by_label"].get(k, 0.0) for b in bs)) for k in labels}
    return {"plants": len(bs), "precision": float(precision), "recall": float(recall), "f1": float(f1),
            "truth_branches": int(n_truth), "found": int(found), "model_branches": int(n_model),
            "correct_model_branches": int(correct), "accuracy": acc, "completeness": comp,
            "parent_correctness": sum(b["parent_correct"] for b in bs) / found if found else None,
            "parent_correct": int(sum(b["parent_correct"] for b in bs)),
            "diameter_error_m": float(np.median(diam)) if diam else None,
            "model_length_m": float(m_len), "visible_truth_length_m": float(v_len),
            "phantom_m": float(phantom), "phantom_m_per_plant": float(phantom / len(bs)),
            "phantom_by_label": by_label}


def quality_line(q: dict | None) -> str:
    """Return a quality block (one plant's or an aggregate) as one line of text (F1, parents, cm, mm, m)."""
    if q is None:
        return "no plant model"
    pc = "-" if q["parent_correctness"] is None else f"{q['parent_correctness']:.2f}"
    de = "-" if q["diameter_error_m"] is None else f"{1000 * q['diameter_error_m']:.1f}"
    acc = q["accuracy"].get("10mm", float("nan"))
    comp = q["completeness"].get("10mm", float("nan"))
    split = ", ".join(f"{k} {v:.2f}" for k, v in q["phantom_by_label"].items() if v > 0)
    return (f"3D branches P {q['precision']:.2f} R {q['recall']:.2f} F1 {q['f1']:.2f} ({q['found']}/"
            f"{q['truth_branches']} found), parents {pc}, accuracy@1cm {acc:.2f}, completeness@1cm {comp:.2f}, "
            f"diameter error {de} mm, phantom {q['phantom_m']:.2f} m" + (f" ({split})" if split else ""))
