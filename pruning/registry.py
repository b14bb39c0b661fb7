"""The rule registry: a rule is a function ``(plant, tool, **params) -> RuleResult`` registered under a name.

Writing a rule takes a function and a decorator::

    from rosebot.pruning import Cut, RuleResult, rule

    @rule("tall_tips", needs=())
    def tall_tips(plant, tool, *, above_m: float = 0.8) -> RuleResult:
        '''Cut every branch tip higher than above_m.'''
        ...

Keyword-only parameters with defaults are the rule's parameters (what a rule-set file may set); ``needs``
lists the plant features it uses (``rosebot.pruning.plant.FEATURES``). ``run_rule`` checks the plant and
the parameters, and records the features the plant lacks in the result.

A rule may also ``adjust`` the cuts the other rules of a rule set chose (``outward_bud`` moves them down to
an outward bud): a function ``(cuts, plant, tool, **params) -> (cuts, notes)`` given to :func:`rule`, which
:func:`rosebot.pruning.rule_set.run_rule_set` calls with the rule's parameters after every rule has run.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass

from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.errors import PruningError
from rosebot.pruning.plant import FEATURES, PlantModel, check_plant

__all__ = ["RULES", "RuleSpec", "get_rule", "rule", "run_rule"]


@dataclass(frozen=True)
class RuleSpec:
    """A registered rule: its name, function, the plant features it needs and its parameters' defaults."""

    name: str
    function: Callable[..., RuleResult]
    needs: frozenset[str]
    defaults: dict
    #: ``(cuts, plant, tool, **params) -> (cuts, notes)`` applied to the other rules' cuts in a rule set, or None.
    adjust: Callable[..., tuple] | None = None

    @property
    def doc(self) -> str:
        """Return the first line of the rule's docstring."""
        return (inspect.getdoc(self.function) or "").splitlines()[0] if self.function.__doc__ else ""


#: Every registered rule by name.
RULES: dict[str, RuleSpec] = {}


def rule(name: str, needs: tuple[str, ...] = (), adjust: Callable[..., tuple] | None = None
         ) -> Callable[[Callable[..., RuleResult]], Callable[..., RuleResult]]:
    """Return a decorator registering a rule function under ``name`` (refused when the name is taken)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise PruningError(f"a rule name must be an identifier (letters, digits, _), got {name!r}")
    unknown = set(needs) - set(FEATURES)
    if unknown:
        raise PruningError(f"rule {name!r} needs unknown features {sorted(unknown)}; known: {list(FEATURES)}")

    def register(fn: Callable[..., RuleResult]) -> Callable[..., RuleResult]:
        if name in RULES and RULES[name].function is not fn:
            raise PruningError(f"a rule named {name!r} is already registered ({RULES[name].function.__module__})")
        sig = inspect.signature(fn)
        params = list(sig.parameters.values())
        if len(params) < 2 or params[0].kind is inspect.Parameter.KEYWORD_ONLY:
            raise PruningError(f"rule {name!r} must take (plant, tool, *, param=default, ...)")
        defaults = {}
        for p in params[2:]:
            if p.kind is not inspect.Parameter.KEYWORD_ONLY or p.default is inspect.Parameter.empty:
                raise PruningError(f"rule {name!r}: parameter {p.name!r} must be keyword-only with a default")
            defaults[p.name] = p.default
        RULES[name] = RuleSpec(name, fn, frozenset(needs), defaults, adjust)
        return fn

    return register


def get_rule(name: str) -> RuleSpec:
    """Return the registered rule ``name``; raise PruningError listing the rules otherwise."""
    import rosebot.pruning.rules  # noqa: F401  (registers the built-in rules)

    if name not in RULES:
        raise PruningError(f"no rule named {name!r}; rules are {', '.join(sorted(RULES))}")
    return RULES[name]


def run_rule(name: str, plant: PlantModel, tool: Tool, **params) -> RuleResult:
    """Return the RuleResult of rule ``name`` with ``params`` (the rest at their defaults) on ``plant``."""
    spec = get_rule(name)
    check_plant(plant)
    if not isinstance(tool, Tool):
        raise PruningError(f"tool must be a rosebot.pruning.Tool, got {type(tool).__name__}")
    unknown = set(params) - set(spec.defaults)
    if unknown:
        raise PruningError(f"rule {name!r} has no parameter {sorted(unknown)[0]!r}; its parameters are "
                           f"{sorted(spec.defaults) or 'none'}")
    result = spec.function(plant, tool, **params)
    if not isinstance(result, RuleResult):
        raise PruningError(f"rule {name!r} returned {type(result).__name__}, not a RuleResult")
    missing = tuple(sorted(spec.needs - set(plant.features)))
    if missing and not result.missing_features:
        result = RuleResult(result.rule, result.cuts, result.notes, missing)
    return result
