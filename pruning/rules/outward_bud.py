"""``outward_bud``: cut about 5 mm above an outward-facing bud, so the new shoot grows away from the centre.

Standalone, the rule heads back every branch that rises above ``target_height_m`` (m above the plant's
lowest point) to ``above_m`` above its highest outward bud below that height, when that bud is at most
``max_shift_m`` (m of arc) below where the branch crosses the height (a branch already removed by a lower
heading cut is left to it). In a rule set (``adjust_other_rules``) it also moves each cut the
other rules chose down to ``above_m`` above the nearest outward bud below it, when that bud is at most
``max_shift_m`` lower, the moved cut takes off no more side shoots than the first, the tool can make it
and the branch is healthy. It needs the buds (``"buds"``: each with ``s`` and ``facing``); without them
nothing is headed and a note says so.
"""

from __future__ import annotations

from dataclasses import replace

from rosebot.pruning.bush import Bush, cut_fits, jaws, make_cut
from rosebot.pruning.cut import Cut, RuleResult, Tool
from rosebot.pruning.params import check_bool, check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule
from rosebot.pruning.rules.height_limit import first_crossing

__all__ = ["adjust_to_outward_buds", "outward_bud", "outward_buds"]

NAME = "outward_bud"


def outward_buds(branch: object) -> list[float]:
    """Return the arc lengths (m, ascending) of a branch's outward-facing buds (none when it has no ``buds``)."""
    return sorted(float(b.s) for b in getattr(branch, "buds", ()) or () if getattr(b, "facing", "") == "outward")


def _check(target_height_m, above_m, max_shift_m, adjust_other_rules) -> tuple[float, float, float, bool]:
    return (check_number(NAME, "target_height_m", target_height_m, low=0.0, low_open=True, unit="m"),
            check_number(NAME, "above_m", above_m, low=0.0, high=0.05, low_open=True, unit="m"),
            check_number(NAME, "max_shift_m", max_shift_m, low=0.0, low_open=True, unit="m"),
            check_bool(NAME, "adjust_other_rules", adjust_other_rules))


def adjust_to_outward_buds(cuts: list[Cut], plant: PlantModel, tool: Tool, *, target_height_m: float = 0.5,
                           above_m: float = 0.005, max_shift_m: float = 0.1, adjust_other_rules: bool = True
                           ) -> tuple[list[Cut], list[tuple[int | None, str]]]:
    """Return (cuts, notes): ``cuts`` each moved to ``above_m`` over the nearest outward bud within ``max_shift_m``."""
    _, above, shift, adjust = _check(target_height_m, above_m, max_shift_m, adjust_other_rules)
    if not adjust or not cuts:
        return list(cuts), []
    bush = Bush(plant)
    if "buds" not in bush.features:
        return list(cuts), [(None, "the plant has no buds (feature 'buds'): the other rules' cuts stay where they are")]
    out, notes = [], []
    for c in cuts:
        b = bush.branches.get(c.branch_id)
        if b is None:
            out.append(c)
            continue
        below = [s for s in outward_buds(b) if s + above <= c.s_m + 1e-9]
        if not below:
            out.append(c)
            continue
        if "state" in bush.features and getattr(b, "state", "healthy") != "healthy":
            out.append(c)
            continue
        s_new = below[-1] + above
        if c.s_m - s_new > shift:
            notes.append((c.branch_id, f"the {c.rule} cut at {c.s_m:.3f} m along branch {c.branch_id} has no outward "
                                       f"bud within {shift:.2f} m below it: left where it is"))
            out.append(c)
            continue
        if c.s_m - s_new < 1e-6:
            out.append(c)
            continue
        extra = bush.removed_with(c.branch_id, s_new) - bush.removed_with(c.branch_id, c.s_m)
        if extra:
            notes.append((c.branch_id, f"the {c.rule} cut at {c.s_m:.3f} m along branch {c.branch_id} stays: moving it "
                                       f"down to the outward bud at {below[-1]:.3f} m would also take branch(es) "
                                       f"{sorted(extra)}"))
            out.append(c)
            continue
        if not cut_fits(bush, c.branch_id, s_new, tool):
            notes.append((c.branch_id, f"the {c.rule} cut at {c.s_m:.3f} m along branch {c.branch_id} stays: at the "
                                       f"outward bud below it the branch is too thick for the {jaws(tool)}"))
            out.append(c)
            continue
        moved = make_cut(bush, c.branch_id, s_new, c.rule,
                         f"{c.reason}; moved {1e3 * (c.s_m - s_new):.0f} mm down to {1e3 * above:.0f} mm above the "
                         f"outward bud at {below[-1]:.3f} m along the branch ({NAME})")
        out.append(moved)
    return out, notes


@rule(NAME, needs=("buds",), adjust=adjust_to_outward_buds)
def outward_bud(plant: PlantModel, tool: Tool, *, target_height_m: float = 0.5, above_m: float = 0.005,
                max_shift_m: float = 0.1, adjust_other_rules: bool = True) -> RuleResult:
    """Head back every branch rising above ``target_height_m`` to ``above_m`` above its highest outward bud below it."""
    h, above, shift, _ = _check(target_height_m, above_m, max_shift_m, adjust_other_rules)
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    if "buds" not in bush.features:
        return RuleResult(NAME, notes=((None, "the plant has no buds (feature 'buds'): nothing headed back to an "
                                              "outward bud"),))
    limit = bush.ground_z + h
    cuts, notes, cut_s = [], [], {}
    for bid in bush.topological():
        s_h = first_crossing(bush, bid, limit)
        if s_h is None or bush.removed_by(bid, cut_s) is not None:
            continue
        below = [s for s in outward_buds(bush.branches[bid]) if s_h - shift <= s + above <= s_h + 1e-9]
        if not below:
            if s_h > 0:
                notes.append((bid, f"rises above {h:.2f} m but has no outward-facing bud within {shift:.2f} m below "
                                   "that height: not headed back"))
            continue
        s = below[-1] + above
        if not cut_fits(bush, bid, s, tool):
            notes.append((bid, f"its highest outward bud below {h:.2f} m is at {below[-1]:.3f} m along it, where it is "
                               f"too thick for the {jaws(tool)}: not headed back"))
            continue
        cut = make_cut(bush, bid, s, NAME, "headed back")
        cuts.append(replace(cut, reason=f"rises above {h:.2f} m: headed back to {1e3 * above:.0f} mm above its highest "
                                        f"outward bud below that height ({below[-1]:.3f} m along it, "
                                        f"{bush.height(cut.point):.3f} m high)"))
        cut_s[bid] = s
    if not cuts and not notes:
        notes.append((None, f"no branch rises above {h:.2f} m: nothing headed back"))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
