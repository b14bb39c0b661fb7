"""Checks of a rule's parameters: each failure is a :class:`ParamError` naming the rule and the parameter.

Rules call these first, before they read the plant, so a rule set can check its parameters on load
(``rosebot.pruning.rule_set`` runs every rule once on an empty plant and reports the line of the key).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rosebot.pruning.errors import PruningError

__all__ = ["ParamError", "check_bool", "check_choice", "check_number"]


class ParamError(PruningError):
    """A rule parameter out of its range or of the wrong type; ``rule`` and ``param`` name it."""

    def __init__(self, rule: str, param: str, message: str) -> None:
        super().__init__(f"{rule}: {param} {message}")
        self.rule = rule
        self.param = param
        self.detail = f"{param} {message}"


def check_number(rule: str, name: str, value: object, *, low: float | None = None, high: float | None = None,
                 low_open: bool = False, high_open: bool = False, integer: bool = False, unit: str = "") -> float:
    """Return ``value`` as a float (an int when ``integer``) after checking its type and range; raise ParamError."""
    kind = "an integer" if integer else "a number"
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type:
        raise ParamError(rule, name, f"must be {kind}, got {value!r} ({type(value).__name__})")
    v = int(value) if integer else float(value)
    if not math.isfinite(v):
        raise ParamError(rule, name, f"must be finite, got {value!r}")
    bad_low = low is not None and (v <= low if low_open else v < low)
    bad_high = high is not None and (v >= high if high_open else v > high)
    if bad_low or bad_high:
        parts = []
        if low is not None:
            parts.append(f"{'>' if low_open else '>='} {low:g}")
        if high is not None:
            parts.append(f"{'<' if high_open else '<='} {high:g}")
        units = f" ({unit})" if unit else ""
        raise ParamError(rule, name, f"must be {' and '.join(parts)}{units}, got {value!r}")
    return v


def check_bool(rule: str, name: str, value: object) -> bool:
    """Return ``value`` after checking it is a bool (true/false); raise ParamError."""
    if not isinstance(value, bool):
        raise ParamError(rule, name, f"must be true or false, got {value!r} ({type(value).__name__})")
    return value


def check_choice(rule: str, name: str, value: object, choices: Sequence[str]) -> str:
    """Return ``value`` after checking it is one of ``choices``; raise ParamError listing them."""
    if not isinstance(value, str) or value not in choices:
        raise ParamError(rule, name, f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}")
    return value
