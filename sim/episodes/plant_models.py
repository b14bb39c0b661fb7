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
from rosebot.sim.robot.obstacles import push_keep_out
from rosebot.sim.world.plant_skeleton import DETACHED, PlantSkeleton
from rosebot.sim.world.wood import DEFAULT_AGE, PUSH_DIAMETER_M, WoodMaterial, break_strain, young_modulus

__all__ = ["MATCH_ALONG_M", "Aim", "aim_at", "model_obstacles", "rule_agreement"]

#: The smallest radius (m) the planner gives a seen branch (a reconstruction can measure a width of zero).
MIN_OBSTACLE_RADIUS_M = 0.002
#: The wood a plant model's pushable branches are taken to be: the stiffest a bush draws (Pa), so that the
#: planner's estimate of a push's force errs high.
NOMINAL_WOOD = WoodMaterial(e_young=1.5e9, e_old=4.6e9)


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
                    max_segments: int = 12, min_length_m: float = 0.0, push_for: int | None = None) -> list[Capsule]:
    """Return capsules (robot base frame, m) of a plant model's branches at least ``min_length_m`` long (arc length
    of the centreline), named ``{prefix}/branch{id}``.

    With ``push_for`` (the model branch being cut) a branch thinner than ``PUSH_DIAMETER_M`` at its base is
    pushable, but for the cane that one is on (``push_keep_out``); its compliance
    takes ``NOMINAL_WOOD`` (the stiffest bush wood: vision does not know the bush's), healthy.
    """
    T = np.linalg.inv(np.asarray(T_world_base, dtype=float)) @ np.asarray(T_world_model, dtype=float)
    keep = push_keep_out(plant, push_for) if push_for is not None else frozenset()
    out: list[Capsule] = []
    for b in plant.branches:
        pts = np.asarray(b.points, dtype=float)
        if len(pts) < 2 or arc_length(pts)[-1] < min_length_m:
            continue
        radii = np.maximum(np.nan_to_num(np.asarray(b.radii, dtype=float), nan=MIN_OBSTACLE_RADIUS_M),
                           MIN_OBSTACLE_RADIUS_M)
        push = {}
        if push_for is not None and int(b.id) not in keep and 2 * float(radii[0]) < PUSH_DIAMETER_M:
            e = float(young_modulus(NOMINAL_WOOD, [DEFAULT_AGE])[0])
            push = {"young_pa": e, "break_strain": float(break_strain(e))}
        out.extend(branch_capsules(f"{prefix}/branch{int(b.id)}", pts, radii, T, max_segments, **push))
    return out


def rule_agreement(chosen: Sequence[Cut], truth: Sequence[Cut], skeleton: PlantSkeleton,
                   T_world_plant: np.ndarray) -> dict:
    """Return precision, recall and F1 of the cuts ``chosen`` (world) against the ground-truth rules' ``truth`` (world).

    :func:`rosebot.pruning.agreement.agreement` on the ground-truth skeleton (plant frame): every cut placed on the
    branch nearest its point, matched one to one on the same branch within MATCH_ALONG_M.
    """
    T_pw = np.linalg.inv(np.asarray(T_world_plant, dtype=float))
    return agreement(chosen, [c.transformed(T_pw, "plant") for c in truth], skeleton, T_pw)
