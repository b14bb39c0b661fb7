"""What the planner must avoid, taken from a Scene: its colliding static geoms and a plant's branches.

Everything is returned in the robot base frame (m), as ``rosebot.control.collision`` obstacles. Static
scenery counts when MuJoCo would collide with it (``contype`` or ``conaffinity`` set: the ground, the
mower hull, wheels and arm mount); visual-only scenery and the plants' mesh geoms do not. Branches come
from the plant's ground-truth skeleton as capsules named like their geoms, ``plant{i}/branch{id}``.

With compliant wood the caller passes the skeleton where the wood is now (``PlantCutter.skeletons``), so the
planner avoids the wood where it stands; the wood's own capsules (``plant{i}/wood/...``, the welded thick
ones are static) are left out of :func:`scene_obstacles`: the skeleton's capsules stand for them, named as
the planner and the collision checks know the branches.
"""

from __future__ import annotations

import mujoco
import numpy as np

from rosebot.control.collision import Box, Capsule, HalfSpace, Obstacle, PushLimits, branch_capsules
from rosebot.pruning.geometry import arc_length
from rosebot.sim.errors import SimError
from rosebot.sim.world.compliant_plant import WOOD_GEOM_PATTERN
from rosebot.sim.world.plant_skeleton import DETACHED, PlantSkeleton
from rosebot.sim.world.scene import ARM_PREFIX, Scene, branch_geom_name
from rosebot.sim.world.wood import (
    PLANNED_MAX_DEFLECTION_M,
    PLANNED_PUSH_FORCE_N,
    PLANNED_STRAIN_FRACTION,
    PUSH_DIAMETER_M,
    WoodMaterial,
    branch_moduli,
    break_strain,
)

__all__ = ["PUSH_LIMITS", "PUSH_SAMPLE_S", "TRUTH_CUT_MARGIN_M", "plant_obstacles", "push_keep_out", "scene_obstacles"]

#: How hard a plan may push thin compliant wood aside (force in all, share of breaking strain).
PUSH_LIMITS = PushLimits(PLANNED_PUSH_FORCE_N, PLANNED_STRAIN_FRACTION, PLANNED_MAX_DEFLECTION_M)
#: A plan's expected push (``CollisionWorld.push_path``) is estimated on the plan sampled this often (s).
PUSH_SAMPLE_S = 0.02
#: The clearance (m) a plan on the ground truth keeps at the cut pose and on the lines into and out of it
#: (``PlanOptions.cut_margin_m``): what the truth's capsules leave uncovered, and the arm's tracking. Measured
#: with ``branch_capsules(..., max_segments=12)`` on the bushes of seeds 0-5: at most 1.9 mm of a branch's
#: surface lies outside its capsules (99th percentile 1.55 mm); the arm tracks its plan within 0.1 mm. Transits
#: keep the episode's ``collision_margin_m``, and a plan on a plant model (vision) keeps it everywhere.
TRUTH_CUT_MARGIN_M = 0.002


