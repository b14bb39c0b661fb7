"""The control layer's error: every bad input a ``rosebot.control`` function refuses raises a ``ControlError``."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["ControlError", "check_choice"]


class ControlError(ValueError):
    """Bad input to a control function; the message names the argument and what was expected."""


def check_choice(name: str, value: object, allowed: Iterable[object]) -> None:
    """Return None if ``value`` is one of ``allowed``; raise ControlError naming ``name`` and the choices."""
    allowed = list(allowed)
    if value not in allowed:
        raise ControlError(f"{name}={value!r} is not valid; expected one of: {', '.join(repr(a) for a in allowed)}")
