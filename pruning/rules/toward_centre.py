"""``toward_centre``: remove the shoots that grow inward, toward the bush's vertical axis, at their base.

A shoot (any branch but a basal cane, so the rule needs the branch tree, ``"parent"``) grows inward when
its horizontal direction from base to tip lies within ``max_angle_deg`` of the direction from its base to
the axis, and it leans at least ``min_lean_deg`` from the vertical (an upright shoot has no horizontal
direction worth judging). Shoots that start on the axis are left alone (no inward there). The cut is
``offset_m`` out from its parent's surface; what grows on it goes with it.
"""

from __future__ import annotations

import numpy as np

from rosebot.pruning.bush import Bush, removal_cuts
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.params import check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["inward_angle", "toward_centre"]

NAME = "toward_centre"
#: A shoot starting closer than this to the axis (m) has no inward direction.
AXIS_RADIUS_M = 0.01


def inward_angle(bush: Bush, bid: int) -> tuple[float, float] | None:
    """Return (angle (deg) between the branch's horizontal direction and inward, its lean from vertical (deg)).

    None when the branch starts on the axis or has no horizontal extent.
    """
    pts = bush.points[bid]
    d = pts[-1] - pts[0]
    horiz = float(np.linalg.norm(d[:2]))
    r = bush.radial(pts[0])
    if np.linalg.norm(r) < AXIS_RADIUS_M or horiz < 1e-6:
        return None
    cos = float(np.dot(d[:2] / horiz, -r / np.linalg.norm(r)))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))), float(np.degrees(np.arctan2(horiz, d[2])))


@rule(NAME, needs=("parent",))
def toward_centre(plant: PlantModel, tool: Tool, *, max_angle_deg: float = 60.0, min_lean_deg: float = 10.0,
                  offset_m: float = 0.025) -> RuleResult:
    """Cut at its base every shoot (not a basal cane) whose direction points inward toward the bush's axis."""
    max_angle = check_number(NAME, "max_angle_deg", max_angle_deg, low=0.0, high=90.0, low_open=True, unit="deg")
    min_lean = check_number(NAME, "min_lean_deg", min_lean_deg, low=0.0, high=90.0, high_open=True, unit="deg")
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    if "parent" not in bush.features:
        return RuleResult(NAME, notes=((None, "the plant has no branch tree (feature 'parent'): shoots cannot be told "
                                              "from basal canes, none judged"),))
    cuts, notes, cut_s = [], [], {}
    for bid in bush.topological():
        if bush.parent[bid] is None or bush.removed_by(bid, cut_s) is not None:
            continue
        judged = inward_angle(bush, bid)
        if judged is None:
            continue
        angle, lean = judged
        if angle > max_angle or lean < min_lean:
            continue
        why = (f"grows toward the centre: from base to tip it points {angle:.0f} deg from the way to the axis "
               f"(limit {max_angle:.0f} deg), leaning {lean:.0f} deg from vertical; removed where it leaves "
               f"branch {bush.parent[bid]}")
        more, more_notes = removal_cuts(bush, bid, tool, NAME, why, offset_m=offset)
        cuts += more
        notes += more_notes
        if more:
            cut_s[bid] = more[0].s_m
    if not cuts and not notes:
        notes.append((None, f"no shoot grows toward the centre (within {max_angle:.0f} deg of the way to the axis)"))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
