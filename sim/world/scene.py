"""Scene assembly with ``mujoco.MjSpec``: ground and environment, the arm on its mower base, plants.

Frames: the world frame has z up with the ground at z = 0. The robot base frame (``arm/base``) sits on
top of the mower base at ``ROBOT_BASE_POS`` with the world's orientation. Plants are placed by their
crown position on the ground. All poses are in metres and radians.

Names are prefixed as dm_control's ``mjcf`` does: ``arm/cut_point``, ``plant0/branch12``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
import trimesh

from rosebot.control.frames import ARM_JOINTS, JAW_JOINT, arm_mjcf_path
from rosebot.sim.errors import SimError
from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT, add_environment, texture_material

__all__ = [
    "ARM_PREFIX",
    "BASE_BODY",
    "BRANCH_GEOM_PATTERN",
    "MAX_BRANCHES_PER_PLANT",
    "PLANT_MATERIALS",
    "ROBOT_BASE_POS",
    "BranchMesh",
    "PlantGeometry",
    "Scene",
    "branch_geom_name",
    "build_scene",
    "geom_labels",
    "set_mesh_data",
]

ARM_PREFIX = "arm/"
#: The mower base body: the mower's geoms and the arm are attached to it; it stands on the ground.
BASE_BODY = "base"
#: Name of a plant branch geom: plant<index>/branch<id>.
BRANCH_GEOM_PATTERN = re.compile(r"^plant(\d+)/branch(\d+)$")
#: Robot base frame origin in the world (m): on top of a 0.30 m high mower-sized base.
ROBOT_BASE_POS = (0.0, 0.0, 0.30)
#: Segmentation labels are ``plant_index * MAX_BRANCHES_PER_PLANT + branch_id``.
MAX_BRANCHES_PER_PLANT = 1000
#: Off-screen framebuffer size (px); large enough for 720x480 camera images and 1280x720 videos.
OFFSCREEN_SIZE = (1280, 720)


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

    def recompile(self) -> None:
        """Return None; rebuild model and data from ``spec`` keeping the state (MjSpec.recompile), relabel geoms."""
        m, d = self.spec.recompile(self.model, self.data)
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


def _add_visual_settings(spec: mujoco.MjSpec) -> None:
    vis = spec.visual
    vis.global_.offwidth, vis.global_.offheight = OFFSCREEN_SIZE
    # Measured: 4096 shadow map + 4x MSAA ~400 ms a stereo pair; 1024 and no MSAA ~50 ms, shadows kept.
    vis.quality.shadowsize = 1024
    vis.quality.offsamples = 0
    vis.quality.numslices = 16
    vis.quality.numstacks = 8
    vis.headlight.ambient = [0.25, 0.25, 0.25]
    vis.headlight.diffuse = [0.25, 0.25, 0.25]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    vis.map.znear = 0.005
    vis.map.zfar = 20.0
    spec.stat.extent = 2.0
    spec.stat.center = [0.4, 0.0, 0.4]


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


#: Materials a BranchMesh may name without the scene defining them: name -> (texture, specular, shininess).
#: Their textures are the shipped PNGs of ``rosebot.sim.world.textures``; the geom's rgba tints them.
PLANT_MATERIALS: dict[str, tuple[str, float, float]] = {
    "plant_bark": ("bark", 0.15, 0.3),
    "plant_bark_dead": ("bark_dead", 0.05, 0.1),
}


def _ensure_material(spec: mujoco.MjSpec, name: str) -> None:
    """Add plant material ``name`` (and its texture) to ``spec`` unless the spec already has it."""
    if spec.material(name) is not None:
        return
    if name not in PLANT_MATERIALS:
        raise SimError(f"BranchMesh.material={name!r} is neither in the scene nor one of the plant "
                           f"materials {sorted(PLANT_MATERIALS)}")
    tex_name, specular, shininess = PLANT_MATERIALS[name]
    texture_material(spec, name, tex_name, uniform=False, specular=specular, shininess=shininess)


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
    for name, tm, rgba in plant.extras:
        mesh = spec.add_mesh()
        mesh.name = f"{prefix}{name}"
        set_mesh_data(mesh, tm)
        geom = body.add_geom()
        geom.name = mesh.name
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name
        geom.contype = geom.conaffinity = 0
        geom.group = 1
        geom.rgba = list(rgba)
    return labels


def build_scene(
    plants: Sequence[PlantGeometry] = (),
    env: str = DEFAULT_ENVIRONMENT,
    seed: int | np.random.Generator = 0,
    timestep: float | None = None,
    base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Scene:
    """Return a compiled Scene: environment ``env``, the arm on its mower base, and ``plants`` on the ground.

    ``base_pose`` is the mower base's x, y (world, m) and yaw (rad); the robot base frame sits
    ``ROBOT_BASE_POS`` above and ahead of it in the base's own frame.
    """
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
    add_environment(spec, env, rng)
    base = _add_mower_base(spec, base_pose)
    frame = base.add_frame()
    frame.pos = list(ROBOT_BASE_POS)
    spec.attach(arm, prefix=ARM_PREFIX, frame=frame)

    labels: dict[str, int] = {}
    for i, plant in enumerate(plants):
        if not isinstance(plant, PlantGeometry):
            raise SimError(f"plants[{i}] must be a PlantGeometry, got {type(plant).__name__}")
        labels.update(_add_plant(spec, i, plant))
    model = spec.compile()
    data = mujoco.MjData(model)
    geom_label = np.zeros(model.ngeom, dtype=np.int32)
    for name, label in labels.items():
        geom_label[model.geom(name).id] = label
    scene = Scene(spec=spec, model=model, data=data, env=env, plants=list(plants), geom_label=geom_label)
    if not np.array_equal(geom_label, geom_labels(model)):
        raise SimError("plant geoms must be named plant<i>/branch<id>; the labels do not follow their names")
    scene.set_arm(HOME_Q)
    return scene


#: Home configuration (rad): cut point at world (0.40, 0, 0.80), cutter looking forward and 42 deg down
#: toward a plant at the default position, camera image upright (found by IK on the arm MJCF).
HOME_Q = np.array([-0.859, -0.608, -1.892, 0.295, -0.969, -0.656])
