"""``dead_wood``: remove dead (and dry) wood back to healthy tissue, from the plant's known health state.

Gardeners remove the dead, diseased and damaged wood first. For each dead part of the tree the topmost dead
branch is cut just above where it leaves its healthy parent (``offset_m`` out), or at the base of a dead
cane; when the base is too thick for the jaws the cut moves up at most ``max_stub_m`` (a dead stub is left,
and the note says so), and dead branches below such a cut are removed on their own. It needs the
health state (``"state"``: the simulator's ground truth); a plant without it gets no cuts and a note
(``dry_by_colour`` judges by colour instead).
"""

from __future__ import annotations

from rosebot.pruning.bush import Bush, removal_cuts
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.params import check_bool, check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["dead_wood"]

NAME = "dead_wood"


@rule(NAME, needs=("state",))
def dead_wood(plant: PlantModel, tool: Tool, *, include_dry: bool = True, offset_m: float = 0.025,
              max_stub_m: float = 0.2) -> RuleResult:
    """Cut dead (and, with ``include_dry``, dry) branches just above their healthy parent, or dead canes at the base."""
    dry = check_bool(NAME, "include_dry", include_dry)
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    stub = check_number(NAME, "max_stub_m", max_stub_m, low=0.0, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    if "state" not in bush.features:
        return RuleResult(NAME, notes=((None, "the plant has no health state (feature 'state'): dead wood not judged; "
                                              "dry_by_colour judges it by colour"),))
    bad_states = ("dead", "dry") if dry else ("dead",)
    state = {bid: str(getattr(b, "state", "healthy")) for bid, b in bush.branches.items()}
    bad = {bid for bid, st in state.items() if st in bad_states}
    cuts, notes = [], []
    for bid in bush.topological():
        parent = bush.parent[bid]
        if bid not in bad or parent in bad:
            continue
        where = (f"just above where it leaves branch {parent} ({state[parent]})" if parent is not None
                 else "at its base (a dead cane)" if state[bid] == "dead" else "at its base (a dry cane)")
        why = f"{state[bid]} wood: cut back to healthy tissue, {where}"
        more, more_notes = removal_cuts(bush, bid, tool, NAME, why, offset_m=offset, max_stub_m=stub,
                                        also_children=lambda c: c in bad, stuck_children=True)
        cuts += more
        notes += more_notes
    if not cuts and not notes:
        notes.append((None, "no branch is " + " or ".join(bad_states)))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
