"""``clean_cut_points``: every point where a clean cut can be made, the robot's most basic rule.

A point is clean when the branch fits the jaws with the tool's tolerance to spare, it lies away from the
branch's ends and from where children start (so one branch is cut, whole), away from every other branch
(so the jaws close on this one only), and above the lowest part of the bush (where the arm would meet the
ground). Distances are relative to the plant and the tool: end clearance is at most a quarter of the
branch's length (a short twig still gets its middle), branch clearance is ``clearance_jaws`` jaw
openings, and the height floor is a fraction of the plant's height above its lowest point.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from rosebot.pruning.cut import Cut, RuleResult, Tool
from rosebot.pruning.errors import PruningError
from rosebot.pruning.geometry import arc_length, point_at, resample, tangent_at
from rosebot.pruning.plant import PlantModel, branch_by_id, parent_of
from rosebot.pruning.registry import rule

__all__ = ["clean_cut_points"]


def _child_starts(plant: PlantModel, ids: dict) -> dict[int, list[float]]:
    """Return {branch id: arc lengths (m) where its children start} (nearest centreline sample)."""
    out: dict[int, list[float]] = {i: [] for i in ids}
    for b in plant.branches:
        parent = parent_of(b, ids)
        if parent is None:
            continue
        pp = np.asarray(ids[parent].points, dtype=float)
        k = int(np.argmin(np.linalg.norm(pp - np.asarray(b.points, dtype=float)[0], axis=1)))
        out[parent].append(float(arc_length(pp)[k]))
    return out


@rule("clean_cut_points")
def clean_cut_points(plant: PlantModel, tool: Tool, *, step_m: float = 0.02, end_clearance_m: float = 0.03,
                     clearance_jaws: float = 2.0, min_height_fraction: float = 0.25) -> RuleResult:
    """Return a cut at every clean point, every ``step_m`` along each branch, and why other branches got none."""
    for name, v in (("step_m", step_m), ("end_clearance_m", end_clearance_m), ("clearance_jaws", clearance_jaws)):
        if not (np.isfinite(v) and v > 0):
            raise PruningError(f"clean_cut_points: {name} must be > 0, got {v!r}")
    if not 0 <= min_height_fraction < 1:
        raise PruningError(f"clean_cut_points: min_height_fraction must be in [0, 1), got {min_height_fraction!r}")
    ids = branch_by_id(plant)
    if not ids:
        return RuleResult("clean_cut_points", notes=((None, "the plant has no branches"),))
    z = np.concatenate([np.asarray(b.points, dtype=float)[:, 2] for b in plant.branches])
    floor = float(z.min() + min_height_fraction * (z.max() - z.min()))
    clearance = clearance_jaws * tool.jaw_opening_m
    # Every other branch's surface, sampled every 2 mm, for the clearance test.
    dense = {i: resample(b.points, b.radii, 0.002) for i, b in ids.items()}
    starts = _child_starts(plant, ids)
    cuts, notes = [], []
    for bid, b in ids.items():
        pts, radii = np.asarray(b.points, dtype=float), np.asarray(b.radii, dtype=float)
        length = float(arc_length(pts)[-1])
        if length <= 0:
            notes.append((bid, "no length"))
            continue
        end = min(end_clearance_m, 0.25 * length)
        s_all = np.arange(end, length - end + 1e-9, step_m)
        if len(s_all) == 0:
            s_all = np.array([0.5 * length])
        others = [dense[o] for o in ids if o != bid]
        tree = cKDTree(np.vstack([p for p, _ in others])) if others else None
        other_r = np.concatenate([r for _, r in others]) if others else None
        why = {"near a child's start": 0, "too thick": 0, "too low": 0, "near another branch": 0}
        kept = 0
        for s in s_all:
            if any(abs(s - cs) < end for cs in starts[bid]):
                why["near a child's start"] += 1
                continue
            p, r = point_at(pts, radii, float(s))
            if 2 * r > tool.max_diameter_m:
                why["too thick"] += 1
                continue
            if p[2] < floor:
                why["too low"] += 1
                continue
            if tree is not None:
                d, k = tree.query(p, k=min(8, tree.n))
                d, k = np.atleast_1d(d), np.atleast_1d(k)
                if np.any(d - other_r[k] - r < clearance):
                    why["near another branch"] += 1
                    continue
            t = tangent_at(pts, float(s))
            radial = np.array([p[0], p[1], 0.0])
            inward = -radial / np.linalg.norm(radial) if np.linalg.norm(radial) > 1e-6 else None
            if inward is not None and np.linalg.norm(inward - np.dot(inward, t) * t) < 0.26:
                inward = None  # within 15 deg of the branch: no use as an approach
            cuts.append(Cut(bid, p, t, 2 * r, "clean_cut_points",
                            f"clean cut point {s:.3f} m along branch {bid} (diameter {2e3 * r:.1f} mm)", plant.frame,
                            float(s), inward))
            kept += 1
        if kept == 0:
            detail = ", ".join(f"{k} at {v}" for k, v in why.items() if v)
            notes.append((bid, f"no clean point on its {length:.3f} m ({len(s_all)} tried: {detail}; diameter "
                               f"{2e3 * float(radii.max()):.1f} mm max, tool takes {1e3 * tool.max_diameter_m:.1f} mm, "
                               f"floor {floor:.3f} m, clearance {clearance:.3f} m)"))
    return RuleResult("clean_cut_points", tuple(cuts), tuple(notes))
