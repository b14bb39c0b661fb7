"""One ``numpy.random.SeedSequence`` tree per run: every random part of a run draws from its own child.

``run_seeds(seed)`` gives the generators of one run: the plant, the scene's randomisation (environment
layout, light), the base's stand-off, the order in which cuts are tried, and the planner's IK seeds.
Adding a draw to one part never changes another part's numbers, and every command that takes ``--seed``
grows the same bush from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["RUN_PARTS", "RunSeeds", "run_seeds"]

#: The children of a run's SeedSequence, in spawn order (the order is part of the format: never reorder).
RUN_PARTS = ("plant", "scene", "standoff", "cut_order", "planning", "vision", "close_look", "wind")


@dataclass(frozen=True)
class RunSeeds:
    """The seed of a run and its SeedSequence children by part (see ``RUN_PARTS``)."""

    seed: int
    children: dict

    def rng(self, part: str) -> np.random.Generator:
        """Return a fresh Generator of ``part`` (the same numbers every call)."""
        if part not in self.children:
            raise SimError(f"part={part!r} is not a part of a run; parts are {list(RUN_PARTS)}")
        return np.random.default_rng(self.children[part])

    def int_seed(self, part: str) -> int:
        """Return a 32-bit integer seed of ``part``, for APIs that take an integer."""
        return int(self.children[part].generate_state(1)[0])


def run_seeds(seed: int) -> RunSeeds:
    """Return the RunSeeds of ``seed`` (an integer >= 0)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimError(f"seed must be an integer >= 0, got {seed!r}")
    children = np.random.SeedSequence(int(seed)).spawn(len(RUN_PARTS))
    return RunSeeds(int(seed), dict(zip(RUN_PARTS, children, strict=True)))
