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
from rosebot.sim.world.environments import (
    DEFAULT_ENVIRONMENT,
    PLANT_MATERIALS,
    Neighbour,
    add_environment,
    ensure_plant_material,
    extra_material,
)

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
    "visual_settings",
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
        if (mat := extra_material(name)) is not None:
            geom.material = ensure_plant_material(spec, mat)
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
    season = plants[0].season if plants and isinstance(plants[0], PlantGeometry) else None
    neighbours = add_environment(spec, env, rng, season=season)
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
    scene = Scene(spec=spec, model=model, data=data, env=env, plants=list(plants), geom_label=geom_label,
                  neighbours=neighbours)
    if not np.array_equal(geom_label, geom_labels(model)):
        raise SimError("plant geoms must be named plant<i>/branch<id>; the labels do not follow their names")
    scene.set_arm(HOME_Q)
    return scene


#: Home configuration (rad): cut point at world (0.40, 0, 0.80), cutter looking forward and 42 deg down
#: toward a plant at the default position, camera image upright (found by IK on the arm MJCF).
HOME_Q = np.array([-0.859, -0.608, -1.892, 0.295, -0.969, -0.656])
