"""A rule of my own garden: shorten the basal canes that grow too tall, to two thirds of their length.

Importing this module registers the rule ``shorten_canes``; ``my_rules.toml`` runs it after ``dead_wood``.
"""

from rosebot.pruning import RuleResult, rule
from rosebot.pruning.bush import Bush, cut_fits, jaws, make_cut
from rosebot.pruning.params import check_number

NAME = "shorten_canes"


@rule(NAME, needs=("parent",))
def shorten_canes(plant, tool, *, max_height_m: float = 0.7, keep_fraction: float = 2 / 3) -> RuleResult:
    """Cut every basal cane rising above max_height_m (m above the crown) at keep_fraction of its length."""
    limit = check_number(NAME, "max_height_m", max_height_m, low=0.0, low_open=True, unit="m")
    keep = check_number(NAME, "keep_fraction", keep_fraction, low=0.0, high=1.0, low_open=True, high_open=True)
    bush = Bush(plant)
    if "parent" not in bush.features:  # without the branch tree every branch would look like a cane
        return RuleResult(NAME, notes=((None, "the plant has no branch tree: canes not judged"),))
    cuts, notes = [], []
    for cane in bush.roots:
        top = bush.height(bush.points[cane][bush.points[cane][:, 2].argmax()])
        if top <= limit:
            continue
        s = keep * bush.length[cane]
        if not cut_fits(bush, cane, s, tool):
            notes.append((cane, f"rises to {top:.2f} m but is too thick for the {jaws(tool)} at {s:.2f} m"))
            continue
        cuts.append(make_cut(bush, cane, s, NAME, f"rises to {top:.2f} m, over {limit:.2f} m: shortened to "
                                                  f"{keep:.0%} of its {bush.length[cane]:.2f} m"))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
