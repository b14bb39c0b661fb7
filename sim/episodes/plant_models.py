"""What the episode knows of the bush, and how that meets the ground truth and the planner.

The plant model is what the robot believes: the fused reconstruction of its views (world frame), or, with
``--oracle-vision``, the ground-truth skeleton itself. The planner avoids the model's branches (capsules in
the robot base frame); the ground truth judges the cuts: every chosen cut is matched to the ground-truth
branch nearest its point (the one it aims at), and the rules' decisions on the model are compared with the
same rules on the ground truth: a decision matches a ground-truth one when it severs the same ground-truth
branch within ``MATCH_ALONG_M`` along it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rosebot.control.collision import Capsule, branch_capsules
from rosebot.pruning import Cut
from rosebot.pruning.agreement import MATCH_ALONG_M, agreement
from rosebot.pruning.geometry import arc_length
from rosebot.sim.world.plant_skeleton import DETACHED, PlantSkeleton

__all__ = ["MATCH_ALONG_M", "Aim", "aim_at", "model_obstacles", "rule_agreement"]

#: The smallest radius (m) the planner gives a seen branch (a reconstruction can measure a width of zero).
MIN_OBSTACLE_RADIUS_M = 0.002


@dataclass(frozen=True)
class Aim:
    """The ground-truth branch a world point is nearest: id, arc length along it (m), distance (m); None if none."""

    branch_id: int | None
    s_m: float
    distance_m: float


def aim_at(skeleton: PlantSkeleton, T_world_plant: np.ndarray, point_world: np.ndarray) -> Aim:
    """Return the Aim of ``point_world`` (m): the attached ground-truth branch whose centreline passes nearest."""
    p = (np.linalg.inv(T_world_plant) @ np.append(np.asarray(point_world, dtype=float), 1.0))[:3]
    best = Aim(None, 0.0, float("inf"))
    for b in skeleton.branches:
        if b.parent == DETACHED:
            continue
        s, d = b.project(p)
        if d < best.distance_m:
            best = Aim(int(b.id), float(s), float(d))
    return best


def model_obstacles(plant, T_world_model: np.ndarray, T_world_base: np.ndarray, prefix: str = "model",
                    max_segments: int = 12, min_length_m: float = 0.0) -> list[Capsule]:
    """Return capsules (robot base frame, m) of a plant model's branches at least ``min_length_m`` long (arc length
    of the centreline), named ``{prefix}/branch{id}``."""
    T = np.linalg.inv(np.asarray(T_world_base, dtype=float)) @ np.asarray(T_world_model, dtype=float)
    out: list[Capsule] = []
    for b in plant.branches:
        pts = np.asarray(b.points, dtype=float)
        if len(pts) < 2 or arc_length(pts)[-1] < min_length_m:
            continue
        radii = np.nan_to_num(np.asarray(b.radii, dtype=float), nan=MIN_OBSTACLE_RADIUS_M)
        out.extend(branch_capsules(f"{prefix}/branch{int(b.id)}", pts, np.maximum(radii, MIN_OBSTACLE_RADIUS_M), T,
                                   max_segments))
    return out


def rule_agreement(chosen: Sequence[Cut], truth: Sequence[Cut], skeleton: PlantSkeleton,
                   T_world_plant: np.ndarray) -> dict:
    """Return precision, recall and F1 of the cuts ``chosen`` (world) against the ground-truth rules' ``truth`` (world).

    :func:`rosebot.pruning.agreement.agreement` on the ground-truth skeleton (plant frame): every cut placed on the
    branch nearest its point, matched one to one on the same branch within MATCH_ALONG_M.
    """
    T_pw = np.linalg.inv(np.asarray(T_world_plant, dtype=float))
    return agreement(chosen, [c.transformed(T_pw, "plant") for c in truth], skeleton, T_pw)
