"""rosebot.pruning: rules that turn a plant (ground truth or reconstructed) into cuts. Pure: no MuJoCo, no robot.

A rule reads a :class:`PlantModel` (branches with centrelines, radii and colours in one z-up frame) and a
:class:`Tool` (the jaw opening) and returns a :class:`RuleResult` of :class:`Cut`s, each with a point, a
cutting-plane normal, a preferred approach, the rule's name and a reason.
"""

from rosebot.pruning.cut import Cut, RuleResult, Tool
from rosebot.pruning.errors import PruningError
from rosebot.pruning.plant import FEATURES, PlantBranch, PlantModel, check_plant
from rosebot.pruning.registry import RULES, RuleSpec, get_rule, rule, run_rule
from rosebot.pruning.rules import clean_cut_points  # noqa: F401  (registers the built-in rules)

__all__ = ["FEATURES", "RULES", "Cut", "PlantBranch", "PlantModel", "PruningError", "RuleResult", "RuleSpec", "Tool",
           "check_plant", "get_rule", "rule", "run_rule"]
