"""``thickness``: remove weak growth thinner than a minimum, and branches too thick to keep, at their base.

A branch is too thin when it is thinner than ``min_diameter_m`` along all of its length (its largest
diameter after a 5-sample median, so one noisy width of a reconstruction does not save it). It is too
thick when its base is over ``max_diameter_m``; such a branch is cut only where the tool can make the cut,
otherwise a note says it is too thick for the jaws (rules never ask for a cut the tool cannot make).
"""

from __future__ import annotations

from rosebot.pruning.bush import Bush, jaws, removal_cuts
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.params import ParamError, check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["thickness"]

NAME = "thickness"


@rule(NAME)
def thickness(plant: PlantModel, tool: Tool, *, min_diameter_m: float = 0.003, max_diameter_m: float = 0.015,
              offset_m: float = 0.025) -> RuleResult:
    """Cut at their base branches thinner than ``min_diameter_m`` all along, or thicker than ``max_diameter_m``."""
    lo = check_number(NAME, "min_diameter_m", min_diameter_m, low=0.0, unit="m")
    hi = check_number(NAME, "max_diameter_m", max_diameter_m, low=0.0, low_open=True, unit="m")
    if hi <= lo:
        raise ParamError(NAME, "max_diameter_m", f"must be > min_diameter_m ({lo:g} m), got {max_diameter_m!r}")
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    cuts, notes, cut_s = [], [], {}
    for bid in bush.topological():
        if bush.removed_by(bid, cut_s) is not None:
            continue
        thick, base = bush.thickest(bid), bush.base_diameter(bid)
        if thick < lo:
            why = (f"too thin: at most {1e3 * thick:.1f} mm thick along its {bush.length[bid]:.3f} m, under the "
                   f"{1e3 * lo:.1f} mm minimum (weak growth); removed at its base")
        elif base > hi:
            if base > tool.max_diameter_m:
                notes.append((bid, f"too thick for the {jaws(tool)}: {1e3 * base:.1f} mm at its base, over the "
                                   f"{1e3 * hi:.1f} mm limit: no cut"))
                continue
            why = f"too thick: {1e3 * base:.1f} mm at its base, over the {1e3 * hi:.1f} mm limit; removed at its base"
        else:
            continue
        more, more_notes = removal_cuts(bush, bid, tool, NAME, why, offset_m=offset)
        cuts += more
        notes += more_notes
        if more:
            cut_s[bid] = more[0].s_m
    if not cuts and not notes:
        notes.append((None, f"every branch is between {1e3 * lo:.1f} and {1e3 * hi:.1f} mm thick: none too thin or "
                            "too thick"))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
