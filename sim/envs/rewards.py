"""Reward weights of the environments: the defaults, overridden by a user's dict, checked once for both envs."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from rosebot.sim.errors import SimError, check_choice

__all__ = ["reward_weights"]


def reward_weights(defaults: Mapping[str, float], overrides, parts: Sequence[str]) -> dict[str, float]:
    """Return ``defaults`` with ``overrides`` (None, or a dict part -> finite number) applied; SimError if bad."""
    if overrides is not None and not isinstance(overrides, dict):
        raise SimError(f"reward_weights must be a dict of part -> weight, got {overrides!r}")
    weights = dict(defaults)
    for k, v in (overrides or {}).items():
        check_choice("reward_weights key", k, parts)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
            raise SimError(f"reward_weights[{k!r}] must be a finite number, got {v!r}")
        weights[k] = float(v)
    return weights
