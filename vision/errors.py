"""The package-wide exception: every bad-input error rosebot raises is a ``RosebotError``.

It lives in :mod:`rosebot.vision` because vision is the lowest, pure layer that every other
package may import without pulling in MuJoCo, Pinocchio or torch.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["RosebotError", "check_choice"]


class RosebotError(ValueError):
    """Bad input to a rosebot function; the message names the argument and what was expected."""


def check_choice(name: str, value: object, allowed: Iterable[object]) -> None:
    """Return None if ``value`` is one of ``allowed``; raise RosebotError naming ``name`` and the choices."""
    allowed = list(allowed)
    if value not in allowed:
        choices = ", ".join(repr(a) for a in allowed)
        raise RosebotError(f"{name}={value!r} is not valid; expected one of: {choices}")
