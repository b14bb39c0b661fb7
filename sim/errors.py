"""The sim layer's errors: bad input to a scene, dataset, episode or command, and runs the physics could not carry."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["SimError", "check_choice"]


class SimError(ValueError):
    """Bad input to a sim function or command; the message names the argument and what was expected."""


def check_choice(name: str, value: object, allowed: Iterable[object]) -> None:
    """Return None if ``value`` is one of ``allowed``; raise SimError naming ``name`` and the choices."""
    allowed = list(allowed)
    if value not in allowed:
        raise SimError(f"{name}={value!r} is not valid; expected one of: {', '.join(repr(a) for a in allowed)}")
