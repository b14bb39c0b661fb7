"""The world of one ``rosebot/RoseServo-v0`` episode: the bush with wood the arm can touch, the target, the start.

* :func:`servo_scene` grows the seeded bush (the episode's own functions: ``generate_plant`` with the season,
  ``plant_geometry``, ``seeded_standoff``, ``build_scene``) and gives its wood **physical contact**: every
  centreline segment of every branch becomes a static capsule of the branch's radius there (body
  ``plant0/wood``, geoms ``plant0/wood/<id>.<k>``, collision group 3, invisible) that the arm and the cutter
  collide with. The moving blade is excluded from them (it cuts through wood; the fixed jaw and everything else
  push on it). The wood is rigid: branches do not bend. ``neighbours=False`` leaves the garden's neighbouring
  bushes out of the scene (an option for speed; the scenery is kept).
* :func:`choose_start` picks the target, a cut the shipped rules want on the ground truth that the cutter can
  reach straight in along an approach clear of the wood, and the arm's start: the cut pose moved
  ``start_distance_m`` back along the approach, turned and shifted by seeded noise, from which the target is in
  the left camera's view and from which the straight servo path (keeping the start's approach, through a pre-cut
  point ``PRE_CUT_M`` out) keeps its clearances: 5 mm from the wood (the target branch near the cut excepted),
  1 cm from the mower and the ground.
* :class:`WristView` renders the wrist pair small and fast: no shadows, an off-screen buffer of the image's size,
  and static geoms wholly outside a camera's view frustum left out of its pass (the image is the same: they cover
  no pixel).

World frame, metres, radians, as the rest of ``rosebot.sim``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from rosebot.control.approach import rank_approaches
from rosebot.control.frames import LEFT_CAMERA_SITE
from rosebot.control.ik import CutTarget, IKOptions, Unreachable, cut_ik_solutions, solve_pose_ik
from rosebot.control.robot import Robot
from rosebot.pruning import Cut, Tool, default_rule_set, run_rule_set
from rosebot.sim.episodes.standoff import Standoff, seeded_standoff
from rosebot.sim.errors import SimError
from rosebot.sim.robot.obstacles import plant_obstacles
from rosebot.sim.seeds import RunSeeds
from rosebot.sim.world.plant_skeleton import DETACHED, PlantSkeleton, plant_pose
from rosebot.sim.world.scene import ARM_PREFIX, HOME_Q, Scene, branch_geom_name

__all__ = ["PRE_CUT_M", "WOOD_BODY", "ServoStart", "WristView", "choose_start", "robot_contacts", "robot_geoms",
           "servo_scene", "wood_geoms"]

#: The static body holding the wood's contact capsules.
WOOD_BODY = "plant0/wood"
#: The body of the moving blade (excluded from contact with the wood: it cuts).
BLADE_BODY = ARM_PREFIX + "moving_jaw"
#: Approach directions tried per cut, at least this far apart (rad); cuts tried per bush.
MAX_APPROACHES = 6
APPROACH_SEPARATION_RAD = np.deg2rad(20.0)
MAX_CUTS_TRIED = 16
#: Approach corridors are judged against the wood within this of the cut point (m): the corridor reaches 0.2 m.
CORRIDOR_REACH_M = 0.3
#: Approaches whose corridor passes nearer the wood than this (m) are not tried (measured: every approach that gave
#: a clear servo path over seeds 0-11 had >= 8 mm).
MIN_CORRIDOR_CLEARANCE_M = 0.006
#: IK of the cut pose: seeds per approach.
REACH_IK = IKOptions(n_seeds=4)
#: The servo path is checked for contact every this many metres (and radians of turn).
LINE_STEP_M = 0.01
LINE_STEP_RAD = np.deg2rad(3.0)
#: The pre-cut point on the servo path: this far before the cut along the approach (m).
PRE_CUT_M = 0.05
#: The path keeps this clearance (m) from the scenery that collides (the mower, the ground), and this from the wood
#: but the target branch's within TARGET_FREE_M of the cut point (which passes between the jaws).
SCENERY_CLEARANCE_M = 0.01
WOOD_CLEARANCE_M = 0.005
TARGET_FREE_M = 0.03
#: The start pose's noise: lateral shift (m, uniform in a disc of this radius) and turn (rad, uniform angle
#: about a uniform axis, at most this).
START_SHIFT_M = 0.02
START_TURN_RAD = np.deg2rad(8.0)
#: The target must project this far (px at 720x480) inside the image at the start.
VIEW_MARGIN_PX = 40.0


def servo_scene(seeds: RunSeeds, env: str, season: str | float | None, neighbours: bool = True,
                coarse: bool = False):
    """Return (skeleton, geometry, standoff, scene) of a servo episode: the seeded bush with contact wood (world).

    ``seeds`` are the episode's (``run_seeds``); ``season`` a ``plant_generator.SEASONS`` name, a foliage fraction
    or None (the generator draws it); ``env`` the garden; ``coarse`` draws the bush at the level of detail of a
    background bush (``plant_geometry(coarse=True)``: 4-sided tubes, no buds, plainer leaflets; about half the
    triangles). The skeleton and the contact wood are the same either way.
    """
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_mesh import plant_geometry
    from rosebot.sim.world.scene import build_scene

    skeleton = generate_plant(seeds.rng("plant"), season=season)
    geometry = plant_geometry(skeleton, coarse=bool(coarse))
    standoff: Standoff = seeded_standoff(seeds.rng("standoff"), (float(geometry.position[0]),
                                                                  float(geometry.position[1])))
    scene = build_scene([geometry], env=env, seed=seeds.rng("scene"), base_pose=(standoff.x, standoff.y, standoff.yaw))
    spec = scene.spec
    if not neighbours:
        for g in list(spec.geoms):
            if g.name.startswith("env/neighbour"):
                mesh = spec.mesh(g.meshname) if g.meshname else None
                spec.delete(g)
                if mesh is not None:
                    spec.delete(mesh)
        scene.neighbours = []
    _add_wood(spec, skeleton, plant_pose(geometry.position, geometry.yaw))
    scene.recompile()
    scene.set_arm(HOME_Q)
    return skeleton, geometry, standoff, scene


def _add_wood(spec: mujoco.MjSpec, skeleton: PlantSkeleton, T_wp: np.ndarray) -> None:
    """Return None; add the static contact capsules of every attached branch (world frame) and the blade's exclusion."""
    body = spec.worldbody.add_body()
    body.name = WOOD_BODY
    for b in skeleton.branches:
        if b.parent == DETACHED:
            continue
        P = np.asarray(b.points, dtype=float) @ T_wp[:3, :3].T + T_wp[:3, 3]
        r = np.asarray(b.radii, dtype=float)
        for k in range(len(P) - 1):
            if np.linalg.norm(P[k + 1] - P[k]) < 1e-6:
                continue
            g = body.add_geom()
            g.name = f"{WOOD_BODY}/{b.id}.{k}"
            g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            g.fromto = [*P[k].tolist(), *P[k + 1].tolist()]
            g.size = [float(0.5 * (r[k] + r[k + 1])), 0.0, 0.0]
            g.contype, g.conaffinity = 0, 1  # touched by the arm's geoms (contype 1); never by scenery or pieces
            g.group = 3
            g.rgba = [0.0, 0.0, 0.0, 0.0]
    ex = spec.add_exclude()
    ex.bodyname1, ex.bodyname2 = BLADE_BODY, WOOD_BODY


