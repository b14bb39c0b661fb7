"""The video's still after each round of the rules: the plant model (blue) over the ground truth (grey).

Two projections in metres, world frame: as the robot sees the bush (across its line of sight, and height)
and from above (world x, y). The plant model is a world-frame reconstruction (``branches`` with ``points``);
the ground truth a PlantSkeleton in the plant frame, placed by ``T_world_plant``; pieces cut off are left out.
"""

from __future__ import annotations

import numpy as np

from rosebot.sim.world.plant_skeleton import DETACHED

__all__ = ["MODEL_COLOUR", "NEXT_CUT_COLOUR", "TRUTH_COLOUR", "model_still"]

#: Line colours of the still (matplotlib RGB, 0-1).
MODEL_COLOUR = (0.12, 0.35, 0.85)
TRUTH_COLOUR = (0.62, 0.62, 0.62)
NEXT_CUT_COLOUR = (0.85, 0.1, 0.1)


def _truth_world(truth, T_world_plant: np.ndarray) -> list[np.ndarray]:
    T = np.asarray(T_world_plant, dtype=float)
    return [np.asarray(b.points, dtype=float) @ T[:3, :3].T + T[:3, 3] for b in truth.branches
            if b.parent != DETACHED and len(b.points) >= 2]


def model_still(width: int, height: int, model, truth, T_world_plant: np.ndarray, round_index: int,
                view_dir_xy=(1.0, 0.0), note: str = "", next_cut=None, next_words: str = "") -> np.ndarray:
    """Return the still (RGB uint8, ``height`` x ``width`` px) of round ``round_index``'s plant model over the truth.

    ``model`` is a world-frame reconstruction, or None when the ground truth is the plant model (the oracle);
    ``view_dir_xy`` is the robot's horizontal line of sight (world, towards the bush) of the left projection;
    ``next_cut`` (world point, m) is marked as the cut tried next, described by ``next_words``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    d = np.asarray(view_dir_xy, dtype=float)[:2]
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-9 else np.array([1.0, 0.0])
    right = np.array([d[1], -d[0]])  # the robot's right, looking along d
    centre = np.asarray(T_world_plant, dtype=float)[:2, 3]
    truth_lines = _truth_world(truth, T_world_plant)
    model_lines = ([np.asarray(b.points, dtype=float) for b in model.branches if len(b.points) >= 2]
                   if model is not None else truth_lines)
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.25, 1.0]})
    views = (("as the robot sees it", lambda p: ((p[:, :2] - centre) @ right, p[:, 2]),
              "across the robot's line of sight (m)", "height (m)"),
             ("from above", lambda p: (p[:, 0], p[:, 1]), "world x (m)", "world y (m)"))
    for ax, (title, proj, xlabel, ylabel) in zip(axes, views, strict=True):
        for k, pts in enumerate(truth_lines):
            ax.plot(*proj(pts), color=TRUTH_COLOUR, lw=3.0, solid_capstyle="round",
                    label="ground truth" if k == 0 else None)
        for k, pts in enumerate(model_lines):
            ax.plot(*proj(pts), color=MODEL_COLOUR, lw=1.3, label="plant model" if k == 0 else None)
        if next_cut is not None:
            u, v = proj(np.asarray(next_cut, dtype=float).reshape(1, 3))
            ax.plot(u, v, "o", ms=14, mfc="none", mec=NEXT_CUT_COLOUR, mew=2.5,
                    label="next cut" + (f": {next_words}" if next_words else ""))
        ax.set_title(title, fontsize=11)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=9)
    n_model = len(model.branches) if model is not None else len(truth_lines)
    sub = (f"{n_model} model branches, {len(truth_lines)} ground-truth branches standing"
           + (f"; {note}" if note else ""))
    fig.suptitle(f"round {int(round_index)}: plant model (blue) over the ground truth (grey)\n{sub}", fontsize=13)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    if img.shape[:2] != (height, width):  # Agg rounds the figure size: pad or crop to the frame
        out = np.full((height, width, 3), 255, np.uint8)
        h, w = min(height, img.shape[0]), min(width, img.shape[1])
        out[:h, :w] = img[:h, :w]
        img = out
    return img
