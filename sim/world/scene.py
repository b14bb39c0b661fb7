"""Scene assembly with ``mujoco.MjSpec``: ground and environment, the arm on its mower base, plants.

Frames: the world frame has z up with the ground at z = 0. The robot base frame (``arm/base``) sits on
top of the mower base at ``ROBOT_BASE_POS`` with the world's orientation. Plants are placed by their
crown position on the ground. All poses are in metres and radians.

Names are prefixed as dm_control's ``mjcf`` does: ``arm/cut_point``, ``plant0/branch12``.

Wood (``build_scene(..., wood=...)``): ``"rigid"`` (the default) makes every plant one static body of branch
meshes that nothing collides with. ``"compliant"`` builds each bush's wood as elastic chains of capsule
segments under a fixed crown (:mod:`rosebot.sim.world.compliant_plant`; wood at least ``RIGID_DIAMETER_M``
thick is welded, see :mod:`rosebot.sim.world.wood`), prestressed so the bush stands in its generated shape,
colliding with the arm and the ground; each branch mesh is split among the segments that carry it
(geoms ``plant0/branch12.3``, segment 3 of branch 12, same label as the branch), so the drawn wood bends
with the physics. Leaves, flowers and prickles go on the segment they grow on (geoms
``plant0/branch12.3/leaves0``, label 0: a leaf on the segment holding its petiole, a flower on its branch's
last segment, prickles split face by face like the bark), built per branch exactly as the rigid bush's
merged meshes are (same shapes, from the same seeds); only the graft union stays on the crown.

A compliant scene lets still wood sleep (MuJoCo's sleeping, ``mjENBL_SLEEP``: a cane's tree whose velocities
stay below ``option.sleep_tolerance`` is frozen and skipped until a contact with an awake body, the arm, wakes
it). The prestressed bush stands still, so until the arm touches it a step costs about what the rigid scene's
does (seed 4: 0.3 ms instead of 2.0 ms awake); a pushed twig swings until it is still again, then sleeps.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
import trimesh

from rosebot.control.frames import ARM_JOINTS, JAW_JOINT, arm_mjcf_path
from rosebot.sim.errors import SimError, check_choice
from rosebot.sim.world.compliant_plant import CompliantPlant, add_compliant_plant, prestress, segment_meshes
from rosebot.sim.world.environments import (
    DEFAULT_ENVIRONMENT,
    PLANT_MATERIALS,
    Neighbour,
    add_environment,
    ensure_plant_material,
    extra_material,
)
from rosebot.sim.world.plant_skeleton import CROWN, PlantSkeleton, plant_pose
from rosebot.sim.world.wind import AIR_DENSITY, AIR_VISCOSITY
from rosebot.sim.world.wood import WoodMaterial, bush_wood

__all__ = [
    "ARM_PREFIX",
    "BASE_BODY",
    "BRANCH_GEOM_PATTERN",
    "MAX_BRANCHES_PER_PLANT",
    "PLANT_MATERIALS",
    "ROBOT_BASE_POS",
    "WOOD_MODES",
    "BranchMesh",
    "PlantGeometry",
    "Scene",
    "add_branch_meshes",
    "add_segment_extras",
    "branch_geom_name",
    "build_scene",
    "extra_kinds",
    "geom_labels",
    "set_mesh_data",
    "visual_settings",
]

ARM_PREFIX = "arm/"
#: The mower base body: the mower's geoms and the arm are attached to it; it stands on the ground.
BASE_BODY = "base"
#: Name of a plant branch geom: plant<index>/branch<id>, or plant<index>/branch<id>.<segment> (compliant wood).
BRANCH_GEOM_PATTERN = re.compile(r"^plant(\d+)/branch(\d+)(?:\.\d+)?$")
#: How a scene builds its plants' wood (see the module docstring).
WOOD_MODES = ("rigid", "compliant")
#: Robot base frame origin in the world (m): on top of a 0.30 m high mower-sized base.
ROBOT_BASE_POS = (0.0, 0.0, 0.30)
#: Segmentation labels are ``plant_index * MAX_BRANCHES_PER_PLANT + branch_id``.
MAX_BRANCHES_PER_PLANT = 1000
#: Off-screen framebuffer size (px); large enough for 720x480 camera images and 1280x720 videos.
OFFSCREEN_SIZE = (1280, 720)
#: Shadow map size (px) and the half width (m) of the sun's shadow frustum round the bush: 2.3 mm a texel.
SHADOW_SIZE = 768
SHADOW_HALF_WIDTH_M = 0.9
#: Multisamples of the off-screen buffer (see :func:`visual_settings`).
MSAA_SAMPLES = 0


@dataclass(frozen=True)
class BranchMesh:
    """One branch's surface: a closed trimesh in the plant frame (m), its id (>= 1) and colour."""

    branch_id: int
    mesh: trimesh.Trimesh
    rgba: tuple[float, float, float, float] = (0.35, 0.25, 0.15, 1.0)
    material: str | None = None

    def __post_init__(self) -> None:
        if not (1 <= int(self.branch_id) < MAX_BRANCHES_PER_PLANT):
            raise SimError(
                f"BranchMesh.branch_id must be in [1, {MAX_BRANCHES_PER_PLANT - 1}], got {self.branch_id}"
            )
        if len(self.mesh.faces) == 0:
            raise SimError(f"BranchMesh.mesh of branch {self.branch_id} has no faces")


