"""The vision layer's error: every bad input a ``rosebot.vision`` function refuses raises a ``VisionError``."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["VisionError", "check_choice"]


class VisionError(ValueError):
    """Bad input to a vision function; the message names the argument and what was expected."""


def check_choice(name: str, value: object, allowed: Iterable[object]) -> None:
    """Return None if ``value`` is one of ``allowed``; raise VisionError naming ``name`` and the choices."""
    allowed = list(allowed)
    if value not in allowed:
        raise VisionError(f"{name}={value!r} is not valid; expected one of: {', '.join(repr(a) for a in allowed)}")
