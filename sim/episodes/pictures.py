"""Pictures of runs: the plant with the cuts tried (``plant.png``), and an evaluation's cut errors and outcomes.

Both draw a cut's outcome in one palette (:data:`OUTCOME_COLOURS`): made within tolerance, missed (attempted,
outside tolerance or another branch severed), lost from view, unreachable (no cut pose or no collision-free
path), not started (the sim-time budget would run out), failed (the jaws never closed, or the physics went
unstable). Axes are in metres (plant) or
millimetres (errors); the world frame has z up and the ground at z = 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rosebot.sim.episodes.report import CutOutcome
from rosebot.sim.world.plant_skeleton import PlantSkeleton

__all__ = ["OUTCOME_COLOURS", "OUTCOME_LABELS", "evaluation_picture", "outcome_class", "plant_picture"]

#: The outcome classes, in legend order, with their colours and legend labels.
OUTCOME_COLOURS = {"within": "tab:green", "missed": "tab:red", "lost_from_view": "tab:orange",
                   "given_up": "gold", "unreachable": "tab:purple", "budget": "tab:brown", "failed": "black"}
OUTCOME_LABELS = {"within": "made within tolerance", "missed": "missed (outside tolerance or other branch)",
                  "lost_from_view": "lost from view", "given_up": "given up (localised, but not surely enough)",
                  "unreachable": "unreachable (no cut pose or path)",
                  "budget": "not started (sim-time budget spent)", "failed": "failed (jaws or physics)"}
#: The two projections drawn (world axes): front (x, z) and side (y, z).
_VIEWS = (("front", "x"), ("side", "y"))


def outcome_class(within_tolerance: bool, attempted: bool, failure_kind: str | None) -> str:
    """Return the outcome class of a cut (a key of OUTCOME_COLOURS) from its report fields."""
    if within_tolerance:
        return "within"
    if failure_kind in ("lost_from_view", "given_up"):
        return failure_kind
    if failure_kind in ("ik", "planning"):
        return "unreachable"
    if failure_kind == "sim_budget":
        return "budget"
    if failure_kind in ("no_closing", "physics"):
        return "failed"
    return "missed" if attempted else "unreachable"


def _world(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=float) @ T[:3, :3].T + T[:3, 3]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plant_picture(path: Path, before: PlantSkeleton, after: PlantSkeleton, T_world_plant: np.ndarray, model,
                  outcomes: Sequence[CutOutcome], title: str = "") -> Path:
    """Return ``path`` after drawing the cuts tried on the plant, front and side (PNG; world frame, m).

    Behind: the ground truth before the episode (light grey, what was cut off stays light) and what stands
    after it (dark grey), line width by branch radius; the plant model the rules read (blue; none with the
    oracle). On top: every cut tried, numbered as in the report, at its target point in its outcome's
    colour; a thin line joins it to where the jaws closed, when they did.
    """
    from matplotlib.lines import Line2D

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 6.6), dpi=90)
    classes = [outcome_class(o.within_tolerance, o.attempted, o.failure_kind) for o in outcomes]
    for ax, (name, axis) in zip(axes, _VIEWS, strict=True):
        k = "xyz".index(axis)
        for b in before.branches:
            w = _world(b.points, T_world_plant)
            ax.plot(w[:, k], w[:, 2], color="0.82", lw=0.8 + 120 * float(np.mean(b.radii)), zorder=1,
                    solid_capstyle="round")
        for b in after.branches:
            w = _world(b.points, T_world_plant)
            ax.plot(w[:, k], w[:, 2], color="0.45", lw=0.8 + 120 * float(np.mean(b.radii)), zorder=2,
                    solid_capstyle="round")
        if model is not None:
            for b in model.branches:
                p = np.asarray(b.points, dtype=float)
                ax.plot(p[:, k], p[:, 2], color="tab:blue", lw=1.0, alpha=0.85, zorder=3)
        for i, (o, c) in enumerate(zip(outcomes, classes, strict=True), 1):
            colour = OUTCOME_COLOURS[c]
            p = o.cut.point
            if o.jaw_centre_m is not None:
                ax.plot([p[k], o.jaw_centre_m[k]], [p[2], o.jaw_centre_m[2]], color=colour, lw=0.8, zorder=4)
            ax.plot(p[k], p[2], "o", mfc=colour, mec="white", ms=9, mew=1.0, zorder=5)
            ax.annotate(str(i), (p[k], p[2]), textcoords="offset points", xytext=(6, 5), fontsize=9,
                        color=colour, weight="bold", zorder=6)
        ax.set_title(f"{name} ({axis}, z)", fontsize=10)
        ax.set_xlabel(f"{axis} (m, world)")
        ax.set_ylabel("z (m, world: height above the ground)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
    handles = [Line2D([], [], color="0.82", lw=3, label="ground truth before"),
               Line2D([], [], color="0.45", lw=3, label="ground truth standing after")]
    if model is not None:
        handles.append(Line2D([], [], color="tab:blue", lw=1.5, label="plant model (what the rules read)"))
    for c, label in OUTCOME_LABELS.items():
        n = classes.count(c)
        if n:
            handles.append(Line2D([], [], ls="", marker="o", mfc=OUTCOME_COLOURS[c], mec="white", ms=9,
                                  label=f"{label}: {n} cut{'s' if n != 1 else ''}"))
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=9, frameon=False)
    fig.suptitle(title or f"{len(outcomes)} cuts tried, numbered as in report.json", fontsize=11)
    fig.tight_layout(rect=(0, 0.09, 1, 0.96))
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def evaluation_picture(reports: list[dict], path: Path, jaw_opening_m: float) -> Path:
    """Return ``path`` after plotting an evaluation (PNG): each attempted cut's lateral error against its
    branch's tolerance (mm), the error over tolerance, and every chosen cut's outcome, in plant_picture's colours."""
    plt = _pyplot()
    cuts = [c for r in reports for c in r["cuts"] if c["attempted"] and c["lateral_error_m"] is not None]
    d = np.array([c["cut"]["diameter_m"] for c in cuts]) * 1e3
    lat = np.array([c["lateral_error_m"] for c in cuts]) * 1e3
    ok = np.array([c["within_tolerance"] for c in cuts], dtype=bool)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), dpi=90)
    ax = axes[0]
    ds = np.linspace(0, jaw_opening_m * 1e3, 50)
    ax.plot(ds, (jaw_opening_m * 1e3 - ds) / 2, "k-", lw=1, label="tolerance (opening - d) / 2")
    if len(cuts):
        ax.scatter(d[ok], lat[ok], s=14, c=OUTCOME_COLOURS["within"], label=f"within tolerance ({ok.sum()})")
        ax.scatter(d[~ok], lat[~ok], s=18, c=OUTCOME_COLOURS["missed"], marker="x", label=f"missed ({(~ok).sum()})")
    ax.set_xlabel("branch diameter (mm)")
    ax.set_ylabel("lateral error (mm, jaw centre to the branch's centreline)")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title(f"{len(cuts)} attempted cuts over {len(reports)} episodes", fontsize=9)
    ax = axes[1]
    if len(cuts):
        ratio = lat / np.maximum((jaw_opening_m * 1e3 - d) / 2, 1e-3)
        ax.hist(np.clip(ratio, 0, 3), bins=30, color=OUTCOME_COLOURS["within"])
    ax.axvline(1.0, color="k", lw=1, label="tolerance")
    ax.set_xlabel("lateral error / tolerance (clipped at 3)")
    ax.set_ylabel("attempted cuts")
    ax.legend(fontsize=8)
    ax = axes[2]
    every = [outcome_class(c["within_tolerance"], c["attempted"], c["failure_kind"]) for r in reports
             for c in r["cuts"]]
    counts = [every.count(c) for c in OUTCOME_LABELS]
    ax.barh(range(len(counts)), counts, color=[OUTCOME_COLOURS[c] for c in OUTCOME_LABELS])
    ax.set_yticks(range(len(counts)), [OUTCOME_LABELS[c] for c in OUTCOME_LABELS], fontsize=8)
    ax.invert_yaxis()
    for i, n in enumerate(counts):
        ax.annotate(str(n), (n, i), textcoords="offset points", xytext=(3, -3), fontsize=8)
    ax.set_xlabel("chosen cuts")
    ax.set_title(f"what became of the {len(every)} chosen cuts", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