@dataclass(frozen=True)
class PlantGeometry:
    """A plant to place in a scene: its branch meshes (plant frame) and the crown's world position (m)."""

    branches: Sequence[BranchMesh]
    position: tuple[float, float, float] = (0.55, 0.0, 0.0)
    yaw: float = 0.0
    extras: Sequence[tuple[str, trimesh.Trimesh, tuple[float, float, float, float]]] = field(default=())
    #: The bush's season (a ``plant_generator.SEASONS`` name or foliage fraction), which its neighbours share.
    season: str | float | None = None

    def __post_init__(self) -> None:
        if len(self.branches) == 0:
            raise SimError("PlantGeometry.branches is empty: a plant needs at least one branch")
        ids = [b.branch_id for b in self.branches]
        if len(set(ids)) != len(ids):
            raise SimError(f"PlantGeometry.branches has duplicate branch ids: {sorted(ids)}")


@dataclass
class Scene:
    """A compiled scene: the spec it came from, model and data, and lookups from geoms to branches."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    env: str
    plants: list[PlantGeometry]
    #: Segmentation label (0 = not a branch) of every geom id.
    geom_label: np.ndarray
    #: Incremented at every recompile (a cut, a frozen piece, a base move): renderers of an older model rebuild.
    version: int = 0
    #: The environment's neighbouring bushes (background, label 0): skeletons and where they stand.
    neighbours: list[Neighbour] = field(default_factory=list)
    #: How the plants' wood is built (``WOOD_MODES``).
    wood: str = "rigid"
    #: With compliant wood, every plant's CompliantPlant (its rest skeleton and cables), by plant index.
    compliant: list[CompliantPlant] = field(default_factory=list)

    def recompile(self) -> None:
        """Return None; rebuild model and data from ``spec`` keeping the state (MjSpec.recompile), relabel geoms."""
        m, d = self.spec.recompile(self.model, self.data)
        mujoco.mj_forward(m, d)
        self.model, self.data = m, d
        self.geom_label = geom_labels(m)
        self.version += 1

    def rebuild(self) -> None:
        """Return None; compile ``spec`` afresh and carry the state over by name (edits recompile cannot take).

        Joint positions and velocities (by joint name, or the body's name and rank for unnamed joints), controls,
        activations, mocap poses and time move to the new model; joints that are new start at their reference
        pose at rest. Compliant wood must be prestressed again afterwards (new joints: their spring references).
        """
        m0, d0 = self.model, self.data
        m = self.spec.compile()
        d = mujoco.MjData(m)
        _carry_state(m0, d0, m, d)
        mujoco.mj_forward(m, d)
        self.model, self.data = m, d
        self.geom_label = geom_labels(m)
        self.version += 1

    @property
    def base_pose(self) -> tuple[float, float, float]:
        """Return the mower base's pose on the ground: x, y (world, m) and yaw (rad, about world z)."""
        b = self.data.body(BASE_BODY)
        R = b.xmat.reshape(3, 3)
        return float(b.xpos[0]), float(b.xpos[1]), float(np.arctan2(R[1, 0], R[0, 0]))

    def move_base(self, x: float, y: float, yaw: float) -> None:
        """Return None; put the mower base (and the arm on it) at x, y (world, m), heading ``yaw`` (rad).

        The base is moved as a whole between two stand-offs, as the mower drives there; the drive itself is
        not simulated. The arm keeps its joint angles; call with the arm at rest.
        """
        for name, v in (("x", x), ("y", y), ("yaw", yaw)):
            if not np.isfinite(v):
                raise SimError(f"{name} must be finite, got {v!r}")
        body = self.spec.body(BASE_BODY)
        body.pos = [float(x), float(y), 0.0]
        body.quat = _yaw_quat(float(yaw))
        self.recompile()

    @property
    def arm_qpos_adr(self) -> np.ndarray:
        """Return the qpos addresses of the six arm joints (shoulder_pan .. wrist_3)."""
        return np.array([self.model.joint(ARM_PREFIX + j).qposadr[0] for j in ARM_JOINTS])

    @property
    def jaw_qpos_adr(self) -> int:
        """Return the qpos address of the moving jaw's hinge."""
        return int(self.model.joint(ARM_PREFIX + JAW_JOINT).qposadr[0])

    def set_arm(self, q: np.ndarray) -> None:
        """Return None; set the six arm joint angles (rad) and their position targets, then run forward."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise SimError(f"q must have shape (6,) (radians, shoulder_pan..wrist_3), got {q.shape}")
        self.data.qpos[self.arm_qpos_adr] = q
        self.data.qvel[:] = 0.0
        for j, name in enumerate(ARM_JOINTS):
            self.data.ctrl[self.model.actuator(ARM_PREFIX + name.removesuffix("_joint")).id] = q[j]
        mujoco.mj_forward(self.model, self.data)

    def site_pose(self, name: str) -> np.ndarray:
        """Return the 4x4 world pose (m) of site ``name`` (e.g. ``"arm/cut_point"``)."""
        try:
            site = self.data.site(name)
        except KeyError:
            names = [self.model.site(i).name for i in range(self.model.nsite)]
            raise SimError(f"site {name!r} does not exist; sites are {names}") from None
        T = np.eye(4)
        T[:3, :3] = site.xmat.reshape(3, 3)
        T[:3, 3] = site.xpos
        return T

    @property
    def T_world_base(self) -> np.ndarray:
        """Return the 4x4 pose of the robot base frame in the world frame (m)."""
        body = self.data.body(ARM_PREFIX + "base")
        T = np.eye(4)
        T[:3, :3] = body.xmat.reshape(3, 3)
        T[:3, 3] = body.xpos
        return T


def _joint_keys(model: mujoco.MjModel) -> dict[str, int]:
    """Return {key: joint id}: the joint's name, or ``#<body name>/<rank in body>`` for an unnamed joint."""
    keys: dict[str, int] = {}
    rank: dict[int, int] = {}
    for j in range(model.njnt):
        b = int(model.jnt_bodyid[j])
        r = rank.get(b, 0)
        rank[b] = r + 1
        keys[model.joint(j).name or f"#{model.body(b).name}/{r}"] = j
    return keys


def _carry_state(m0: mujoco.MjModel, d0: mujoco.MjData, m1: mujoco.MjModel, d1: mujoco.MjData) -> None:
    """Return None; copy time, joint state, controls, activations and mocap poses of ``d0`` into ``d1`` by name."""
    nq = {int(mujoco.mjtJoint.mjJNT_FREE): (7, 6), int(mujoco.mjtJoint.mjJNT_BALL): (4, 3),
          int(mujoco.mjtJoint.mjJNT_HINGE): (1, 1), int(mujoco.mjtJoint.mjJNT_SLIDE): (1, 1)}
    d1.time = d0.time
    old = _joint_keys(m0)
    for key, j1 in _joint_keys(m1).items():
        j0 = old.get(key)
        if j0 is None or m0.jnt_type[j0] != m1.jnt_type[j1]:
            continue
        q, v = nq[int(m1.jnt_type[j1])]
        a0, a1 = int(m0.jnt_qposadr[j0]), int(m1.jnt_qposadr[j1])
        d1.qpos[a1:a1 + q] = d0.qpos[a0:a0 + q]
        v0, v1 = int(m0.jnt_dofadr[j0]), int(m1.jnt_dofadr[j1])
        d1.qvel[v1:v1 + v] = d0.qvel[v0:v0 + v]
        d1.qacc_warmstart[v1:v1 + v] = d0.qacc_warmstart[v0:v0 + v]
        d1.qfrc_applied[v1:v1 + v] = d0.qfrc_applied[v0:v0 + v]
    for a in range(m1.nu):
        try:
            a0 = m0.actuator(m1.actuator(a).name).id
        except KeyError:
            continue
        d1.ctrl[a] = d0.ctrl[a0]
        if m1.actuator_actnum[a] and m1.actuator_actnum[a] == m0.actuator_actnum[a0]:
            n, s0, s1 = int(m1.actuator_actnum[a]), int(m0.actuator_actadr[a0]), int(m1.actuator_actadr[a])
            d1.act[s1:s1 + n] = d0.act[s0:s0 + n]
    for b in range(m1.nbody):
        k1 = int(m1.body_mocapid[b])
        if k1 < 0:
            continue
        try:
            k0 = int(m0.body_mocapid[m0.body(m1.body(b).name).id])
        except KeyError:
            continue
        if k0 >= 0:
            d1.mocap_pos[k1], d1.mocap_quat[k1] = d0.mocap_pos[k0], d0.mocap_quat[k0]


def geom_labels(model: mujoco.MjModel) -> np.ndarray:
    """Return the segmentation label of every geom: plant * MAX_BRANCHES_PER_PLANT + id for plant branches."""
    labels = np.zeros(model.ngeom, dtype=np.int32)
    for i in range(model.ngeom):
        m = BRANCH_GEOM_PATTERN.match(model.geom(i).name)
        if m:
            labels[i] = int(m.group(1)) * MAX_BRANCHES_PER_PLANT + int(m.group(2))
    return labels


def branch_geom_name(plant_index: int, branch_id: int) -> str:
    """Return the geom (and planner obstacle) name of a plant's branch, e.g. ``plant0/branch12``."""
    return f"plant{int(plant_index)}/branch{int(branch_id)}"


def visual_settings() -> dict:
    """Return the scene's render settings: off-screen size (px), shadow map (px, frustum half width m), MSAA.

    Measured on the 2-core llvmpipe machine (720x480, seed-0 garden): an RGB pass costs ~17 ms lit, ~13 ms
    more for the sun's shadow pass and ~9 ms for a 1024 shadow map (~6 ms at 768); 4x (or 2x) MSAA doubles a
    pass (~+45 ms), which a 100 ms stereo pair cannot afford, so anti-aliasing is off in the scene
    (``MSAA_SAMPLES``) and opt-in per renderer (``Renderer(msaa=...)``, exact labels and depth). The
    shadow frustum is tightened from +-2 m to +-``SHADOW_HALF_WIDTH_M`` round the bush: 768 texels give 2.3 mm
    a texel there (3.9 mm before), so shadows are sharper near the plant; scenery outside it is unshadowed.
    """
    return {"offscreen": OFFSCREEN_SIZE, "shadow_size": SHADOW_SIZE, "shadow_half_width_m": SHADOW_HALF_WIDTH_M,
            "msaa_samples": MSAA_SAMPLES}


def _add_visual_settings(spec: mujoco.MjSpec) -> None:
    vis = spec.visual
    vis.global_.offwidth, vis.global_.offheight = OFFSCREEN_SIZE
    vis.quality.shadowsize = SHADOW_SIZE
    vis.quality.offsamples = MSAA_SAMPLES
    vis.quality.numslices = 16
    vis.quality.numstacks = 8
    vis.headlight.ambient = [0.25, 0.25, 0.25]
    vis.headlight.diffuse = [0.25, 0.25, 0.25]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    vis.map.znear = 0.005
    vis.map.zfar = 20.0
    spec.stat.extent = 2.0
    spec.stat.center = [0.4, 0.0, 0.4]
    vis.map.shadowclip = SHADOW_HALF_WIDTH_M / spec.stat.extent  # the frustum's half width is extent x shadowclip


def _add_mower_base(spec: mujoco.MjSpec, pose: tuple[float, float, float]) -> mujoco.MjsBody:
    base = spec.worldbody.add_body()
    base.name = BASE_BODY
    base.pos = [float(pose[0]), float(pose[1]), 0.0]
    base.quat = _yaw_quat(float(pose[2]))
    body = base.add_body()
    body.name = "mower"
    hull = body.add_geom()
    hull.name = "mower_hull"
    hull.type = mujoco.mjtGeom.mjGEOM_BOX
    hull.size = [0.36, 0.26, 0.12]
    hull.pos = [-0.15, 0.0, 0.15]
    hull.rgba = [0.1, 0.45, 0.2, 1.0]
    for k, (x, y) in enumerate([(0.1, 0.27), (0.1, -0.27), (-0.4, 0.27), (-0.4, -0.27)]):
        wheel = body.add_geom()
        wheel.name = f"mower_wheel{k}"
        wheel.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        wheel.size = [0.1, 0.03, 0]
        wheel.pos = [x, y, 0.1]
        wheel.quat = [0.7071068, 0.7071068, 0, 0]
        wheel.rgba = [0.08, 0.08, 0.08, 1.0]
    mount = body.add_geom()
    mount.name = "arm_mount"
    mount.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    mount.size = [0.08, 0.015, 0]
    mount.pos = [ROBOT_BASE_POS[0], ROBOT_BASE_POS[1], ROBOT_BASE_POS[2] - 0.015]
    mount.rgba = [0.2, 0.2, 0.2, 1.0]
    return base


def _yaw_quat(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def _ensure_material(spec: mujoco.MjSpec, name: str) -> None:
    """Add plant material ``name`` (and its texture) to ``spec`` unless the spec already has it."""
    ensure_plant_material(spec, name)


def set_mesh_data(mesh: mujoco.MjsMesh, tm: trimesh.Trimesh) -> None:
    """Return None; fill a spec mesh with ``tm``'s vertices (m), faces and per-vertex texture coordinates."""
    mesh.uservert = np.asarray(tm.vertices, dtype=np.float32).ravel().tolist()
    mesh.userface = np.asarray(tm.faces, dtype=np.int32).ravel().tolist()
    uv = getattr(tm.visual, "uv", None)
    if uv is not None and len(uv) == len(tm.vertices):
        mesh.usertexcoord = np.asarray(uv, dtype=np.float32).ravel().tolist()


def _add_plant(spec: mujoco.MjSpec, index: int, plant: PlantGeometry) -> dict[str, int]:
    """Return {geom name: segmentation label} after adding plant ``index`` as a static body."""
    prefix = f"plant{index}/"
    body = spec.worldbody.add_body()
    body.name = prefix + "crown"
    body.pos = list(map(float, plant.position))
    body.quat = _yaw_quat(plant.yaw)
    labels: dict[str, int] = {}
    for b in plant.branches:
        mesh = spec.add_mesh()
        mesh.name = f"{prefix}branch{b.branch_id}"
        set_mesh_data(mesh, b.mesh)
        geom = body.add_geom()
        geom.name = branch_geom_name(index, b.branch_id)
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name
        geom.contype = 0
        geom.conaffinity = 0
        geom.group = 1
        geom.rgba = list(b.rgba)
        if b.material is not None:
            _ensure_material(spec, b.material)
            geom.material = b.material
        labels[geom.name] = index * MAX_BRANCHES_PER_PLANT + int(b.branch_id)
    _add_extras(spec, body, prefix, plant)
    return labels


def _add_extras(spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, plant: PlantGeometry) -> None:
    """Return None; add the plant's extras (leaves, prickles, flowers, crown: label 0) to ``body`` as static meshes."""
    for name, tm, rgba in plant.extras:
        mesh = spec.add_mesh()
        mesh.name = f"{prefix}{name}"
        set_mesh_data(mesh, tm)
        _add_extra_geom(spec, body, mesh.name, mesh.name, name, rgba)


def add_branch_meshes(spec: mujoco.MjSpec, index: int, plant: CompliantPlant, branch: BranchMesh,
                      version: int = 0, reuse: bool = False) -> dict[str, int]:
    """Return {geom name: label} after adding ``branch``'s mesh (plant frame) split among its cable's segment bodies.

    Geom ``plant<index>/branch<id>.<segment>`` in each segment body's frame, drawn only (no contacts); its mesh
    asset is named like the geom, with ``@<version>`` when ``version`` > 0. ``reuse``: take the mesh assets
    already in ``spec`` under those names (a plant rebuilt after a cut, this branch unchanged).
    """
    if branch.branch_id not in plant.cables:
        raise SimError(f"branch {branch.branch_id} has no cable in the compliant plant")
    cable = plant.cables[branch.branch_id]
    uv = getattr(branch.mesh.visual, "uv", None)
    uv = uv if uv is not None and len(uv) == len(branch.mesh.vertices) else None
    labels: dict[str, int] = {}
    for j, v, f, uvj in segment_meshes(cable, branch.mesh.vertices, branch.mesh.faces, uv):
        name = f"{branch_geom_name(index, branch.branch_id)}.{j}"
        mesh_name = name if version <= 0 else f"{name}@{version}"
        if not (reuse and spec.mesh(mesh_name) is not None):
            mesh = spec.add_mesh()
            mesh.name = mesh_name
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # an open piece of the tube: no volume
            visual = trimesh.visual.TextureVisuals(uv=uvj) if uvj is not None else None
            set_mesh_data(mesh, trimesh.Trimesh(v, f, process=False, visual=visual))
        geom = spec.body(cable.bodies[j]).add_geom()
        geom.name = name
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh_name
        geom.contype = geom.conaffinity = 0
        geom.group = 1
        geom.rgba = list(branch.rgba)
        if branch.material is not None:
            _ensure_material(spec, branch.material)
            geom.material = branch.material
        labels[name] = index * MAX_BRANCHES_PER_PLANT + int(branch.branch_id)
    return labels


def _add_extra_geom(spec: mujoco.MjSpec, body, geom_name: str, mesh_name: str, kind: str, rgba) -> None:
    """Return None; add to ``body`` the visual-only geom (no contacts, group 1) of an extra's mesh, with its
    material (leaf, flower, prickle: ``kind`` names it) when it has one."""
    geom = body.add_geom()
    geom.name = geom_name
    geom.type = mujoco.mjtGeom.mjGEOM_MESH
    geom.meshname = mesh_name
    geom.contype = geom.conaffinity = 0
    geom.group = 1
    geom.rgba = list(rgba)
    if (mat := extra_material(kind)) is not None:
        geom.material = ensure_plant_material(spec, mat)


def add_segment_extras(spec: mujoco.MjSpec, index: int, plant: CompliantPlant, kinds: Sequence[str],
                       branch_ids: Sequence[int] | None = None, version: int = 0) -> None:
    """Return None; add the leaves, flowers and prickles (``kinds``) of ``plant``'s branches to their segment bodies.

    Built from the plant's rest skeleton one branch at a time with
    :func:`~rosebot.sim.world.plant_mesh.plant_geometry` (the same shapes as the whole bush's merged meshes, whose
    randomness is per branch), in each segment body's frame; drawn only, label 0. ``branch_ids``: only those
    branches (default all); ``version`` > 0 names the mesh assets ``<geom>@<version>`` (a rebuilt branch).
    """
    from rosebot.sim.world.plant_mesh import plant_geometry  # plant_mesh imports this module

    bad = set(kinds) - {"leaves", "flowers", "prickles"}
    if bad:
        raise SimError(f"kinds must be among leaves, flowers, prickles, got {sorted(bad)}")
    sk = plant.skeleton
    wanted = set(sk.ids if branch_ids is None else branch_ids)
    leaves: dict[int, dict[int, list]] = {}
    for lf in sk.leaves:
        if lf.branch_id in wanted:
            leaves.setdefault(lf.branch_id, {}).setdefault(plant.cables[lf.branch_id].segment_at(lf.s), []).append(lf)
    flowers: dict[int, list] = {}
    for f in sk.flowers:
        if f.branch_id in wanted:
            flowers.setdefault(f.branch_id, []).append(f)
    thorns = float(sk.params.get("thorn_density", 0.0)) > 0 and "prickles" in kinds
    for b in sk.branches:
        if b.id not in wanted:
            continue
        cable = plant.cables[b.id]
        root = replace(b, parent=CROWN, attach_s=0.0, buds=())
        stub = replace(root, points=b.points[:2], radii=b.radii[:2], ages=None if b.ages is None else b.ages[:2])
        parts: list[tuple[int | None, list]] = []  # (segment or None: split face by face, extras)
        if "leaves" in kinds:
            for j, group in sorted(leaves.get(b.id, {}).items()):
                parts.append((j, plant_geometry(PlantSkeleton((stub,), tuple(group), (), sk.params), leaves=True,
                                                flowers=False, thorns=False, crown=False).extras))
        if "flowers" in kinds and b.id in flowers:
            parts.append((cable.n_segments - 1, plant_geometry(
                PlantSkeleton((stub,), (), tuple(flowers[b.id]), sk.params), leaves=False, flowers=True,
                thorns=False, crown=False).extras))
        if thorns:
            parts.append((None, plant_geometry(PlantSkeleton((root,), (), (), sk.params), leaves=False,
                                               flowers=False, thorns=True, crown=False).extras))
        for j, extras in parts:
            for name, tm, rgba in extras:
                pieces = segment_meshes(cable, tm.vertices, tm.faces) if j is None else [
                    (j, (np.asarray(tm.vertices) - cable.rest_poses[j][:3, 3]) @ cable.rest_poses[j][:3, :3],
                     np.asarray(tm.faces), None)]
                for jj, v, f, _ in pieces:
                    gname = f"{branch_geom_name(index, b.id)}.{jj}/{name}"
                    mesh = spec.add_mesh()
                    mesh.name = gname if version <= 0 else f"{gname}@{version}"
                    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
                    set_mesh_data(mesh, trimesh.Trimesh(v, f, process=False))
                    _add_extra_geom(spec, spec.body(cable.bodies[jj]), gname, mesh.name, name, rgba)


def extra_kinds(plant: PlantGeometry) -> list[str]:
    """Return which of leaves, flowers and prickles a PlantGeometry's extras hold (by their names)."""
    names = [name for name, _, _ in plant.extras]
    return [k for k, starts in (("leaves", ("leaves",)), ("flowers", ("flower", "sepals")), ("prickles", ("prickles",)))
            if any(n.startswith(starts) for n in names)]


def _add_compliant_plant(spec: mujoco.MjSpec, index: int, plant: PlantGeometry, skeleton: PlantSkeleton,
                         material: WoodMaterial) -> tuple[dict[str, int], CompliantPlant]:
    """Return ({geom name: label}, CompliantPlant) after adding plant ``index`` with compliant wood."""
    prefix = f"plant{index}/"
    wood = add_compliant_plant(spec, skeleton, material, T_world_plant=plant_pose(plant.position, plant.yaw),
                               prefix=prefix)
    labels: dict[str, int] = {}
    for b in plant.branches:
        labels.update(add_branch_meshes(spec, index, wood, b))
    add_segment_extras(spec, index, wood, extra_kinds(plant))
    crown_only = replace(plant, extras=[e for e in plant.extras if e[0] == "crown"])
    _add_extras(spec, spec.body(wood.crown), prefix, crown_only)
    return labels, wood


def build_scene(
    plants: Sequence[PlantGeometry] = (),
    env: str = DEFAULT_ENVIRONMENT,
    seed: int | np.random.Generator = 0,
    timestep: float | None = None,
    base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    wood: str = "rigid",
    skeletons: Sequence[PlantSkeleton] | None = None,
    materials: Sequence[WoodMaterial] | None = None,
    air: bool = False,
) -> Scene:
    """Return a compiled Scene: environment ``env``, the arm on its mower base, and ``plants`` on the ground.

    ``air`` (compliant wood only) gives the scene air for a wind (:mod:`rosebot.sim.world.wind`) to drag on:
    MuJoCo's fluid density and viscosity, and still wood no longer sleeps.

    ``base_pose`` is the mower base's x, y (world, m) and yaw (rad); the robot base frame sits
    ``ROBOT_BASE_POS`` above and ahead of it in the base's own frame. ``wood`` (``WOOD_MODES``): ``"rigid"``
    static meshes, or ``"compliant"`` elastic wood built from ``skeletons`` (one per plant, the skeletons the
    geometries were made from) of ``materials`` (default: each bush's own, :func:`~rosebot.sim.world.wood.bush_wood`).
    """
    check_choice("wood", wood, WOOD_MODES)
    if wood == "compliant":
        skeletons, materials = _check_compliant(plants, skeletons, materials)
    elif skeletons is not None or materials is not None:
        raise SimError("skeletons and materials are for wood='compliant' only; rigid wood is built from the meshes")
    if air and wood != "compliant":
        raise SimError("air (for a wind) needs wood='compliant': rigid wood does not move in a wind")
    rng = np.random.default_rng(seed)
    spec = mujoco.MjSpec()
    spec.modelname = "rosebot"
    spec.compiler.degree = False
    arm = mujoco.MjSpec.from_file(str(arm_mjcf_path()))
    rate = float(arm.numeric("rosebot/control_rate_hz").data[0])
    spec.option.timestep = timestep if timestep is not None else 1.0 / rate
    if spec.option.timestep <= 0:
        raise SimError(f"timestep must be positive (s), got {timestep}")
    _add_visual_settings(spec)
    if air:  # a wind drags on every body; the wood must stay awake for it
        spec.option.density = AIR_DENSITY
        spec.option.viscosity = AIR_VISCOSITY
    elif wood == "compliant":  # still wood sleeps until the arm touches it (see the module docstring)
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    season = plants[0].season if plants and isinstance(plants[0], PlantGeometry) else None
    neighbours = add_environment(spec, env, rng, season=season)
    base = _add_mower_base(spec, base_pose)
    frame = base.add_frame()
    frame.pos = list(ROBOT_BASE_POS)
    spec.attach(arm, prefix=ARM_PREFIX, frame=frame)

    if wood == "compliant":
        # The moving blade cuts what it closes on: it passes through the wood (as through rigid wood, which
        # nothing collides with) instead of pushing it, and a thin parent near the jaws is not shoved aside
        # (with the branch growing on it) while the blade closes. Severing decides what it cut.
        blade = spec.geom(ARM_PREFIX + "moving_blade")
        blade.contype = blade.conaffinity = 0
    labels: dict[str, int] = {}
    compliant: list[CompliantPlant] = []
    for i, plant in enumerate(plants):
        if not isinstance(plant, PlantGeometry):
            raise SimError(f"plants[{i}] must be a PlantGeometry, got {type(plant).__name__}")
        if wood == "compliant":
            more, cp = _add_compliant_plant(spec, i, plant, skeletons[i], materials[i])
            labels.update(more)
            compliant.append(cp)
        else:
            labels.update(_add_plant(spec, i, plant))
    model = spec.compile()
    data = mujoco.MjData(model)
    for cp in compliant:  # the generated shape stands under gravity; kept by the spec through every recompile
        prestress(model, data, cp, spec=spec)
    geom_label = np.zeros(model.ngeom, dtype=np.int32)
    for name, label in labels.items():
        geom_label[model.geom(name).id] = label
    scene = Scene(spec=spec, model=model, data=data, env=env, plants=list(plants), geom_label=geom_label,
                  neighbours=neighbours, wood=wood, compliant=compliant)
    if not np.array_equal(geom_label, geom_labels(model)):
        raise SimError("plant geoms must be named plant<i>/branch<id>; the labels do not follow their names")
    scene.set_arm(HOME_Q)
    return scene


def _check_compliant(plants: Sequence[PlantGeometry], skeletons: Sequence[PlantSkeleton] | None,
                     materials: Sequence[WoodMaterial] | None) -> tuple[list[PlantSkeleton], list[WoodMaterial]]:
    """Return (skeletons, materials) checked for compliant wood: one of each per plant, ids matching the meshes."""
    if skeletons is None or len(skeletons) != len(plants):
        raise SimError(f"skeletons must give one PlantSkeleton per plant ({len(plants)}) for wood='compliant', "
                       f"got {None if skeletons is None else len(skeletons)}")
    for i, (p, sk) in enumerate(zip(plants, skeletons, strict=True)):
        if not isinstance(sk, PlantSkeleton):
            raise SimError(f"skeletons[{i}] must be a PlantSkeleton, got {type(sk).__name__}")
        if isinstance(p, PlantGeometry) and sorted(b.branch_id for b in p.branches) != sorted(sk.ids):
            raise SimError(f"skeletons[{i}] must be the skeleton of plants[{i}]: their branch ids differ")
    if materials is None:
        materials = [bush_wood(sk) for sk in skeletons]
    if len(materials) != len(plants) or not all(isinstance(m, WoodMaterial) for m in materials):
        raise SimError(f"materials must give one WoodMaterial per plant ({len(plants)})")
    return list(skeletons), list(materials)


#: Home configuration (rad): cut point at world (0.40, 0, 0.80), cutter looking forward and 42 deg down
#: toward a plant at the default position, camera image upright (found by IK on the arm MJCF).
HOME_Q = np.array([-0.859, -0.608, -1.892, 0.295, -0.969, -0.656])
