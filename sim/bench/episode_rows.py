"""Bench row of a whole pruning episode: ``episode.five_cuts``, the closed loop as ``rosebot episode`` runs it.

Each call runs a fresh episode (vision, the shipped rules, at most five cuts, with its video) on the next
seed, into a temporary folder: survey, fusion, rules, close looks, cuts, looks again, video.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
from collections.abc import Callable
from itertools import count
from pathlib import Path

__all__ = ["bench_cases"]


def bench_cases() -> list[tuple[str, Callable[[], object]]]:
    """Return the row ``episode.five_cuts``: one 5-cut episode with video per call (seeds 0, 1, 2, ...)."""
    from rosebot.sim.episodes.episode import EpisodeConfig, run_episode

    tmp = Path(tempfile.mkdtemp(prefix="rosebot-bench-episode-"))
    seeds = count()

    def five_cuts() -> object:
        seed = next(seeds)
        return run_episode(EpisodeConfig(seed=seed, max_cuts=5, video=True), tmp / f"seed_{seed}", log=lambda *a: None)

    weakref.finalize(five_cuts, shutil.rmtree, tmp, True)
    return [("episode.five_cuts", five_cuts)]