def wood_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Return a bool mask over the model's geoms: True for the wood's contact capsules."""
    bid = model.body(WOOD_BODY).id
    return np.asarray(model.geom_bodyid) == bid


def robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Return a bool mask over the model's geoms: True for the arm's and cutter's colliding geoms."""
    names = np.array([model.body(int(b)).name.startswith(ARM_PREFIX) for b in model.geom_bodyid])
    return names & ((np.asarray(model.geom_contype) | np.asarray(model.geom_conaffinity)) > 0)


def robot_contacts(scene: Scene, q: np.ndarray, robot_mask: np.ndarray) -> int:
    """Return how many contacts the arm's geoms have with anything at joint angles ``q`` (rad), jaw open."""
    m, d = scene.model, scene.data
    d.qpos[scene.arm_qpos_adr] = q
    d.qpos[scene.jaw_qpos_adr] = 0.0
    mujoco.mj_fwdPosition(m, d)
    if d.ncon == 0:
        return 0
    g1, g2 = d.contact.geom1[:d.ncon], d.contact.geom2[:d.ncon]
    return int(np.count_nonzero(robot_mask[g1] | robot_mask[g2]))


@dataclass(frozen=True)
class ServoStart:
    """An episode's target and start: the cut (world), its approach (world, unit), the cut and start poses (rad)."""

    cut: Cut
    approach: np.ndarray
    q_cut: np.ndarray
    q_start: np.ndarray
    start_distance_m: float
    #: The start pose of the cut_point frame (world, 4x4) and the cut pose (world, 4x4).
    T_start: np.ndarray
    T_cut: np.ndarray


