"""``keep_strongest_canes``: keep the ``n`` thickest basal canes and remove the others at their base.

Renewal pruning of a shrub rose: a few strong canes are kept (thickness at the base, measured over its
first 2 cm, ties to the longer), the rest are taken out at the crown. A basal cane is a root of the branch
tree, so the rule needs ``"parent"``: without it every branch looks like a cane and none is judged. When a
cane is too thick for the jaws at its base, the cut moves up at most 5 cm (and takes the shoots below it).
"""

from __future__ import annotations

from rosebot.pruning.bush import Bush, removal_cuts
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.params import check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["keep_strongest_canes"]

NAME = "keep_strongest_canes"


@rule(NAME, needs=("parent",))
def keep_strongest_canes(plant: PlantModel, tool: Tool, *, n: int = 5, offset_m: float = 0.025) -> RuleResult:
    """Cut at their base all basal canes but the ``n`` thickest."""
    keep = check_number(NAME, "n", n, low=1, integer=True)
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    if "parent" not in bush.features:
        return RuleResult(NAME, notes=((None, "the plant has no branch tree (feature 'parent'): basal canes cannot be "
                                              "told from shoots, none judged"),))
    canes = sorted(bush.roots, key=lambda i: (-round(bush.base_diameter(i), 4), -bush.length[i], i))
    if len(canes) <= keep:
        return RuleResult(NAME, notes=((None, f"{len(canes)} basal canes, at most {keep} kept: none thinned out"),))
    weakest_kept = bush.base_diameter(canes[keep - 1])
    cuts, notes = [], []
    for rank, bid in enumerate(canes[keep:], start=keep + 1):
        why = (f"basal cane {rank} of {len(canes)} by thickness ({1e3 * bush.base_diameter(bid):.1f} mm at the base; "
               f"the {keep} kept are {1e3 * weakest_kept:.1f} mm or more): thinned out at its base")
        more, more_notes = removal_cuts(bush, bid, tool, NAME, why, offset_m=offset, max_stub_m=0.05)
        cuts += more
        notes += more_notes
    return RuleResult(NAME, tuple(cuts), tuple(notes))