def _geom_pose(model: mujoco.MjModel, data: mujoco.MjData, i: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.geom_xmat[i].reshape(3, 3)
    T[:3, 3] = data.geom_xpos[i]
    return T


def scene_obstacles(scene: Scene) -> list[Obstacle]:
    """Return the scene's colliding static geoms (planes, boxes, cylinders, capsules, spheres) in the base frame."""
    m, d = scene.model, scene.data
    mujoco.mj_kinematics(m, d)
    T_bw = np.linalg.inv(scene.T_world_base)
    out: list[Obstacle] = []
    G = mujoco.mjtGeom
    for i in range(m.ngeom):
        name = m.geom(i).name or f"geom{i}"
        if name.startswith(ARM_PREFIX) or m.body_weldid[m.geom_bodyid[i]] != 0 or WOOD_GEOM_PATTERN.match(name):
            continue
        if m.geom_contype[i] == 0 and m.geom_conaffinity[i] == 0:
            continue
        T = T_bw @ _geom_pose(m, d, i)
        R, p, size = T[:3, :3], T[:3, 3], m.geom_size[i]
        kind = int(m.geom_type[i])
        if kind == int(G.mjGEOM_PLANE):
            n = R[:, 2]
            out.append(HalfSpace(name, n, float(n @ p)))
        elif kind == int(G.mjGEOM_BOX):
            out.append(Box(name, p, size.copy(), R))
        elif kind in (int(G.mjGEOM_CYLINDER), int(G.mjGEOM_CAPSULE)):
            # A cylinder is held by the capsule of the same radius and axis (a little larger at the ends).
            half = R[:, 2] * size[1]
            out.append(Capsule(name, p - half, p + half, float(size[0])))
        elif kind == int(G.mjGEOM_SPHERE):
            out.append(Capsule(name, p, p, float(size[0])))
        else:
            raise SimError(f"static geom {name!r} has type {G(kind).name}, which the planner cannot "
                               "model; give it contype=conaffinity=0 or use a primitive")
    return out


def plant_obstacles(skeleton: PlantSkeleton, T_world_plant: np.ndarray, T_world_base: np.ndarray,
                    plant_index: int = 0, max_segments: int = 12, wood: WoodMaterial | None = None,
                    keep: frozenset[int] | set[int] = frozenset(),
                    push_diameter_m: float = PUSH_DIAMETER_M) -> list[Capsule]:
    """Return capsules (base frame, m) of every attached branch of ``skeleton`` placed at ``T_world_plant``.

    With ``wood`` (the bush's material) every branch thinner than ``push_diameter_m`` at its base, and not in
    ``keep`` (branch ids that must not move, see :func:`push_keep_out`), is pushable: its capsules carry the
    cantilever compliance of its E (at its base sample) and breaking strain. Without, all wood is rigid.
    """
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    if wood is not None and not isinstance(wood, WoodMaterial):
        raise SimError(f"wood must be a WoodMaterial or None, got {type(wood).__name__}")
    T = np.linalg.inv(np.asarray(T_world_base, dtype=float)) @ np.asarray(T_world_plant, dtype=float)
    out: list[Capsule] = []
    for b in skeleton.branches:
        if b.parent == DETACHED:
            continue
        push = {}
        if wood is not None and b.id not in keep and 2 * float(b.radii[0]) < push_diameter_m:
            e = float(branch_moduli(wood, b)[0][0])
            push = {"young_pa": e, "break_strain": float(break_strain(e, b.state))}
        out.extend(branch_capsules(branch_geom_name(plant_index, b.id), b.points, b.radii, T, max_segments, **push))
    return out


def _attach_s(branch, parent) -> float:
    """Return where (arc length on ``parent``, m) ``branch`` grows from: its ``attach_s``, else the nearest sample."""
    s = getattr(branch, "attach_s", None)
    if s is not None and np.isfinite(float(s)):
        return float(s)
    pts = np.asarray(parent.points, dtype=float)
    k = int(np.argmin(np.linalg.norm(pts - np.asarray(branch.points, dtype=float)[0], axis=1)))
    return float(arc_length(pts)[k])


def _first_soft_s(branch, rigid_diameter_m: float) -> float:
    """Return the arc length (m) of ``branch``'s first sample thinner than ``rigid_diameter_m`` (or of unknown
    radius), inf when it is all that thick: the wood below bends no more than the rigid wood the scene welds."""
    pts = np.asarray(branch.points, dtype=float)
    r = np.asarray(branch.radii, dtype=float)
    soft = ~(2.0 * np.nan_to_num(r, nan=0.0) >= rigid_diameter_m)
    return float(arc_length(pts)[int(np.argmax(soft))]) if soft.any() else float("inf")


def push_keep_out(skeleton, branch_id: int, rigid_diameter_m: float = PUSH_DIAMETER_M) -> frozenset[int]:
    """Return the ids of the branches a push must not move when cutting ``branch_id``: those whose push moves it.

    A push on a branch bends the wood it hangs from, down to the crown, and moves everything growing above the
    bent joints. So the target moves when the branch pushed is the target or grows on it, is on its path to the
    crown, or grows from that path above the path's lowest wood thinner than ``rigid_diameter_m`` (where the
    scene starts giving its wood joints; wood of unknown radius counts as thin). Twigs growing from rigid wood
    below that point bend only themselves. (Measured with a rule that kept out only the target's ancestors
    and descendants: a 0.06 N push on a twig of the same cane moved a cut point 10 mm.) ``skeleton`` is a
    PlantSkeleton or a plant model whose ``branches`` have ``id``, ``parent``, ``points`` and ``radii`` (and
    ``attach_s`` where known); a branch whose parent is unknown counts as a cane.
    """
    ids = {int(b.id): b for b in skeleton.branches}
    if int(branch_id) not in ids:
        raise SimError(f"branch_id={branch_id} is not a branch of the plant")
    path, seen = [int(branch_id)], {int(branch_id)}
    while True:
        parent = ids[path[-1]].parent
        if parent is None or int(parent) not in ids or int(parent) in seen:
            break
        path.append(int(parent))
        seen.add(int(parent))
    path.reverse()  # crown first: path[0] is the cane, path[-1] the target
    children: dict[int, list[int]] = {}
    for b in skeleton.branches:
        if b.parent is not None and int(b.parent) in ids and int(b.parent) != int(b.id):
            children.setdefault(int(b.parent), []).append(int(b.id))
    # The lowest bending joint the target hangs from: on path[i], at its first thin wood below path[i + 1]. A
    # push on anything growing from path[i] above that point (path[i + 1] among them) bends it; with no such
    # joint (the path rigid down to the crown) only the target and what grows on it move with the target.
    keep, roots = set(), {path[-1]}
    for i, bid in enumerate(path[:-1]):
        soft_s = _first_soft_s(ids[bid], rigid_diameter_m)
        if soft_s < _attach_s(ids[path[i + 1]], ids[bid]):
            keep = {bid}
            roots = {c for c in children.get(bid, []) if _attach_s(ids[c], ids[bid]) >= soft_s}
            break
    stack = list(roots)
    keep |= roots
    while stack:
        for c in children.get(stack.pop(), []):
            if c not in keep:
                keep.add(c)
                stack.append(c)
    return frozenset(keep)