def _rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    """Return a 3x3 rotation by a uniform angle in [0, max_angle] (rad) about a uniform axis."""
    import pinocchio as pin

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return pin.exp3(axis * rng.uniform(0.0, max_angle))


def _in_view(robot: Robot, q: np.ndarray, T_wb: np.ndarray, point_w: np.ndarray, camera) -> bool:
    """Return True when ``point_w`` (world, m) projects inside the left image (with VIEW_MARGIN_PX) at ``q``."""
    T_wc = T_wb @ robot.fk(q, LEFT_CAMERA_SITE)
    pc = T_wc[:3, :3].T @ (point_w - T_wc[:3, 3])
    if pc[2] < 0.1:
        return False
    u, v = camera.project(pc[None])[0]
    return bool(VIEW_MARGIN_PX <= u <= camera.width - 1 - VIEW_MARGIN_PX
                and VIEW_MARGIN_PX <= v <= camera.height - 1 - VIEW_MARGIN_PX)


def _pose_ik(robot: Robot, T_base: np.ndarray, q_seed: np.ndarray) -> np.ndarray | None:
    """Return joint angles (rad) putting cut_point at ``T_base`` (base frame) from ``q_seed``, or None."""
    sol = solve_pose_ik(robot, T_base, q_seed)
    if isinstance(sol, Unreachable) or not robot.within_limits(sol.q):
        return None
    return robot.nearest_equivalent(sol.q, q_seed)


def choose_start(scene: Scene, robot: Robot, skeleton: PlantSkeleton, T_wp: np.ndarray, tool: Tool,
                 rng: np.random.Generator, start_distance_m: tuple[float, float], camera) -> ServoStart | None:
    """Return the ServoStart of a reachable cut the default rules want on ``skeleton`` (drawn with ``rng``), or None.

    A cut qualifies when, along one of its clearest approaches, the cut pose has an IK solution, the noisy start
    pose (``start_distance_m`` drawn uniformly) sees the target (``camera``: the wrist's CameraModel), and the
    straight servo path from there (keeping its approach) to the pre-cut point and in to the cut, checked every
    LINE_STEP_M, keeps SCENERY_CLEARANCE_M from the mower and the ground and WOOD_CLEARANCE_M from the wood (but
    the target branch within TARGET_FREE_M of the cut point). ``scene``'s arm is left at HOME_Q.
    """
    T_wb = scene.T_world_base
    T_bw = np.linalg.inv(T_wb)
    R_bw, t_bw = T_bw[:3, :3], T_bw[:3, 3]
    mask = robot_geoms(scene.model)
    cuts = [c.transformed(T_wp, "world") for c in run_rule_set(default_rule_set(), skeleton, tool).cuts]
    cuts = [c for c in cuts if c.diameter_m <= tool.max_diameter_m]
    order = rng.permutation(len(cuts))[:MAX_CUTS_TRIED]
    capsules = plant_obstacles(skeleton, T_wp, T_wb, 0)
    shoulder = robot.fk(HOME_Q, "shoulder_link")[:3, 3]
    m = scene.model
    wood = wood_geoms(m)
    wood_ids = np.flatnonzero(wood)
    wood_branch = np.array([int(m.geom(int(g)).name.rsplit("/", 1)[1].split(".")[0]) for g in wood_ids])
    wood_centre = np.asarray(m.geom_pos)[wood_ids]  # the wood body sits at the world origin
    scenery = np.flatnonzero(~mask & ~wood & ((np.asarray(m.geom_contype) | np.asarray(m.geom_conaffinity)) > 0))
    margins = np.asarray(m.geom_margin).copy()
    m.geom_margin[scenery] = SCENERY_CLEARANCE_M  # contacts within the clearance count
    try:
        for i in order:
            cut = cuts[int(i)]
            free = (wood_branch == cut.branch_id) & (np.linalg.norm(wood_centre - cut.point, axis=1) < TARGET_FREE_M)
            m.geom_margin[wood_ids] = np.where(free, 0.0, WOOD_CLEARANCE_M)
            p_b, t_b = R_bw @ cut.point + t_bw, R_bw @ cut.normal
            near = [c for c in capsules if np.linalg.norm(0.5 * (c.p0 + c.p1) - p_b)
                    < CORRIDOR_REACH_M + 0.5 * np.linalg.norm(c.p1 - c.p0)]
            ranked = rank_approaches(p_b, t_b, near, shoulder, ignore=[branch_geom_name(0, cut.branch_id)],
                                     preferred=[R_bw @ cut.approach] if cut.approach is not None else [],
                                     n_around=12, step_m=0.008)
            tried: list[np.ndarray] = []
            for a_b, clearance in ranked:
                if clearance < MIN_CORRIDOR_CLEARANCE_M:
                    break  # ranked clearest first: the rest are tighter
                if any(np.dot(a_b, e) > np.cos(APPROACH_SEPARATION_RAD) for e in tried):
                    continue
                tried.append(a_b)
                found = _start_along(scene, robot, cut, CutTarget(p_b, t_b, a_b, cut.diameter_m, cut.branch_id),
                                     rng, start_distance_m, camera, mask, T_wb)
                if found is not None:
                    return found
                if len(tried) >= MAX_APPROACHES:
                    break
        return None
    finally:
        m.geom_margin[:] = margins
        scene.set_arm(HOME_Q)


