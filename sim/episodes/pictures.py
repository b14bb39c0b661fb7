"""Pictures of an episode: the plant model over the ground truth, with the cuts chosen and made."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rosebot.pruning import Cut
from rosebot.sim.episodes.report import CutOutcome
from rosebot.sim.world.plant_skeleton import PlantSkeleton

__all__ = ["plant_picture"]

#: The two projections drawn (world axes): front (x, z) and side (y, z).
_VIEWS = (("front (x, z)", 0), ("side (y, z)", 1))


def _world(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=float) @ T[:3, :3].T + T[:3, 3]


def plant_picture(path: Path, before: PlantSkeleton, after: PlantSkeleton, T_world_plant: np.ndarray, model,
                  chosen: Sequence[Cut], truth: Sequence[Cut], outcomes: Sequence[CutOutcome]) -> Path:
    """Return ``path`` after drawing the plant before and after the episode (PNG; world frame, m).

    Top row, before: the ground truth (grey), the plant model the rules read (blue; none with the oracle),
    the cuts chosen on it (red x) and those the same rules choose on the ground truth (green o). Bottom row,
    after: what stands (grey), where the jaws closed (blue dot within tolerance, red cross otherwise).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 9), dpi=90)
    for col, (title, k) in enumerate(_VIEWS):
        ax = axes[0, col]
        for b in before.branches:
            w = _world(b.points, T_world_plant)
            ax.plot(w[:, k], w[:, 2], color="0.6", lw=1.0 + 120 * float(np.mean(b.radii)))
        if model is not None:
            for b in model.branches:
                p = np.asarray(b.points, dtype=float)
                ax.plot(p[:, k], p[:, 2], color="tab:blue", lw=1.0, alpha=0.8)
        for c in truth:
            ax.plot(c.point[k], c.point[2], "o", mfc="none", mec="tab:green", ms=9, mew=1.5)
        for i, c in enumerate(chosen, 1):
            ax.plot(c.point[k], c.point[2], "x", color="tab:red", ms=8, mew=2)
            ax.annotate(str(i), (c.point[k], c.point[2]), textcoords="offset points", xytext=(4, 4), fontsize=7,
                        color="tab:red")
        ax.set_title(f"before, {title}: truth grey, model blue, chosen x, truth's rules o", fontsize=8)
        ax = axes[1, col]
        for b in after.branches:
            w = _world(b.points, T_world_plant)
            ax.plot(w[:, k], w[:, 2], color="0.45", lw=1.0 + 120 * float(np.mean(b.radii)))
        for o in outcomes:
            if o.jaw_centre_m is None:
                continue
            ok = o.within_tolerance
            ax.plot(o.jaw_centre_m[k], o.jaw_centre_m[2], "o" if ok else "x", color="tab:blue" if ok else "tab:red",
                    ms=7, mew=2)
        ax.set_title(f"after, {title}: jaws closed within tolerance (dot) or not (x)", fontsize=8)
    for ax in axes.ravel():
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
