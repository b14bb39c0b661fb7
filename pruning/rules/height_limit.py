"""``height_limit``: cut every branch that rises above a height, where it first crosses that height.

Heights are measured up the plant's z axis from its lowest point (the crown on the ground), so the rule
reads the same in the plant frame and in the world frame. A branch that starts above the limit is taken at
its base, unless a cut on the branch it grows from already removes it.
"""

from __future__ import annotations

import numpy as np

from rosebot.pruning.bush import TIP_MARGIN_M, Bush, base_s, cut_fits, jaws, make_cut
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.params import check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["first_crossing", "height_limit"]

NAME = "height_limit"
#: The cut may be this much lower (m along the branch) than where it crosses the limit, where the jaws reach better.
LOWER_M = 0.04


def first_crossing(bush: Bush, bid: int, limit_z: float) -> float | None:
    """Return the arc length (m) where branch ``bid`` first rises above ``limit_z`` (m, frame z), or None."""
    z = bush.points[bid][:, 2]
    above = np.flatnonzero(z > limit_z)
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0:
        return 0.0
    arc = bush.arc[bid]
    f = (limit_z - z[k - 1]) / (z[k] - z[k - 1])
    return float(arc[k - 1] + f * (arc[k] - arc[k - 1]))


@rule(NAME)
def height_limit(plant: PlantModel, tool: Tool, *, max_height_m: float = 0.55, offset_m: float = 0.025
                 ) -> RuleResult:
    """Cut every branch rising above ``max_height_m`` (m above the plant's lowest point) where it first crosses it."""
    h = check_number(NAME, "max_height_m", max_height_m, low=0.0, low_open=True, unit="m")
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    limit = bush.ground_z + h
    cuts, notes, cut_s = [], [], {}
    for bid in bush.topological():
        s = first_crossing(bush, bid, limit)
        if s is None or bush.removed_by(bid, cut_s) is not None:
            continue
        top = bush.height(bush.points[bid][bush.points[bid][:, 2].argmax()])
        base = base_s(bush, bid, offset)
        if s == 0.0:
            s = base
            where = f"it starts above the {h:.2f} m limit: cut at its base"
        elif s < base:
            s = base
            where = f"it crosses {h:.2f} m right where it starts: cut at its base"
        else:
            where = f"cut where it first crosses {h:.2f} m"
        if s > bush.length[bid] - TIP_MARGIN_M:
            notes.append((bid, f"its tip reaches {top:.3f} m, just over the {h:.2f} m limit: less than "
                               f"{1e3 * TIP_MARGIN_M:.0f} mm would come off, no cut"))
            continue
        if not cut_fits(bush, bid, s, tool):
            notes.append((bid, f"rises to {top:.3f} m, over the {h:.2f} m limit, but is "
                               f"{1e3 * bush.diameter_at(bid, s):.1f} mm where it crosses it, too thick for the "
                               f"{jaws(tool)}: no cut"))
            continue
        below = [bush.attach_s[c] for c in bush.children[bid] if bush.attach_s[c] < s]
        lower = -min([LOWER_M] + [s - a - 0.005 for a in below])  # lower, but not below a shoot that stays
        cuts.append(make_cut(bush, bid, s, NAME, f"rises to {top:.3f} m above the ground, over the {h:.2f} m "
                                                 f"limit: {where}", (min(lower, 0.0), 0.0)))
        cut_s[bid] = s
    if not cuts and not notes:
        tallest = max(bush.height(p[p[:, 2].argmax()]) for p in bush.points.values())
        notes.append((None, f"no branch rises above {h:.2f} m (the plant is {tallest:.3f} m tall)"))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