def _path(robot: Robot, scene: Scene, q: np.ndarray, T_from: np.ndarray, T_to: np.ndarray,
          mask: np.ndarray) -> np.ndarray | None:
    """Return the joint angles (rad) at ``T_to`` after following the straight path from ``T_from`` (base frame,
    cut_point poses; ``q`` there) in steps of LINE_STEP_M / LINE_STEP_RAD without contact, or None."""
    import pinocchio as pin

    dR = pin.log3(T_from[:3, :3].T @ T_to[:3, :3])
    dp = T_to[:3, 3] - T_from[:3, 3]
    n = max(1, int(np.ceil(max(np.linalg.norm(dp) / LINE_STEP_M, np.linalg.norm(dR) / LINE_STEP_RAD))))
    for k in range(1, n + 1):
        T = np.eye(4)
        T[:3, :3] = T_from[:3, :3] @ pin.exp3(dR * k / n)
        T[:3, 3] = T_from[:3, 3] + dp * k / n
        q = _pose_ik(robot, T, q)
        if q is None or robot_contacts(scene, q, mask):
            return None
    return q


def _servo_cut_pose(T_start: np.ndarray, point: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Return the cut pose (base frame) a servo from ``T_start`` reaches: its approach kept (made square to the
    ``tangent``), the hinge axis turned onto the tangent (the sign nearer the start's), the jaw centre on ``point``."""
    t = tangent / np.linalg.norm(tangent)
    y = t if np.dot(t, T_start[:3, 1]) >= 0 else -t
    z = T_start[:3, 2] - np.dot(T_start[:3, 2], y) * y
    z /= np.linalg.norm(z)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    T[:3, 3] = point
    return T


def _start_along(scene: Scene, robot: Robot, cut: Cut, target: CutTarget, rng: np.random.Generator,
                 start_distance_m: tuple[float, float], camera, mask: np.ndarray,
                 T_wb: np.ndarray) -> ServoStart | None:
    """Return the ServoStart of ``cut`` along ``target``'s approach (base frame), or None where it fails.

    The start is a cut pose solution moved back and perturbed; the servo path from it keeps its approach
    (:func:`_servo_cut_pose`): start to the pre-cut pose (PRE_CUT_M before the cut on that approach), then in to
    the cut, straight in position and turn, with the clearances the caller set as geom margins.
    """
    sols = cut_ik_solutions(robot, target, HOME_Q, rng, REACH_IK)
    if isinstance(sols, Unreachable):
        return None
    for sol in sols:
        q_cut = sol.q
        T_cut = robot.fk(q_cut)
        a = T_cut[:3, 2]  # the approach of the solved pose: the IK may roll it about the tangent
        d = float(rng.uniform(*start_distance_m))
        shift = rng.normal(size=3)
        shift -= np.dot(shift, a) * a
        shift *= START_SHIFT_M * np.sqrt(rng.uniform()) / max(float(np.linalg.norm(shift)), 1e-12)
        T_start = T_cut.copy()
        T_start[:3, :3] = T_cut[:3, :3] @ _rotation(rng, START_TURN_RAD)
        T_start[:3, 3] = T_cut[:3, 3] - d * a + shift
        q_start = _pose_ik(robot, T_start, q_cut)
        if q_start is None or robot_contacts(scene, q_start, mask):
            continue
        if not _in_view(robot, q_start, T_wb, cut.point, camera):
            continue
        T_start = robot.fk(q_start)
        T_end = _servo_cut_pose(T_start, target.point, target.tangent)
        T_pre = T_end.copy()
        T_pre[:3, 3] -= PRE_CUT_M * T_end[:3, 2]
        q_pre = _path(robot, scene, q_start, T_start, T_pre, mask)
        q_end = None if q_pre is None else _path(robot, scene, q_pre, T_pre, T_end, mask)
        if q_end is None:
            continue
        return ServoStart(cut=cut, approach=T_wb[:3, :3] @ T_end[:3, 2], q_cut=q_end, q_start=q_start,
                          start_distance_m=d, T_start=T_wb @ T_start, T_cut=T_wb @ T_end)
    return None


class WristView:
    """The wrist pair at a small size, without shadows, leaving out static geoms outside each camera's frustum."""

    def __init__(self, scene: Scene, width: int, height: int, depth: bool = False) -> None:
        from rosebot.sim.render.renderer import Renderer

        self.scene = scene
        self.depth = bool(depth)
        m = scene.model
        # An off-screen buffer of the image's own size (the scene's is 1280x720): the same pixels, less to clear.
        size = (int(m.vis.global_.offwidth), int(m.vis.global_.offheight))
        m.vis.global_.offwidth, m.vis.global_.offheight = int(width), int(height)
        try:
            self.renderer = Renderer(scene, width=width, height=height, shadows=False)
        finally:
            m.vis.global_.offwidth, m.vis.global_.offheight = size
        self.version = scene.version
        cam = self.renderer.camera
        # Tangents of the four half-angles of the view (left, right, up, down), a pixel's margin added.
        self._tan = np.array([(cam.cx + 1.5) / cam.fx, (cam.width - cam.cx + 0.5) / cam.fx,
                              (cam.cy + 1.5) / cam.fy, (cam.height - cam.cy + 0.5) / cam.fy])
        static = np.asarray(m.body_weldid)[np.asarray(m.geom_bodyid)] == 0
        finite = np.asarray(m.geom_type) != int(mujoco.mjtGeom.mjGEOM_PLANE)
        drawn = np.isin(np.asarray(m.geom_group), [0, 1, 2])
        self._idx = np.flatnonzero(static & finite & drawn)
        d = scene.data
        mujoco.mj_kinematics(m, d)
        aabb = np.asarray(m.geom_aabb)[self._idx]
        R = np.asarray(d.geom_xmat)[self._idx].reshape(-1, 3, 3)
        self._centre = np.asarray(d.geom_xpos)[self._idx] + np.einsum("nij,nj->ni", R, aabb[:, :3])
        self._radius = np.linalg.norm(aabb[:, 3:], axis=1)
        self._group = np.asarray(m.geom_group)[self._idx].copy()

    def _outside(self, T_wc: np.ndarray) -> np.ndarray:
        """Return the geom ids (of the static candidates) wholly outside the frustum of the camera at ``T_wc``."""
        p = (self._centre - T_wc[:3, 3]) @ T_wc[:3, :3]
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        r = self._radius
        tl, tr, tu, td = self._tan
        out = z < -r
        out |= (-x - tl * z) > r * np.sqrt(1 + tl * tl)
        out |= (x - tr * z) > r * np.sqrt(1 + tr * tr)
        out |= (-y - tu * z) > r * np.sqrt(1 + tu * tu)
        out |= (y - td * z) > r * np.sqrt(1 + td * td)
        return out

    def _pass(self, camera: str, T_wc: np.ndarray, depth: bool, cull: bool):
        """Return the RGB image (and depth, m) of ``camera`` with the geoms outside its frustum hidden."""
        m = self.scene.model
        hide = self._idx[self._outside(T_wc)] if cull else self._idx[:0]
        groups = np.asarray(m.geom_group)
        kept = groups[hide].copy()
        groups[hide] = 5  # a group the renderer does not draw
        try:
            return self.renderer.rgb(camera, depth=depth)
        finally:
            groups[hide] = kept

    def pair(self, cull: bool = True):
        """Return (left RGB, right RGB, left depth (m) or None): (H, W, 3) uint8 images of the wrist pair now."""
        from rosebot.sim.render.renderer import camera_pose
        from rosebot.sim.world.scene import ARM_PREFIX as P

        if self.scene.version != self.version:
            raise SimError("the scene was recompiled: make a new WristView")
        d = self.scene.data
        T_l = camera_pose(d, P + "left_camera")
        T_r = camera_pose(d, P + "right_camera")
        if self.depth:
            left, z = self._pass(P + "left_camera", T_l, True, cull)
        else:
            left, z = self._pass(P + "left_camera", T_l, False, cull), None
        right = self._pass(P + "right_camera", T_r, False, cull)
        return left, right, z

    def close(self) -> None:
        """Return None; free the renderer."""
        self.renderer.close()
