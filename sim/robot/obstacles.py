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

from rosebot.control.collision import Box, Capsule, HalfSpace, Obstacle, branch_capsules
from rosebot.sim.errors import SimError
from rosebot.sim.world.compliant_plant import WOOD_GEOM_PATTERN
from rosebot.sim.world.plant_skeleton import DETACHED, PlantSkeleton
from rosebot.sim.world.scene import ARM_PREFIX, Scene, branch_geom_name

__all__ = ["plant_obstacles", "scene_obstacles"]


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
                    plant_index: int = 0, max_segments: int = 12) -> list[Capsule]:
    """Return capsules (base frame, m) of every attached branch of ``skeleton`` placed at ``T_world_plant``."""
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    T = np.linalg.inv(np.asarray(T_world_base, dtype=float)) @ np.asarray(T_world_plant, dtype=float)
    out: list[Capsule] = []
    for b in skeleton.branches:
        if b.parent == DETACHED:
            continue
        out.extend(branch_capsules(branch_geom_name(plant_index, b.id), b.points, b.radii, T, max_segments))
    return out
