"""``rosebot dataset make/check/show``: the synthetic stereo dataset (the paper's S-ROSeS stand-in).

Writes exactly the layout of :mod:`rosebot.vision.dataset` (``SAMPLE_FILES`` per sample, ``manifest.json``,
``stats.json``), plus ``plants/plant_NNNN.json`` (each bush's :class:`PlantSkeleton` and world pose).

How a sample is made
--------------------
* Plant ``i`` lives in environment ``envs[i % len(envs)]`` (36 plants over 4 environments = 9 each, as
  in S-ROSeS); folds are by environment (``fold = env index % 4``: 4-fold cross-validation).
* The bush stands at ``PLANT_SITE`` with a random yaw. The robot and its mower base are hidden (alpha 0
  and moved out of the visible geom groups, so they neither render, cast shadows nor block rays).
* The camera is a free-floating "dataset rig": a mocap body carrying two MuJoCo cameras with *the same*
  intrinsics (resolution, sensor size, focal length in pixels) and baseline as the wrist pair of
  ``assets/robot/ur5e_cutter.xml`` (checked: ``camera_model`` of the rig equals that of the arm). Its body
  frame is the left optical frame (x right, y down, z forward).
* Each view looks at a random point of the bush from 0.25-1.2 m, azimuth 0-360 deg, elevation -5..60 deg,
  roll +-15 deg, with line of sight to the target (no wall, fence or shrub in between) and clear of branches.
* Per render, light and colours are drawn around the environment's (:mod:`rosebot.sim.randomization`) and
  the camera auto-exposes to a drawn brightness, adds white balance, gamma and noise.

Ground truth
------------
``branch_ids`` is the rendered segmentation (``plant_index * 1000 + branch_id``, here the branch id);
``mask`` is ``branch_ids > 0``; ``depth`` the left z-depth (m, inf = sky); ``disparity = fx * B / depth``
(px, NaN where no surface); ``skeleton3d`` every centreline sample of the plant in the left optical frame
(x, y, z m, radius m, branch id); ``skeleton`` the 2D skeleton of the *visible* branches: the ground-truth
centrelines, projected densely (< 0.5 px steps), kept where the pixel's label is the branch's own and the
rendered depth agrees with the centreline (within its diameter plus a prickle), thinned to one pixel.

Every random choice derives from ``(seed, plant, view)``, so a sample's bytes do not depend on workers or
on interruption: ``make`` resumes by skipping finished samples (each written to a temporary folder and
renamed when whole).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import weakref
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import mujoco
import numpy as np

import rosebot.sim  # noqa: F401  (MUJOCO_GL before anything renders)
from rosebot.sim.sheets import label_colours, tile_sheet
from rosebot.vision.camera import CameraModel, save_camera_json
from rosebot.vision.dataset import SAMPLE_FILES, load_manifest, load_sample, write_rgb
from rosebot.vision.errors import RosebotError

__all__ = [
    "DATASET_ENVIRONMENTS",
    "FORMAT",
    "N_FOLDS",
    "DatasetConfig",
    "DatasetRig",
    "ViewPose",
    "bench_cases",
    "check_dataset",
    "contact_sheet",
    "dataset_rig",
    "environment_preview",
    "make_dataset",
    "render_sample",
    "sample_view",
    "visible_skeleton",
]

FORMAT = "rosebot.dataset/1"
#: The four environments of a default dataset (one fold each).
DATASET_ENVIRONMENTS = ("garden", "brick_wall", "fence", "rose_bed")
N_FOLDS = 4
#: View distances from the look-at point (m), as the paper's close and far views.
DISTANCE_RANGE = (0.25, 1.2)
ELEVATION_RANGE_DEG = (-5.0, 60.0)
ROLL_DEG = 15.0
_PROGRESS = ".progress"
#: Tallest prickle or bud on a branch (m): a visible surface may be this much nearer than the tube's.
_PRICKLE = 0.008
_RIG = "rig"


# -- configuration ------------------------------------------------------------------------------------

def _positive_int(name: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
        raise RosebotError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


@dataclass(frozen=True)
class DatasetConfig:
    """What ``dataset make`` renders: plants x views samples over ``envs``, from ``seed``, at ``width`` x ``height``."""

    plants: int
    views: int
    seed: int = 0
    envs: tuple[str, ...] = DATASET_ENVIRONMENTS
    width: int | None = None
    height: int | None = None
    randomize: bool = True
    distance_range: tuple[float, float] = DISTANCE_RANGE
    cutter: bool = True

    def __post_init__(self) -> None:
        from rosebot.sim.environments import ENVIRONMENTS

        _positive_int("plants", self.plants)
        _positive_int("views", self.views)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise RosebotError(f"seed must be a non-negative integer, got {self.seed!r}")
        envs = tuple(self.envs)
        if not envs:
            raise RosebotError(f"envs must name at least one environment of {sorted(ENVIRONMENTS)}")
        for e in envs:
            if e not in ENVIRONMENTS:
                raise RosebotError(f"envs: {e!r} is not an environment; expected names from {sorted(ENVIRONMENTS)}")
        if len(set(envs)) != len(envs):
            raise RosebotError(f"envs must not repeat a name, got {list(envs)}")
        object.__setattr__(self, "envs", envs)
        if (self.width is None) != (self.height is None):
            raise RosebotError(f"width and height must be given together, got {self.width!r} x {self.height!r}")
        if self.width is not None:
            _positive_int("width", self.width)
            _positive_int("height", self.height)
        try:
            lo, hi = (float(x) for x in self.distance_range)
        except (TypeError, ValueError):
            raise RosebotError(f"distance_range must be (min, max) in metres, got {self.distance_range!r}") from None
        if not (0.15 <= lo < hi <= 3.0):
            raise RosebotError(f"distance_range must satisfy 0.15 <= min < max <= 3.0 m (the tool tip is 0.15 m in "
                               f"front of the camera), got {self.distance_range!r}")
        object.__setattr__(self, "distance_range", (lo, hi))

    @property
    def n_samples(self) -> int:
        """Return the number of samples (plants x views)."""
        return self.plants * self.views

    @property
    def folds(self) -> dict[str, list[str]]:
        """Return {fold index as str: environment names} (folds by environment, at most 4)."""
        n = min(N_FOLDS, len(self.envs))
        return {str(k): [e for j, e in enumerate(self.envs) if j % n == k] for k in range(n)}

    def env_of(self, plant: int) -> str:
        """Return the environment of plant ``plant``."""
        return self.envs[plant % len(self.envs)]

    def fold_of(self, plant: int) -> int:
        """Return the cross-validation fold of plant ``plant`` (its environment's)."""
        return (plant % len(self.envs)) % min(N_FOLDS, len(self.envs))

    def plant_seed(self, plant: int) -> int:
        """Return the seed of plant ``plant``'s generator (``numpy.random.default_rng(plant_seed)``)."""
        return int(np.random.SeedSequence([int(self.seed), int(plant), 0]).generate_state(1)[0])

    def scene_seed(self, plant: int) -> int:
        """Return the seed of plant ``plant``'s scene (environment layout and its yaw)."""
        return int(np.random.SeedSequence([int(self.seed), int(plant), 1]).generate_state(1)[0])

    def view_rng(self, plant: int, view: int) -> np.random.Generator:
        """Return the generator of view ``view`` of plant ``plant`` (pose, light, camera effects)."""
        return np.random.default_rng([int(self.seed), int(plant), int(view), 2])

    def sample_id(self, plant: int, view: int) -> str:
        """Return the id (folder name) of a sample."""
        return f"{plant * self.views + view:06d}"

    def to_dict(self) -> dict:
        """Return the config as a JSON-ready dict."""
        d = asdict(self)
        d["envs"] = list(self.envs)
        d["distance_range"] = list(self.distance_range)
        return d


# -- the rig and the scene ----------------------------------------------------------------------------

@dataclass(frozen=True)
class ViewPose:
    """A view: the left optical frame's 4x4 world pose (m), its look-at target (world m) and parameters."""

    T_world_cam: np.ndarray
    target: np.ndarray
    distance: float
    azimuth_deg: float
    elevation_deg: float
    roll_deg: float
    attempts: int = 1


def _mount_cutter(body, arm_spec) -> np.ndarray:
    """Copy the cutter's geoms (jaws open) onto the rig ``body`` (the left optical frame); return jaw points (N, 3) m.

    Poses come from the arm MJCF compiled at its reference configuration, relative to the left camera's
    optical site; the copies are visual only (no contacts) and keep the arm's colours.
    """
    from rosebot.control.robot_model import CUT_SITE, JAW_JOINT, LEFT_CAMERA_SITE

    m = arm_spec.copy().compile()
    d = mujoco.MjData(m)
    d.qpos[m.jnt_qposadr[m.joint(JAW_JOINT).id]] = 0.0  # the open jaw (rosebot/jaw_open_closed[0])
    mujoco.mj_kinematics(m, d)
    site = m.site(LEFT_CAMERA_SITE).id
    R_s, p_s = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
    root = int(m.site_bodyid[m.site(CUT_SITE).id])

    def in_cutter(b: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = int(m.body_parentid[b])
        return False

    points = [R_s.T @ (d.site_xpos[m.site(CUT_SITE).id] - p_s)]
    for g in range(m.ngeom):
        if not in_cutter(int(m.geom_bodyid[g])):
            continue
        R = R_s.T @ d.geom_xmat[g].reshape(3, 3)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
        geom = body.add_geom()
        geom.name = f"{_RIG}/{m.geom(g).name}"
        geom.type = mujoco.mjtGeom(int(m.geom_type[g]))
        geom.size = m.geom_size[g].tolist()
        geom.pos = (R_s.T @ (d.geom_xpos[g] - p_s)).tolist()
        geom.quat = q.tolist()
        geom.rgba = m.geom_rgba[g].tolist()
        geom.contype = geom.conaffinity = 0
        geom.group = 2
        if geom.pos[2] > 0.0:
            points.append(np.asarray(geom.pos))
    return np.asarray(points)


@dataclass
class DatasetRig:
    """A scene with one plant, the robot hidden and a free stereo rig with the wrist camera's intrinsics."""

    scene: object
    skeleton: object
    T_world_plant: np.ndarray
    renderer: object
    camera: CameraModel
    mocap: int
    points_world: np.ndarray = field(repr=False)
    randomizer: object = None
    #: Points (N, 3) m on the cutter's jaws and neck in the left optical frame (empty without the cutter).
    cutter_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)

    @classmethod
    def build(cls, skeleton, env: str, scene_seed: int, yaw: float, width: int | None = None,
              height: int | None = None, randomize: bool = True, cutter: bool = True) -> DatasetRig:
        """Return the rig for ``skeleton`` placed at PLANT_SITE with ``yaw`` (rad) in environment ``env``.

        ``cutter=True`` mounts the cutter's geometry (jaws open) on the rig where it sits relative to the
        wrist cameras, so the images show the jaws as the robot's own camera does (segmentation label 0).
        """
        from rosebot.control.robot_model import LEFT_CAMERA, RIGHT_CAMERA, arm_mjcf_path
        from rosebot.sim.environments import PLANT_SITE
        from rosebot.sim.plant_mesh import plant_geometry
        from rosebot.sim.plant_skeleton import plant_pose
        from rosebot.sim.randomization import AppearanceRandomizer
        from rosebot.sim.render import Renderer, camera_model
        from rosebot.sim.scene import Scene, build_scene

        position = (PLANT_SITE[0], PLANT_SITE[1], 0.0)
        geometry = plant_geometry(skeleton, position=position, yaw=yaw)
        base = build_scene([geometry], env=env, seed=scene_seed)
        spec = base.spec
        arm = mujoco.MjSpec.from_file(str(arm_mjcf_path()))
        lc, rc = arm.camera(LEFT_CAMERA), arm.camera(RIGHT_CAMERA)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.asarray(lc.quat, dtype=float))
        baseline_vec = R.reshape(3, 3).T @ (np.asarray(rc.pos) - np.asarray(lc.pos))
        body = spec.worldbody.add_body()
        body.name = _RIG
        body.mocap = True
        for name, src, offset in (("left_camera", lc, np.zeros(3)), ("right_camera", rc, baseline_vec)):
            cam = body.add_camera()
            cam.name = f"{_RIG}/{name}"
            cam.pos = offset.tolist()
            cam.quat = list(src.quat)  # MuJoCo camera -> optical frame, exactly as on the arm
            cam.resolution = src.resolution
            cam.sensor_size = src.sensor_size
            cam.focal_pixel = src.focal_pixel
            cam.focal_length = src.focal_length
            cam.principal_pixel = src.principal_pixel
            cam.principal_length = src.principal_length
            cam.fovy = src.fovy
        cutter_points = _mount_cutter(body, arm) if cutter else np.zeros((0, 3))
        model = spec.compile()
        data = mujoco.MjData(model)
        labels = {base.model.geom(i).name: int(base.geom_label[i]) for i in range(base.model.ngeom)}
        geom_label = np.array([labels.get(model.geom(i).name, 0) for i in range(model.ngeom)], dtype=np.int32)
        scene = Scene(spec=spec, model=model, data=data, env=env, plants=[geometry], geom_label=geom_label)
        rig_cam = camera_model(model, f"{_RIG}/left_camera", f"{_RIG}/right_camera")
        arm_cam = camera_model(model)
        if rig_cam != arm_cam:
            raise RosebotError(f"dataset rig camera {rig_cam} differs from the wrist camera {arm_cam}")
        # Hide the robot and its base: transparent (not rendered, no shadow) and out of the ray groups.
        for g in range(model.ngeom):
            body_name = model.body(model.geom_bodyid[g]).name
            if body_name.startswith("arm/") or body_name == "mower":
                model.geom_rgba[g, 3] = 0.0
                model.geom_group[g] = 5
        mujoco.mj_forward(model, data)
        renderer = Renderer(scene, width=width, height=height)
        T = plant_pose(position, yaw)
        pts = skeleton.points()
        world = pts[:, :3] @ T[:3, :3].T + T[:3, 3]
        rand = AppearanceRandomizer(scene, strength=1.0 if randomize else 0.0)
        return cls(scene=scene, skeleton=skeleton, T_world_plant=T, renderer=renderer, camera=renderer.camera,
                   mocap=int(model.body(_RIG).mocapid[0]), points_world=np.column_stack([world, pts[:, 3:]]),
                   randomizer=rand, cutter_points=cutter_points)

    def close(self) -> None:
        """Return None; free the renderer's GL resources."""
        self.renderer.close()

    def set_pose(self, T_world_cam: np.ndarray) -> None:
        """Return None; move the rig so that its left optical frame has the 4x4 world pose ``T_world_cam`` (m)."""
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T_world_cam[:3, :3]).ravel())
        m, d = self.scene.model, self.scene.data
        d.mocap_pos[self.mocap] = T_world_cam[:3, 3]
        d.mocap_quat[self.mocap] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)

    def line_of_sight(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Return True if no scenery (ground, walls, distractors; not the plant) lies between world points a, b."""
        vec = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        dist = float(np.linalg.norm(vec))
        geomid = np.zeros(1, dtype=np.int32)
        groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # group 0: the environment
        hit = mujoco.mj_ray(self.scene.model, self.scene.data, np.asarray(a, dtype=float), vec / dist, groups, 1, -1,
                            geomid)
        return hit < 0 or hit > dist


def _look_at(eye: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def sample_view(rig: DatasetRig, rng: np.random.Generator, max_attempts: int = 40,
                distance_range: tuple[float, float] = DISTANCE_RANGE) -> ViewPose:
    """Return a view pose (left optical frame in the world, m) looking at the bush from ``distance_range`` m."""
    pts = rig.points_world
    last = None
    for attempt in range(1, max_attempts + 1):
        target = pts[int(rng.integers(len(pts))), :3] + rng.normal(0.0, 0.03, 3)
        target[2] = max(target[2], 0.05)
        dist = float(rng.uniform(*distance_range))
        az = float(rng.uniform(0.0, 360.0))
        el = float(rng.uniform(*ELEVATION_RANGE_DEG))
        roll = float(rng.uniform(-ROLL_DEG, ROLL_DEG))
        a, e = np.deg2rad(az), np.deg2rad(el)
        eye = target + dist * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        last = (target, dist, az, el, roll, eye)
        if not (0.04 <= eye[2] <= 1.8):
            continue
        clearance = np.linalg.norm(pts[:, :3] - eye, axis=1) - pts[:, 3]
        if clearance.min() < 0.04 or not rig.line_of_sight(target, eye):
            continue
        T = _look_at(eye, target, np.deg2rad(roll))
        if len(rig.cutter_points):  # the jaws must not sit inside a branch
            jaws = rig.cutter_points @ T[:3, :3].T + T[:3, 3]
            gap = np.linalg.norm(pts[None, :, :3] - jaws[:, None], axis=2) - pts[None, :, 3]
            if gap.min() < 0.01:
                continue
        return ViewPose(T, target, dist, az, el, roll, attempt)
    target, dist, az, el, roll, eye = last  # type: ignore[misc]
    raise RosebotError(f"no clear view found in {max_attempts} attempts (last eye {eye.round(3).tolist()})")


# -- ground truth -------------------------------------------------------------------------------------

def skeleton_in_camera(points_world: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Return the (N, 5) skeleton rows (x, y, z in the left optical frame m, radius m, id) from world rows."""
    T = np.linalg.inv(T_world_cam)
    cam = points_world[:, :3] @ T[:3, :3].T + T[:3, 3]
    return np.column_stack([cam, points_world[:, 3:]])


def visible_skeleton(skeleton_cam: np.ndarray, camera: CameraModel, labels: np.ndarray, depth: np.ndarray,
                     label_offset: int = 0) -> np.ndarray:
    """Return the uint8 {0, 255} image of the visible centrelines: projected, label and depth agreeing, thinned."""
    from skimage.morphology import skeletonize

    h, w = camera.shape
    out = np.zeros((h, w), dtype=bool)
    ids = skeleton_cam[:, 4].astype(np.int64)
    for bid in np.unique(ids):
        rows = skeleton_cam[ids == bid]
        z = rows[:, 2]
        seg = np.flatnonzero((z[:-1] > 0.01) & (z[1:] > 0.01))
        if len(seg) == 0:
            continue
        a, b = rows[seg], rows[seg + 1]
        pa, pb = camera.project(a[:, :3]), camera.project(b[:, :3])
        steps = np.clip(np.ceil(np.linalg.norm(pb - pa, axis=1) / 0.4).astype(int), 1, 4000)
        t = np.concatenate([np.arange(n) / n for n in steps])
        k = np.repeat(np.arange(len(seg)), steps)
        p3 = a[k, :4] + t[:, None] * (b[k, :4] - a[k, :4])
        p3 = np.vstack([p3, b[-1:, :4]])
        uv = camera.project(p3[:, :3])
        u, v = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        u, v, p3 = u[inside], v[inside], p3[inside]
        own = labels[v, u] == bid + label_offset
        d = depth[v, u]
        r = p3[:, 3]
        tol = np.maximum(0.003, 0.01 * p3[:, 2])
        agree = (d >= p3[:, 2] - 2 * r - _PRICKLE - tol) & (d <= p3[:, 2] + tol)
        keep = own & agree
        out[v[keep], u[keep]] = True
    return (skeletonize(out) * 255).astype(np.uint8)


def render_sample(rig: DatasetRig, cfg: DatasetConfig, plant: int, view: int) -> tuple[dict, dict]:
    """Return (arrays, record) of one sample: images and ground truth (see module doc), and its manifest entry."""
    from rosebot.sim.randomization import BRIGHTNESS_RANGE, camera_effects, mean_brightness

    rng = cfg.view_rng(plant, view)
    pose = sample_view(rig, rng, distance_range=cfg.distance_range)
    light = rig.randomizer.apply(rng)
    rig.set_pose(pose.T_world_cam)
    r = rig.renderer
    left, depth = r.rgb(f"{_RIG}/left_camera", depth=True)
    right = r.rgb(f"{_RIG}/right_camera")
    labels = r.segmentation(f"{_RIG}/left_camera")
    env = cfg.env_of(plant)
    if cfg.randomize:
        left, right, fx = camera_effects(left, right, rng, BRIGHTNESS_RANGE.get(env, (70.0, 200.0)))
        effects = asdict(fx)
    else:
        effects = {}
    cam = rig.camera
    sk_cam = skeleton_in_camera(rig.points_world, pose.T_world_cam)
    depth = depth.astype(np.float32)
    arrays = {
        "left": left,
        "right": right,
        "mask": ((labels > 0) * 255).astype(np.uint8),
        "branch_ids": labels.astype(np.uint16),
        "disparity": cam.depth_to_disparity(depth).astype(np.float32),
        "depth": depth,
        "skeleton": visible_skeleton(sk_cam, cam, labels, depth),
        "skeleton3d": sk_cam.astype(np.float32),
        "camera": (cam, pose.T_world_cam),
    }
    sid = cfg.sample_id(plant, view)
    record = {
        "id": sid,
        "env": env,
        "fold": cfg.fold_of(plant),
        "plant": int(plant),
        "plant_seed": cfg.plant_seed(plant),
        "view": int(view),
        "distance_m": round(pose.distance, 6),
        "azimuth_deg": round(pose.azimuth_deg, 4),
        "elevation_deg": round(pose.elevation_deg, 4),
        "roll_deg": round(pose.roll_deg, 4),
        "branch_pixels": int((labels > 0).sum()),
        "files": {k: f"samples/{sid}/{name}" for k, name in SAMPLE_FILES.items()},
        "brightness": round(mean_brightness(left), 4),
        "light": {k: round(v, 6) for k, v in light.items()},
        "camera_effects": {k: (round(v, 6) if isinstance(v, float) else [round(x, 6) for x in v])
                           for k, v in effects.items()},
    }
    return arrays, record


def _write_sample(folder: Path, arrays: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    f = SAMPLE_FILES
    write_rgb(folder / f["left"], arrays["left"])
    write_rgb(folder / f["right"], arrays["right"])
    for key in ("mask", "branch_ids", "skeleton"):
        if not cv2.imwrite(str(folder / f[key]), arrays[key]):
            raise RosebotError(f"could not write {folder / f[key]}")
    for key in ("disparity", "depth", "skeleton3d"):
        np.save(folder / f[key], arrays[key])
    cam, T = arrays["camera"]
    save_camera_json(folder / f["camera"], cam, T)


# -- make -----------------------------------------------------------------------------------------------

def _plant_setup(cfg: DatasetConfig, plant: int):
    from rosebot.sim.plant import generate_plant

    skeleton = generate_plant(np.random.default_rng(cfg.plant_seed(plant)))
    yaw = float(np.random.default_rng([cfg.seed, plant, 3]).uniform(0.0, 2 * np.pi))
    return skeleton, yaw


def dataset_rig(cfg: DatasetConfig, plant: int) -> DatasetRig:
    """Return a new rig rendering plant ``plant`` of ``cfg`` as ``dataset make`` does (close it when done)."""
    skeleton, yaw = _plant_setup(cfg, plant)
    return DatasetRig.build(skeleton, cfg.env_of(plant), cfg.scene_seed(plant), yaw, cfg.width, cfg.height,
                            cfg.randomize, cfg.cutter)


_WORKER: dict = {}


def _worker_rig(cfg: DatasetConfig, plant: int) -> DatasetRig:
    key = (json.dumps(cfg.to_dict(), sort_keys=True), plant)
    if _WORKER.get("key") != key:
        if "rig" in _WORKER:
            _WORKER.pop("rig").close()
        _WORKER["rig"] = dataset_rig(cfg, plant)
        _WORKER["key"] = key
    return _WORKER["rig"]


def _render_task(task: tuple[dict, str, int, list[int]]) -> list[str]:
    """Render and write the samples of one task (config dict, out dir, plant, views); return their ids."""
    cfg_d, out, plant, views = task
    cfg = DatasetConfig(**{**cfg_d, "envs": tuple(cfg_d["envs"])})
    root = Path(out)
    rig = _worker_rig(cfg, plant)
    done = []
    for view in views:
        arrays, record = render_sample(rig, cfg, plant, view)
        sid = record["id"]
        final = root / "samples" / sid
        tmp = root / "samples" / f"{sid}.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        _write_sample(tmp, arrays)
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        _atomic_write(root / _PROGRESS / f"{sid}.json", json.dumps(record, sort_keys=True))
        done.append(sid)
    return done


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _sample_complete(root: Path, sid: str) -> bool:
    folder = root / "samples" / sid
    return (root / _PROGRESS / f"{sid}.json").is_file() and all((folder / n).is_file() for n in SAMPLE_FILES.values())


def make_dataset(out: str | Path, cfg: DatasetConfig, workers: int = 1, progress: bool = True,
                 chunk: int = 8, stop_after: int | None = None) -> dict:
    """Return the manifest after rendering every missing sample of ``cfg`` into ``out`` (resumes a partial run).

    ``stop_after`` (for tests) stops after that many tasks as an interruption would, without a manifest.
    """
    from tqdm import tqdm

    workers = _positive_int("workers", workers)
    chunk = _positive_int("chunk", chunk)
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    params = cfg.to_dict()
    manifest_path = root / "manifest.json"
    if manifest_path.is_file():
        manifest = load_manifest(root)
        if manifest.get("params") != params:
            raise RosebotError(f"{str(root)!r} already holds a dataset made with {manifest.get('params')}; "
                               f"got {params}: use another --out")
        return manifest
    params_path = root / _PROGRESS / "params.json"
    if params_path.is_file():
        old = json.loads(params_path.read_text())
        if old != params:
            raise RosebotError(f"{str(root)!r} holds a partial dataset made with {old}; got {params}: "
                               "use the same arguments to resume, or another --out")
    else:
        _atomic_write(params_path, json.dumps(params, sort_keys=True))

    plants_dir = root / "plants"
    plants_dir.mkdir(exist_ok=True)
    plant_entries = []
    from rosebot.sim.environments import PLANT_SITE

    for i in range(cfg.plants):
        path = plants_dir / f"plant_{i:04d}.json"
        skeleton, yaw = _plant_setup(cfg, i)
        if not path.is_file():
            d = skeleton.to_dict()
            d["placement"] = {"env": cfg.env_of(i), "position": [PLANT_SITE[0], PLANT_SITE[1], 0.0], "yaw": yaw,
                              "frame": "world: plant frame = translate(position) * rotz(yaw)"}
            _atomic_write(path, json.dumps(d, separators=(",", ":")))
        plant_entries.append({"index": i, "env": cfg.env_of(i), "fold": cfg.fold_of(i),
                              "plant_seed": cfg.plant_seed(i), "scene_seed": cfg.scene_seed(i),
                              "skeleton": f"plants/plant_{i:04d}.json", "yaw": yaw,
                              "position": [PLANT_SITE[0], PLANT_SITE[1], 0.0],
                              "height_m": round(skeleton.height, 6), "branches": len(skeleton.branches)})

    tasks = []
    for i in range(cfg.plants):
        todo = [v for v in range(cfg.views) if not _sample_complete(root, cfg.sample_id(i, v))]
        for k in range(0, len(todo), chunk):
            tasks.append((params, str(root), i, todo[k:k + chunk]))
    n_done = cfg.n_samples - sum(len(t[3]) for t in tasks)
    if stop_after is not None:
        tasks = tasks[:stop_after]
    bar = tqdm(total=cfg.n_samples, initial=n_done, desc="dataset", unit="sample", disable=not progress)
    try:
        if workers == 1 or len(tasks) <= 1:
            for t in tasks:
                bar.update(len(_render_task(t)))
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(min(workers, len(tasks))) as pool:
                for ids in pool.imap_unordered(_render_task, tasks):
                    bar.update(len(ids))
    finally:
        bar.close()
        if "rig" in _WORKER:
            _WORKER.pop("rig").close()
            _WORKER.pop("key", None)
    if stop_after is not None:
        return {}

    records = []
    for i in range(cfg.plants):
        for v in range(cfg.views):
            sid = cfg.sample_id(i, v)
            records.append(json.loads((root / _PROGRESS / f"{sid}.json").read_text()))
    camera = None
    if records:
        camera = json.loads((root / records[0]["files"]["camera"]).read_text())
        camera = {k: camera[k] for k in ("width", "height", "fx", "fy", "cx", "cy", "baseline")}
    brightness = {r["id"]: r.pop("brightness") for r in records}
    values = np.array(list(brightness.values()))
    per_env = {}
    for e in cfg.envs:
        b = np.array([brightness[r["id"]] for r in records if r["env"] == e])
        if len(b):
            per_env[e] = {"min": round(float(b.min()), 4), "max": round(float(b.max()), 4),
                          "mean": round(float(b.mean()), 4)}
    manifest = {
        "format": FORMAT,
        "seed": int(cfg.seed),
        "envs": list(cfg.envs),
        "folds": cfg.folds,
        "params": params,
        "camera": camera,
        "camera_rig": ("free-floating dataset rig with the wrist pair's intrinsics and baseline (robot hidden"
                       + (", cutter jaws in view)" if cfg.cutter else ")")),
        "plants": plant_entries,
        "samples": records,
    }
    stats = {
        "brightness": brightness,
        "brightness_min": round(float(values.min()), 4),
        "brightness_max": round(float(values.max()), 4),
        "brightness_mean": round(float(values.mean()), 4),
        "per_env": per_env,
        "samples": len(records),
    }
    _atomic_write(root / "stats.json", json.dumps(stats, indent=1, sort_keys=True))
    _atomic_write(manifest_path, json.dumps(manifest, indent=1, sort_keys=True))
    shutil.rmtree(root / _PROGRESS, ignore_errors=True)
    return manifest


# -- check and show -----------------------------------------------------------------------------------

def _check_sample(root: Path, entry: dict) -> list[str]:
    """Return the problems of one sample (empty when whole)."""
    problems = []
    files = entry.get("files", {})
    for key in SAMPLE_FILES:
        if key not in files:
            problems.append(f"sample {entry.get('id')}: manifest lists no {key!r} file")
        elif not (root / files[key]).is_file():
            problems.append(f"{files[key]}: missing")
    if problems:
        return problems
    try:
        s = load_sample(root, entry)
    except Exception as e:  # noqa: BLE001 - report any unreadable file by name
        return [f"sample {entry['id']}: corrupt ({e})"]
    h, w = s.camera.shape
    checks = [
        ("left", s.left.shape == (h, w, 3)),
        ("right", s.right.shape == (h, w, 3)),
        ("mask", s.mask.shape == (h, w)),
        ("branch_ids", s.branch_ids.shape == (h, w) and np.array_equal(s.branch_ids > 0, s.mask)),
        ("depth", s.depth.shape == (h, w) and s.depth.dtype == np.float32 and not np.isnan(s.depth).any()),
        ("disparity", s.disparity.shape == (h, w) and s.disparity.dtype == np.float32),
        ("skeleton", s.skeleton.shape == (h, w) and not (s.skeleton & ~_dilate(s.mask)).any()),
        ("skeleton3d", s.skeleton3d.ndim == 2 and s.skeleton3d.shape[1] == 5 and np.isfinite(s.skeleton3d).all()),
        ("camera", s.T_world_cam is not None and s.T_world_cam.shape == (4, 4)),
    ]
    for key, ok in checks:
        if not ok:
            problems.append(f"{files[key]}: corrupt (wrong shape, type or content)")
    if not problems:
        want = s.camera.depth_to_disparity(s.depth)
        same = (np.isnan(want) == np.isnan(s.disparity)).all() and np.allclose(
            want[~np.isnan(want)], s.disparity[~np.isnan(want)], rtol=1e-5, atol=1e-4)
        if not same:
            problems.append(f"{files['disparity']}: corrupt (disagrees with fx*B/depth)")
    return problems


def _dilate(mask: np.ndarray) -> np.ndarray:
    return cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def check_dataset(root: str | Path, progress: bool = True) -> list[str]:
    """Return every problem of the dataset at ``root`` (missing or corrupt files, named); empty when whole."""
    from tqdm import tqdm

    root = Path(root)
    try:
        manifest = load_manifest(root)
    except (RosebotError, json.JSONDecodeError) as e:
        return [f"manifest.json: {e}"]
    problems = []
    if manifest.get("format") != FORMAT:
        problems.append(f"manifest.json: format is {manifest.get('format')!r}, expected {FORMAT!r}")
    samples = manifest.get("samples", [])
    stats_path = root / "stats.json"
    brightness: dict = {}
    if not stats_path.is_file():
        problems.append("stats.json: missing")
    else:
        try:
            brightness = json.loads(stats_path.read_text()).get("brightness", {})
        except json.JSONDecodeError as e:
            problems.append(f"stats.json: corrupt ({e})")
    for p in manifest.get("plants", []):
        if not (root / p["skeleton"]).is_file():
            problems.append(f"{p['skeleton']}: missing")
    envs = set(manifest.get("envs", []))
    for entry in tqdm(samples, desc="check", unit="sample", disable=not progress):
        if entry.get("env") not in envs:
            problems.append(f"sample {entry.get('id')}: env {entry.get('env')!r} not in the manifest's envs")
        if brightness and entry.get("id") not in brightness:
            problems.append(f"stats.json: no brightness for sample {entry.get('id')}")
        problems.extend(_check_sample(root, entry))
    return problems


def contact_sheet(root: str | Path, index: int, tile_width: int = 360) -> np.ndarray:
    """Return an RGB contact sheet of sample ``index``: image, right, mask, branch ids, disparity, skeletons."""
    root = Path(root)
    manifest = load_manifest(root)
    samples = manifest["samples"]
    if not isinstance(index, int) or not (0 <= index < len(samples)):
        raise RosebotError(f"index must be in [0, {len(samples) - 1}], got {index!r}")
    entry = samples[index]
    s = load_sample(root, entry)
    h, w = s.camera.shape
    th = int(round(tile_width * h / w))
    overlay = s.left.copy()
    overlay[s.mask] = (0.4 * overlay[s.mask] + 0.6 * np.array([255, 40, 40])).astype(np.uint8)
    disp = s.disparity.copy()
    finite = np.isfinite(disp)
    dv = np.zeros((h, w), np.uint8)
    if finite.any():
        lo, hi = np.percentile(disp[finite], [1, 99])
        dv[finite] = np.clip((disp[finite] - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    dcol = cv2.cvtColor(cv2.applyColorMap(dv, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    dcol[~finite] = 0
    skel = (s.left * 0.35).astype(np.uint8)
    skel[_dilate(s.skeleton)] = (255, 255, 255)
    pts = s.skeleton3d
    front = pts[:, 2] > 0.01
    if front.any():
        uv = s.camera.project(pts[front, :3].astype(np.float64))
        for u, v in np.round(uv).astype(int)[:: max(1, front.sum() // 3000)]:
            if 0 <= u < w and 0 <= v < h:
                skel[v, u] = (255, 200, 0) if not s.mask[v, u] else skel[v, u]
    tiles = [(s.left, "left"), (s.right, "right"), (overlay, "branch mask"),
             (label_colours(s.branch_ids), "branch ids"), (dcol, "disparity"),
             (skel, "skeleton (white: visible 2D, orange: hidden 3D)")]
    sheet = tile_sheet(tiles, tile_width, th)
    title = np.zeros((24, sheet.shape[1], 3), np.uint8)
    caption = (f"sample {entry['id']}  env {entry['env']}  fold {entry['fold']}  plant {entry['plant']}  "
               f"view {entry['view']}  distance {entry.get('distance_m', 0):.2f} m")
    cv2.putText(title, caption, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([title, sheet])


def environment_preview(env: str, seed: int = 0, distance: float = 1.0, azimuth_deg: float = 200.0,
                        elevation_deg: float = 20.0, width: int = 480, height: int = 320) -> np.ndarray:
    """Return an RGB preview (wrist camera model, robot hidden, no sensor noise) of a bush in ``env``."""
    from rosebot.sim.plant import generate_plant
    from rosebot.sim.randomization import BRIGHTNESS_RANGE, camera_effects

    skeleton = generate_plant(np.random.default_rng(seed))
    rig = DatasetRig.build(skeleton, env, seed, 0.0, width, height, randomize=False)
    try:
        pts = rig.points_world
        target = np.array([*pts[:, :2].mean(axis=0), 0.5 * skeleton.height])
        a, e = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
        eye = target + distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        rig.set_pose(_look_at(eye, target, 0.0))
        img = rig.renderer.rgb(f"{_RIG}/left_camera")
        lo, hi = BRIGHTNESS_RANGE.get(env, (70.0, 200.0))
        mid = 0.5 * (lo + hi)
        out, _, _ = camera_effects(img, img, np.random.default_rng(seed), (mid, mid), strength=0.0)
        return out
    finally:
        rig.close()


# -- bench --------------------------------------------------------------------------------------------

def bench_cases() -> list[tuple[str, Callable[[], object]]]:
    """Return the bench rows ``plant.generate`` (skeleton), ``plant.mesh`` and ``dataset.sample`` (720x480)."""
    from rosebot.sim.plant import generate_plant
    from rosebot.sim.plant_mesh import plant_geometry

    counter = iter(range(10**9))

    def generate() -> object:
        return generate_plant(np.random.default_rng(next(counter) % 36))

    skeleton = generate_plant(np.random.default_rng(0))

    def mesh() -> object:
        return plant_geometry(skeleton)

    cfg = DatasetConfig(plants=1, views=10**6, seed=0)
    rig = DatasetRig.build(skeleton, cfg.env_of(0), cfg.scene_seed(0), 0.0)
    tmp = Path(tempfile.mkdtemp(prefix="rosebot-bench-"))
    views = iter(range(10**9))

    def sample() -> object:
        arrays, record = render_sample(rig, cfg, 0, next(views))
        _write_sample(tmp / "s", arrays)
        return record

    weakref.finalize(sample, shutil.rmtree, tmp, True)
    weakref.finalize(sample, rig.close)

    return [("plant.generate", generate), ("plant.mesh", mesh), ("dataset.sample", sample)]
