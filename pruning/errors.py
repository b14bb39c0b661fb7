"""The pruning layer's error: a malformed rule, rule set or plant raises a ``PruningError``."""

from __future__ import annotations

__all__ = ["PruningError"]


class PruningError(ValueError):
    """Bad input to a pruning rule or rule set; the message names the argument (or file, line and key)."""
