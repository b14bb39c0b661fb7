"""The dataset rig: one bush in its environment, the robot hidden, a free stereo rig with the wrist camera's
intrinsics and the cutter's jaws, and the views it is moved to."""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from rosebot.sim.datasets.config import DISTANCE_RANGE, ELEVATION_RANGE_DEG, ROLL_DEG, DatasetConfig, plant_setup
from rosebot.sim.errors import SimError
from rosebot.vision.camera import CameraModel

__all__ = ["RIG", "DatasetRig", "ViewPose", "dataset_rig", "look_at", "sample_view"]

#: Name of the rig body; its cameras are ``rig/left_camera`` and ``rig/right_camera``.
RIG = "rig"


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
    from rosebot.control.frames import CUT_SITE, JAW_JOINT, LEFT_CAMERA_SITE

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
        geom.name = f"{RIG}/{m.geom(g).name}"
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
    #: Centreline samples (N, 4) of the environment's neighbouring bushes: x, y, z (world, m), radius (m).
    neighbour_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)), repr=False)

    @classmethod
    def build(cls, skeleton, env: str, scene_seed: int, yaw: float, width: int | None = None,
              height: int | None = None, randomize: bool = True, cutter: bool = True, msaa: int = 0) -> DatasetRig:
        """Return the rig for ``skeleton`` placed at PLANT_SITE with ``yaw`` (rad) in environment ``env``.

        ``cutter=True`` mounts the cutter's geometry (jaws open) on the rig where it sits relative to the
        wrist cameras, so the images show the jaws as the robot's own camera does (segmentation label 0).
        """
        from rosebot.control.frames import LEFT_CAMERA, LEFT_CAMERA_SITE, RIGHT_CAMERA, arm_mjcf_path
        from rosebot.sim.render.randomization import AppearanceRandomizer
        from rosebot.sim.render.renderer import Renderer, camera_model
        from rosebot.sim.world.environments import PLANT_SITE
        from rosebot.sim.world.plant_mesh import plant_geometry
        from rosebot.sim.world.plant_skeleton import plant_pose
        from rosebot.sim.world.scene import Scene, build_scene

        position = (PLANT_SITE[0], PLANT_SITE[1], 0.0)
        geometry = plant_geometry(skeleton, position=position, yaw=yaw)
        base = build_scene([geometry], env=env, seed=scene_seed)
        spec = base.spec
        arm = mujoco.MjSpec.from_file(str(arm_mjcf_path()))
        lc, rc = arm.camera(LEFT_CAMERA), arm.camera(RIGHT_CAMERA)
        # The rig body is the left optical frame: the cameras keep their pose relative to the optical site.
        site_q = np.asarray(arm.site(LEFT_CAMERA_SITE).quat, dtype=float)
        site_q /= np.linalg.norm(site_q)
        R, site_inv, cam_q = np.zeros(9), np.zeros(4), np.zeros(4)
        mujoco.mju_quat2Mat(R, site_q)
        baseline_vec = R.reshape(3, 3).T @ (np.asarray(rc.pos) - np.asarray(lc.pos))
        mujoco.mju_negQuat(site_inv, site_q)
        mujoco.mju_mulQuat(cam_q, site_inv, np.asarray(lc.quat, dtype=float) / np.linalg.norm(lc.quat))
        body = spec.worldbody.add_body()
        body.name = RIG
        body.mocap = True
        for name, src, offset in (("left_camera", lc, np.zeros(3)), ("right_camera", rc, baseline_vec)):
            cam = body.add_camera()
            cam.name = f"{RIG}/{name}"
            cam.pos = offset.tolist()
            cam.quat = cam_q.tolist()  # MuJoCo camera -> optical frame, exactly as on the arm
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
        scene = Scene(spec=spec, model=model, data=data, env=env, plants=[geometry], geom_label=geom_label,
                      neighbours=base.neighbours)
        rig_cam = camera_model(model, f"{RIG}/left_camera", f"{RIG}/right_camera")
        arm_cam = camera_model(model)
        if rig_cam != arm_cam:
            raise SimError(f"dataset rig camera {rig_cam} differs from the wrist camera {arm_cam}")
        # Hide the robot and its base: transparent (not rendered, no shadow) and out of the ray groups.
        for g in range(model.ngeom):
            body_name = model.body(model.geom_bodyid[g]).name
            if body_name.startswith("arm/") or body_name == "mower":
                model.geom_rgba[g, 3] = 0.0
                model.geom_group[g] = 5
        mujoco.mj_forward(model, data)
        renderer = Renderer(scene, width=width, height=height, msaa=msaa)
        T = plant_pose(position, yaw)
        pts = skeleton.points()
        world = pts[:, :3] @ T[:3, :3].T + T[:3, 3]
        rand = AppearanceRandomizer(scene, strength=1.0 if randomize else 0.0)
        others = [np.zeros((0, 4))]
        for nb in base.neighbours:
            Tn = plant_pose(nb.position, nb.yaw)
            q = nb.skeleton.points()
            others.append(np.column_stack([q[:, :3] @ Tn[:3, :3].T + Tn[:3, 3], q[:, 3]]))
        return cls(scene=scene, skeleton=skeleton, T_world_plant=T, renderer=renderer, camera=renderer.camera,
                   mocap=int(model.body(RIG).mocapid[0]), points_world=np.column_stack([world, pts[:, 3:]]),
                   randomizer=rand, cutter_points=cutter_points, neighbour_points=np.vstack(others))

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


def look_at(eye: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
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
        nb = rig.neighbour_points  # not inside a neighbouring bush either (its leaves reach ~10 cm out)
        if len(nb) and (np.linalg.norm(nb[:, :3] - eye, axis=1) - nb[:, 3]).min() < 0.1:
            continue
        T = look_at(eye, target, np.deg2rad(roll))
        if len(rig.cutter_points):  # the jaws must not sit inside a branch
            jaws = rig.cutter_points @ T[:3, :3].T + T[:3, 3]
            gap = np.linalg.norm(pts[None, :, :3] - jaws[:, None], axis=2) - pts[None, :, 3]
            if gap.min() < 0.01:
                continue
        return ViewPose(T, target, dist, az, el, roll, attempt)
    target, dist, az, el, roll, eye = last  # type: ignore[misc]
    raise SimError(f"no clear view found in {max_attempts} attempts (last eye {eye.round(3).tolist()})")



def dataset_rig(cfg: DatasetConfig, plant: int) -> DatasetRig:
    """Return a new rig rendering plant ``plant`` of ``cfg`` as ``dataset make`` does (close it when done)."""
    skeleton, yaw = plant_setup(cfg, plant)
    return DatasetRig.build(skeleton, cfg.env_of(plant), cfg.scene_seed(plant), yaw, cfg.width, cfg.height,
                            cfg.randomize, cfg.cutter, cfg.msaa)

