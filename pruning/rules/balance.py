"""``balance``: a bush should not grow more on one side than the other (the paper's future work).

The bush is split by a vertical plane through its axis (the crown: the centroid of the roots' first
points), turned to the direction of the largest imbalance (searched every 2 degrees: the most wood on one
side less the other; of equal splits, the one nearest the wood's mean direction from the axis). Each side's wood is
its branch length (``measure = "length"``, m) or wood volume (``"volume"``, m3), counted per centreline
segment by the side its midpoint lies on (within 10 degrees of the plane, partly on each: half on the plane);
segments within ``axis_radius_m`` of the axis count for neither.
When the heavy side holds more than ``max_ratio`` times the light side, the longest branches of the
heavy side (those with more of their wood, with what grows on them, on the heavy side) are removed at
their base, one at a time, until the ratio is at most ``max_ratio``, at most ``max_cuts`` of them, never
making the light side the heavy one by more than the ratio.
"""

from __future__ import annotations

import numpy as np

from rosebot.pruning.bush import Bush, removal_cuts
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.params import check_choice, check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["balance", "side_weights"]

NAME = "balance"
#: Wood within this angle (deg) of the splitting plane counts partly on each side (half on the plane).
EDGE_DEG = 10.0


def side_weights(bush: Bush, *, measure: str = "length", axis_radius_m: float = 0.02
                 ) -> tuple[np.ndarray, dict[int, tuple[float, float]]]:
    """Return (the unit horizontal direction (2,) of the heavy side, {branch id: (wood on it, on the other side)}).

    Wood is m of branch (``"length"``) or m3 (``"volume"``) of each branch's own segments, split by the
    vertical plane through the axis across the returned direction.
    """
    mids, weights, owners = [], [], []
    for i in bush.ids:
        p, r = bush.points[i], bush.radii[i]
        if len(p) < 2:
            continue
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        w = seg if measure == "length" else np.pi * (0.5 * (r[1:] + r[:-1])) ** 2 * seg
        mids.append(0.5 * (p[1:] + p[:-1]))
        weights.append(w)
        owners.append(np.full(len(w), i))
    if not mids:
        return np.array([1.0, 0.0]), {i: (0.0, 0.0) for i in bush.ids}
    m, w, o = np.vstack(mids), np.concatenate(weights), np.concatenate(owners)
    rad = m[:, :2] - bush.axis_xy
    far = np.linalg.norm(rad, axis=1) >= axis_radius_m
    m, w, o, rad = m[far], w[far], o[far], rad[far]
    angles = np.deg2rad(np.arange(0.0, 360.0, 2.0))
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    # The side of each segment, softened over +-10 deg of the plane so that wood lying in it counts half each side.
    unit_rad = rad / np.linalg.norm(rad, axis=1)[:, None]
    side = np.clip(0.5 + (unit_rad @ dirs.T) / (2 * np.sin(np.deg2rad(EDGE_DEG))), 0.0, 1.0)  # (segments, directions)
    heavy = w @ side
    light = w @ (1.0 - side)
    diff = heavy - light
    # Many directions split the wood alike: of those, the one nearest the wood's own mean direction from the axis.
    mean_dir = (w[:, None] * unit_rad).sum(axis=0)
    ties = np.flatnonzero(diff >= diff.max() - 1e-9 * max(1.0, abs(diff.max())))
    best = int(ties[np.argmax(dirs[ties] @ mean_dir)])
    per = {i: (0.0, 0.0) for i in bush.ids}
    for i in bush.ids:
        mine = o == i
        per[i] = (float(w[mine] @ side[mine, best]), float(w[mine] @ (1.0 - side[mine, best])))
    return dirs[best], per


@rule(NAME)
def balance(plant: PlantModel, tool: Tool, *, max_ratio: float = 1.5, measure: str = "length", max_cuts: int = 3,
            axis_radius_m: float = 0.02, offset_m: float = 0.025) -> RuleResult:
    """Cut at their base the longest branches of a lopsided bush's heavy side until within ``max_ratio``."""
    ratio_max = check_number(NAME, "max_ratio", max_ratio, low=1.0, low_open=True)
    measure = check_choice(NAME, "measure", measure, ("length", "volume"))
    n_max = check_number(NAME, "max_cuts", max_cuts, low=1, integer=True)
    axis_r = check_number(NAME, "axis_radius_m", axis_radius_m, low=0.0, unit="m")
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    direction, own = side_weights(bush, measure=measure, axis_radius_m=axis_r)
    unit = "m" if measure == "length" else "cm3"
    scale = 1.0 if measure == "length" else 1e6
    sub = {}
    for i in bush.ids:  # each branch with what grows on it
        parts = [own[i]] + [own[d] for d in bush.descendants(i)]
        sub[i] = (sum(p[0] for p in parts), sum(p[1] for p in parts))
    heavy = sum(v[0] for v in own.values())
    light = sum(v[1] for v in own.values())
    towards = f"toward ({direction[0]:+.2f}, {direction[1]:+.2f})"
    if light <= 1e-12:
        return RuleResult(NAME, notes=((None, f"all the wood ({scale * heavy:.3f} {unit}) lies on one side of the axis "
                                              f"({towards}): no cut can balance it"),))
    ratio = heavy / light
    if ratio <= ratio_max:
        return RuleResult(NAME, notes=((None, f"balanced: {scale * heavy:.3f} vs {scale * light:.3f} {unit} of wood "
                                              f"either side of the axis at the most lopsided split (ratio "
                                              f"{ratio:.2f} <= {ratio_max:.2f})"),))
    start_ratio = ratio
    candidates = sorted((i for i in bush.ids if sub[i][0] > sub[i][1]), key=lambda i: (-bush.length[i], i))
    chosen: list[int] = []
    cuts, notes = [], []
    for bid in candidates:
        if ratio <= ratio_max or len(chosen) >= n_max:
            break
        if any(c in bush.ancestors(bid) or bid in bush.ancestors(c) for c in chosen):
            continue
        h, l_ = heavy - sub[bid][0], light - sub[bid][1]
        if h <= 0 or l_ <= 0 or l_ / h > ratio_max:
            continue  # it would tip the bush the other way
        why = (f"the bush is lopsided: {scale * heavy:.3f} vs {scale * light:.3f} {unit} of wood either side of the "
               f"axis (ratio {ratio:.2f} > {ratio_max:.2f}, heavy side {towards}); the longest branch left on the "
               f"heavy side ({bush.length[bid]:.3f} m, {scale * sub[bid][0]:.3f} {unit} there with what grows on "
               "it): removed at its base")
        more, more_notes = removal_cuts(bush, bid, tool, NAME, why, offset_m=offset, max_stub_m=0.05)
        notes += more_notes
        if not more:
            continue
        cuts += more
        chosen.append(bid)
        heavy, light, ratio = h, l_, h / l_
    if ratio > ratio_max:
        notes.append((None, f"still lopsided after {len(chosen)} cut branch(es): ratio {start_ratio:.2f} -> "
                            f"{ratio:.2f} (max_ratio {ratio_max:.2f}, max_cuts {n_max})"))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
