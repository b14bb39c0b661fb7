"""Bench rows of whole pruning episodes: ``episode.five_cuts``, the closed loop as ``rosebot episode`` runs it,
and ``episode.oracle_five_cuts_rigid`` / ``_compliant``, the same oracle episode on rigid and compliant wood.

Each ``five_cuts`` call runs a fresh episode (vision, the shipped rules, at most five cuts, with its video) on
the next seed, into a temporary folder: survey, fusion, rules, close looks, cuts, looks again, video. Each
oracle call runs a fresh ground-truth episode of at most five cuts without video on the next seed (0, 1, 2, ...
in each row, so the two rows time the same bushes): the wall time compliant wood costs over rigid wood.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
from collections.abc import Callable
from itertools import count
from pathlib import Path

__all__ = ["bench_cases", "oracle_cases"]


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


def oracle_cases() -> list[tuple[str, Callable[[], object]]]:
    """Return the rows ``episode.oracle_five_cuts_rigid`` and ``_compliant``: one 5-cut oracle episode per call."""
    from rosebot.sim.episodes.episode import EpisodeConfig, run_episode

    rows = []
    for wood in ("rigid", "compliant"):
        seeds = count()

        def five_cuts(wood: str = wood, seeds=seeds) -> object:
            return run_episode(EpisodeConfig(seed=next(seeds), max_cuts=5, video=False, oracle_vision=True, wood=wood),
                               None, log=lambda *a: None)

        rows.append((f"episode.oracle_five_cuts_{wood}", five_cuts))
    return rows
