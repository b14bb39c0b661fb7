"""The ground-truth cutting run: ``rosebot cut --seed S --cuts N --out DIR``.

Builds the seeded bush, picks cut points on it from the ground-truth skeleton (no vision), and cuts them
one after another with the whole control stack: cut-pose IK -> collision-checked trajectory -> tracking at
the control rate in MuJoCo -> jaws closing -> severing. Writes ``DIR/report.json`` (the contract below),
``DIR/cut_log.json`` (per-cut details: IK, tracking per segment, rejected candidates) and ``DIR/cut.mp4``
from an outside camera.

report.json: ``summary`` {cuts_attempted, cuts_within_tolerance, cut_success_rate, mean_lateral_error_m,
ik_failures, collisions, wall_s, sim_s} and ``cuts`` [{branch_id, target_m, lateral_error_m, along_error_m,
within_tolerance, severed_branch_id}]. ``target_m`` is the cut point in the world frame (m). A cut
succeeds when the branch it aimed at is the one severed. ``ik_failures`` counts candidate cut points whose
cut pose had no valid IK solution for any approach direction tried; ``collisions`` counts executed cuts
whose tracked joint trajectory brought the arm or cutter into contact (no margin) with the ground, the
mower, itself or a branch other than the one being cut (``rosebot.control.collision`` on the logged
joint angles, every 5th control step). Planning keeps ``collision_margin_m`` of clearance.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rosebot.control.accuracy import cut_error
from rosebot.control.collision import CUTTER_JAW_GEOMS, CollisionWorld
from rosebot.control.ik import CutTarget, Unreachable
from rosebot.control.planner import PlanOptions, plan_cut
from rosebot.control.robot import Robot
from rosebot.sim.errors import SimError
from rosebot.sim.robot.execution import execute_plan
from rosebot.sim.robot.obstacles import branch_obstacle_name, plant_obstacles, scene_obstacles
from rosebot.sim.robot.severing import PlantCutter
from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT
from rosebot.sim.world.plant_skeleton import DETACHED, PlantSkeleton, plant_pose
from rosebot.sim.world.scene import HOME_Q, Scene

__all__ = ["CutCandidate", "CutRunConfig", "VideoRecorder", "approach_directions", "cut_candidates", "run_cuts"]

SUMMARY_KEYS = ("cuts_attempted", "cuts_within_tolerance", "cut_success_rate", "mean_lateral_error_m",
                "ik_failures", "collisions", "wall_s", "sim_s")
CUT_KEYS = ("branch_id", "target_m", "lateral_error_m", "along_error_m", "within_tolerance", "severed_branch_id")


@dataclass(frozen=True)
class CutCandidate:
    """A cut point on a plant's branch: arc length s (m), point and unit tangent (world frame), diameter (m)."""

    plant_index: int
    branch_id: int
    s: float
    point_world: np.ndarray
    tangent_world: np.ndarray
    diameter_m: float

    def __post_init__(self) -> None:
        for name in ("point_world", "tangent_world"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise SimError(f"CutCandidate.{name} must be a finite 3-vector, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if not (self.s >= 0 and self.diameter_m > 0):
            raise SimError(f"CutCandidate.s must be >= 0 and diameter_m > 0 (m), got {self.s}, {self.diameter_m}")


@dataclass(frozen=True)
class CutRunConfig:
    """Settings of a cutting run: seed, cuts, video size (px) and rate (fps), clearances (m), margins (m)."""

    seed: int = 0
    cuts: int = 3
    env: str = DEFAULT_ENVIRONMENT
    width: int = 640
    height: int = 360
    fps: float = 25.0
    video: bool = True
    min_tolerance_m: float = 0.0015
    clearance_m: float = 0.03
    end_clearance_m: float = 0.03
    min_height_m: float = 0.20
    collision_margin_m: float = 0.005
    max_attempts_per_cut: int = 12

    def __post_init__(self) -> None:
        if int(self.cuts) < 1:
            raise SimError(f"cuts must be >= 1, got {self.cuts}")
        if self.video and (int(self.width) < 16 or int(self.height) < 16 or int(self.width) % 8
                           or int(self.height) % 8 or not self.fps > 0):
            raise SimError(f"video needs width and height multiples of 8 px (>= 16) and fps > 0, got "
                               f"{self.width}x{self.height} at {self.fps} fps")
        for name in ("min_tolerance_m", "clearance_m", "end_clearance_m", "collision_margin_m"):
            if not getattr(self, name) >= 0:
                raise SimError(f"{name} must be >= 0 (m), got {getattr(self, name)}")
        if int(self.max_attempts_per_cut) < 1:
            raise SimError(f"max_attempts_per_cut must be >= 1, got {self.max_attempts_per_cut}")


def cut_candidates(skeleton: PlantSkeleton, T_world_plant: np.ndarray, plant_index: int, jaw_opening_m: float,
                   config: CutRunConfig, step_m: float = 0.02) -> list[CutCandidate]:
    """Return the cut points (world frame) of ``skeleton`` every ``step_m`` along its branches that a clean cut needs.

    Kept: the branch fits the jaws with ``min_tolerance_m`` to spare, the point lies ``end_clearance_m``
    from the branch's ends and from where children start, ``clearance_m`` from every other branch, and
    ``min_height_m`` above the ground.
    """
    R, p0 = T_world_plant[:3, :3], T_world_plant[:3, 3]
    out: list[CutCandidate] = []
    attached = [b for b in skeleton.branches if b.parent != DETACHED]
    for b in attached:
        child_s = [c.attach_s for c in skeleton.children(b.id)]
        for s in np.arange(config.end_clearance_m, b.length - config.end_clearance_m, step_m):
            if any(abs(s - cs) < config.end_clearance_m for cs in child_s):
                continue
            p, r = b.point_at(float(s))
            if (jaw_opening_m - 2 * r) / 2 < config.min_tolerance_m:
                continue
            world = R @ p + p0
            if world[2] < config.min_height_m:
                continue
            near = any(other.id != b.id and other.project(p)[1] < config.clearance_m for other in attached)
            if near:
                continue
            out.append(CutCandidate(plant_index, int(b.id), float(s), world, R @ b.tangent_at(float(s)), 2 * r))
    return out


class VideoRecorder:
    """A step hook that renders the scene from an outside camera every 1/fps s into an mp4 (imageio-ffmpeg)."""

    def __init__(self, path: Path, scene: Scene, cutter: PlantCutter, width: int, height: int, fps: float,
                 lookat=(0.4, 0.0, 0.4), distance: float = 1.4, azimuth: float = 100.0,
                 elevation: float = -12.0) -> None:
        import imageio.v2 as imageio

        from rosebot.sim.render.renderer import Renderer

        self._Renderer = Renderer
        self.scene, self.cutter = scene, cutter
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.view = dict(lookat=lookat, distance=distance, azimuth=azimuth, elevation=elevation)
        self._writer = imageio.get_writer(str(path), fps=self.fps, codec="libx264", quality=7,
                                          macro_block_size=8, ffmpeg_log_level="error")
        self._renderer = Renderer(scene, width=self.width, height=self.height)
        self._version = cutter.version
        self._t_last = -np.inf
        self._t_offset = 0.0
        self.frames = 0

    def set_time_offset(self, t_offset: float) -> None:
        """Return None; plan times of the next execution start at run time ``t_offset`` (s)."""
        self._t_offset = float(t_offset)

    def __call__(self, scene: Scene, t: float) -> None:
        """Return None; as a step hook, append a frame when 1/fps s of simulated time has passed."""
        t_run = self._t_offset + t
        if t_run - self._t_last < 1.0 / self.fps - 1e-9:
            return
        self._t_last = t_run
        if self.cutter.version != self._version:
            self._renderer.close()
            self._renderer = self._Renderer(self.scene, width=self.width, height=self.height)
            self._version = self.cutter.version
        self._writer.append_data(self._renderer.view(**self.view))
        self.frames += 1

    def close(self) -> None:
        """Return None; finish the mp4 and free the renderer."""
        self._writer.close()
        self._renderer.close()


def _world_for(robot: Robot, scene: Scene, skeletons: list[PlantSkeleton], margin: float) -> CollisionWorld:
    obstacles = scene_obstacles(scene)
    for i, sk in enumerate(skeletons):
        p = scene.plants[i]
        obstacles += plant_obstacles(sk, plant_pose(p.position, p.yaw), scene.T_world_base, i)
    return CollisionWorld(robot, obstacles, margin=margin)


def approach_directions(point: np.ndarray, tangent: np.ndarray, shoulder: np.ndarray,
                        plant_axis: np.ndarray) -> list[np.ndarray]:
    """Return unit approach directions (world) to try for a cut at ``point``, best guess first.

    From the shoulder towards the point; from outside the bush towards its vertical axis through
    ``plant_axis``; from above. Directions within 15 deg of the branch tangent, or within 30 deg of one
    already listed, are left out.
    """
    radial = point - plant_axis
    radial[2] = 0.0
    out: list[np.ndarray] = []
    for d in (point - shoulder, -radial, np.array([0.0, 0.0, -1.0])):
        n = float(np.linalg.norm(d))
        if n < 1e-6:
            continue
        d = d / n
        if np.linalg.norm(d - np.dot(d, tangent) * tangent) < 0.26:
            continue
        if any(np.dot(d, e) > np.cos(np.pi / 6) for e in out):
            continue
        out.append(d)
    return out


def _still_there(skeleton: PlantSkeleton, c: CutCandidate, T_world_plant: np.ndarray, clearance: float) -> bool:
    if c.branch_id not in skeleton.ids:
        return False
    b = skeleton.branch(c.branch_id)
    if b.parent == DETACHED:
        return False
    p = (np.linalg.inv(T_world_plant) @ np.append(c.point_world, 1.0))[:3]
    s, dist = b.project(p)
    return dist < 1e-6 and s < b.length - clearance


def run_cuts(config: CutRunConfig, out: Path | None = None, log=print) -> dict:
    """Return the report dict (see the module docstring) of a ground-truth cutting run; write it under ``out``."""
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_mesh import plant_geometry
    from rosebot.sim.world.scene import build_scene

    t_start = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    skeleton = generate_plant(np.random.default_rng(config.seed))
    geometry = plant_geometry(skeleton)
    scene = build_scene([geometry], env=config.env, seed=config.seed)
    robot = Robot()
    cutter = PlantCutter(scene, [skeleton])
    T_wp = plant_pose(geometry.position, geometry.yaw)
    T_bw = np.linalg.inv(scene.T_world_base)
    shoulder_world = (scene.T_world_base @ robot.fk(HOME_Q, "shoulder_link"))[:3, 3]  # on the pan axis
    candidates = cut_candidates(skeleton, T_wp, 0, robot.cutter.jaw_opening_m, config)
    order = rng.permutation(len(candidates))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    recorder = None
    if config.video and out is not None:
        recorder = VideoRecorder(out / "cut.mp4", scene, cutter, config.width, config.height, config.fps)
    hooks = [cutter] + ([recorder] if recorder else [])
    options = PlanOptions()
    q = HOME_Q.copy()
    sim_s = 0.0
    cuts: list[dict] = []
    details: list[dict] = []
    ik_failures = plan_failures = collisions = 0
    used_branches: set[int] = set()
    attempts = 0
    log(f"rosebot cut: seed {config.seed}, {len(skeleton.branches)} branches, {len(candidates)} candidate points")
    try:
        for k in order:
            if len(cuts) >= config.cuts or attempts >= config.max_attempts_per_cut * config.cuts:
                break
            c = candidates[k]
            if c.branch_id in used_branches or not _still_there(cutter.skeletons[0], c, T_wp, config.end_clearance_m):
                continue
            attempts += 1
            world = _world_for(robot, scene, cutter.skeletons, config.collision_margin_m)
            point_b = T_bw[:3, :3] @ c.point_world + T_bw[:3, 3]
            obstacle = branch_obstacle_name(0, c.branch_id)
            plan = Unreachable("no approach direction clears the branch tangent")
            for a in approach_directions(c.point_world, c.tangent_world, shoulder_world, T_wp[:3, 3]):
                target = CutTarget(point_b, T_bw[:3, :3] @ c.tangent_world, T_bw[:3, :3] @ a, c.diameter_m,
                                   c.branch_id)
                found = plan_cut(robot, target, q, rng, world, obstacle, options, via=(HOME_Q,))
                if not isinstance(found, Unreachable) or plan.stage == "ik":
                    plan = found  # keep the most advanced failure: a planning one beats an IK one
                if not isinstance(plan, Unreachable):
                    break
            if isinstance(plan, Unreachable):
                if plan.stage == "ik":
                    ik_failures += 1
                else:
                    plan_failures += 1
                details.append({"branch_id": c.branch_id, "s_m": c.s, "planned": False, "stage": plan.stage,
                                "reason": plan.reason})
                continue
            branch_before = cutter.skeletons[0].branch(c.branch_id)
            n_events = len(cutter.events)
            if recorder:
                recorder.set_time_offset(sim_s)
            report = execute_plan(scene, plan.plan, robot, hooks)
            sim_s += report.sim_s
            q = report.q_final
            events = cutter.events[n_events:]
            closing = events[0] if events else None
            target_plant = (np.linalg.inv(T_wp) @ np.append(c.point_world, 1.0))[:3]
            if closing is not None:
                centre_plant = (np.linalg.inv(T_wp) @ np.append(closing.jaw_centre, 1.0))[:3]
                err = cut_error(centre_plant, branch_before.points, branch_before.radii, target_plant,
                                robot.cutter.jaw_opening_m)
                lateral, along, within = err.lateral_m, err.along_m, err.within_tolerance
                severed = closing.severed_branch_id
            else:  # the jaws never reached their closed angle: no cut to measure
                lateral, along, within, severed = None, None, False, None
            contact = CollisionWorld(robot, world.obstacles, margin=0.0,
                                     allowed=[(g, obstacle) for g in CUTTER_JAW_GEOMS])
            hits = contact.check_path(report.q_log[::5])
            collisions += bool(hits)
            used_branches.add(c.branch_id)
            cuts.append({"branch_id": c.branch_id, "target_m": [float(x) for x in c.point_world],
                         "lateral_error_m": lateral, "along_error_m": along, "within_tolerance": bool(within),
                         "severed_branch_id": severed})
            details.append({
                "branch_id": c.branch_id, "s_m": c.s, "planned": True, "diameter_m": c.diameter_m,
                "ik": {"q": plan.q_cut.tolist(), "roll_rad": plan.ik.roll_rad, "tangent_sign": plan.ik.tangent_sign,
                       "position_error_m": plan.ik.position_error_m, "rotation_error_rad": plan.ik.rotation_error_rad},
                "rejected_candidates": list(plan.rejected),
                "events": [{"time_s": e.time_s, "outcome": e.outcome, "branch_id": e.branch_id,
                            "lateral_m": e.lateral_m, "detached_ids": list(e.detached_ids)} for e in events],
                "tracking": [s.to_dict() for s in report.segments],
                "collisions": [str(h) for _, h in hits],
            })
            measured = f"lateral {lateral * 1e3:.3f} mm along {along * 1e3:.3f} mm" if closing else "no closing"
            log(f"  cut {len(cuts)}: branch {c.branch_id} {measured} {'ok' if within else 'OUT'} severed={severed} "
                f"track max {report.max_position_error_m * 1e3:.3f} mm")
    finally:
        if recorder:
            recorder.close()
    n = len(cuts)
    within = sum(c["within_tolerance"] for c in cuts)
    success = sum(c["severed_branch_id"] == c["branch_id"] for c in cuts)
    laterals = [c["lateral_error_m"] for c in cuts if c["lateral_error_m"] is not None]
    summary = {
        "cuts_attempted": n,
        "cuts_within_tolerance": int(within),
        "cut_success_rate": float(success / n) if n else 0.0,
        "mean_lateral_error_m": float(np.mean(laterals)) if laterals else None,
        "ik_failures": int(ik_failures),
        "collisions": int(collisions),
        "wall_s": float(time.perf_counter() - t_start),
        "sim_s": float(sim_s),
    }
    result = {"summary": summary, "cuts": cuts}
    if out is not None:
        (out / "report.json").write_text(json.dumps(result, indent=2))
        (out / "cut_log.json").write_text(json.dumps({
            "seed": config.seed, "frame": "world (m)", "candidates": len(candidates),
            "plan_failures": plan_failures, "cuts": details,
            "ground_truth_cuts": cutter.skeletons[0].params.get("cuts", []),
            "video_frames": recorder.frames if recorder else 0}, indent=2))
    if n < config.cuts:
        log(f"rosebot cut: only {n} of {config.cuts} cuts could be planned")
    return result
