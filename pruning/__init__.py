"""rosebot.pruning: rules that turn a plant (ground truth or reconstructed) into cuts. Pure: no MuJoCo, no robot.

A rule reads a :class:`PlantModel` (branches with centrelines, radii and colours in one z-up frame) and a
:class:`Tool` (the jaw opening) and returns a :class:`RuleResult` of :class:`Cut`s, each with a point, a
cutting-plane normal, a preferred approach, the rule's name and a reason. Rule sets (TOML files, e.g.
``assets/rules/default.toml``) name rules with their parameters; :func:`run_rule_set` runs them and
combines their cuts (:func:`order_cuts`: merged, subsumed dropped, high and outside first).
"""

from rosebot.pruning.cut import Cut, RuleResult, Tool
from rosebot.pruning.errors import PruningError
from rosebot.pruning.ordering import DroppedCut, order_cuts
from rosebot.pruning.params import ParamError
from rosebot.pruning.plant import FEATURES, PlantBranch, PlantModel, check_plant
from rosebot.pruning.registry import RULES, RuleSpec, get_rule, rule, run_rule
from rosebot.pruning.rule_set import RuleSet, RuleSetResult, default_rule_set, load_rule_set, run_rule_set
from rosebot.pruning.rules import clean_cut_points  # noqa: F401  (registers the built-in rules)

__all__ = ["FEATURES", "RULES", "Cut", "DroppedCut", "ParamError", "PlantBranch", "PlantModel", "PruningError",
           "RuleResult", "RuleSet", "RuleSetResult", "RuleSpec", "Tool", "check_plant", "default_rule_set", "get_rule",
           "load_rule_set", "order_cuts", "rule", "run_rule", "run_rule_set"]
