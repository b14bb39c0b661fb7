"""The close look that cuts: the arm's motions and captures round one cut, localised by vision's stages.

From the cut plan's view pose (about 0.27 m in front of the estimated cut point), the close look

1. **finds** the branch in that first stereo pair, within the survey's own uncertainty of the estimate
   (:func:`rosebot.vision.close_look.find_branch`); when it does not show it (a leaf or a flower in the way),
   it looks again from ``look_again_rad`` round the branch either side;
2. **turns the baseline across the branch**: every further view is rolled about its line of sight so that the
   branch runs down the image, at right angles to the stereo baseline (``roll``; off: image down is world
   down, as the survey looks);
3. **widens the baseline by moving**: two views orbit the branch axis by ``sweep_rad`` either side at
   ``sweep_distance_m`` (a few centimetres sideways), their poses from forward kinematics of the measured
   joint angles;
4. **measures close**: a last view at the cutting range, from the pre-cut pose of the cut planned to the
   axis found (0.20 m; or ``close_distance_m`` in front of it without a planner);
5. **fits** the axis to every view's image lines (:func:`rosebot.vision.close_look.localise_segment`): cut
   point, tangent and diameter with their uncertainty.

Each further view is a collision-checked move on the plant model; one the arm cannot reach is skipped and
said so. The motions stop once ``max_sim_s`` of simulated time is spent. The masks are the segmenter's on both
eyes, or the rendered labels with ``oracle_mask`` (to separate the network's share of the error from the
geometry's). Frames: world, metres, seconds of simulated time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from rosebot.control.frames import LEFT_CAMERA, LEFT_CAMERA_SITE, RIGHT_CAMERA
from rosebot.control.ik import Unreachable
from rosebot.control.segments import Plan
from rosebot.control.view_ik import solve_view_ik
from rosebot.sim.errors import SimError
from rosebot.sim.world.scene import ARM_PREFIX
from rosebot.vision.close_look import STAGES, BranchEstimate, LocalisedSegment, LookView, localise_segment

__all__ = ["CloseLook", "CloseLookConfig", "CloseLookPhysics", "close_look", "orbit_eye"]


class CloseLookPhysics(SimError):
    """The physics failed while the arm moved for the close look (the episode's instability, not bad input)."""


@dataclass(frozen=True)
class CloseLookConfig:
    """The close look's settings: stages on, sweep angle (rad) and ranges (m), sim-time budget (s), masks."""

    stages: frozenset = STAGES
    roll: bool = True
    sweep_rad: float = float(np.deg2rad(7.0))
    sweep_distance_m: float = 0.25
    close_distance_m: float = 0.20
    max_sim_s: float = 3.0
    oracle_mask: bool = False
    ik_seeds: int = 4
    #: When the first view does not show the branch, look again from this far round the branch either side (rad).
    look_again_rad: float = float(np.deg2rad(20.0))
    #: The segmenter runs on a window of this size (network px, width x height) about the branch in each eye;
    #: None: the whole image.
    segment_window: tuple[int, int] | None = (352, 256)

    def __post_init__(self) -> None:
        bad = set(self.stages) - STAGES
        if bad:
            raise SimError(f"CloseLookConfig.stages has unknown names {sorted(bad)}; expected some of {sorted(STAGES)}")
        object.__setattr__(self, "stages", frozenset(self.stages))
        if not (0.0 <= self.sweep_rad <= np.pi / 4):
            raise SimError(f"CloseLookConfig.sweep_rad must be in [0, pi/4] (rad), got {self.sweep_rad}")
        for name in ("sweep_distance_m", "close_distance_m", "max_sim_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise SimError(f"CloseLookConfig.{name} must be positive, got {v!r}")
        if self.close_distance_m < 0.17:
            raise SimError(f"CloseLookConfig.close_distance_m must be >= 0.17 m (the jaws reach 0.15-0.16 m in front "
                           f"of the camera), got {self.close_distance_m}")

    def to_dict(self) -> dict:
        """Return the settings as a JSON-ready dict."""
        return {"stages": sorted(self.stages), "roll": self.roll, "sweep_rad": self.sweep_rad,
                "sweep_distance_m": self.sweep_distance_m, "close_distance_m": self.close_distance_m,
                "max_sim_s": self.max_sim_s, "oracle_mask": self.oracle_mask, "ik_seeds": self.ik_seeds,
                "look_again_rad": self.look_again_rad,
                "segment_window": None if self.segment_window is None else list(self.segment_window)}


@dataclass(frozen=True)
class CloseLook:
    """What a close look did and found: the result (world frame), its views, the notes on each, costs (s)."""

    result: LocalisedSegment
    views: tuple[LookView, ...]
    notes: tuple[dict, ...]
    skipped: tuple[str, ...]
    sim_s: float
    wall_s: float
    segment_s: float = 0.0
    estimate: BranchEstimate | None = None
    #: With a ``precut`` planner: the rest of the cut planned to the axis found, from the pre-cut pose where the
    #: last view was taken (its first segment is the approach); None otherwise.
    plan: object = None
    #: CPU seconds of this process during the look (the wall time's share that is not waiting on a loaded CPU).
    cpu_s: float = 0.0
    #: The index of the view taken from the pre-cut pose, or None when there was none.
    precut_view: int | None = None

    def to_dict(self) -> dict:
        """Return the look as a JSON-ready dict (no images)."""
        return {"result": self.result.to_dict(), "views": list(self.notes), "skipped": list(self.skipped),
                "sim_s": self.sim_s, "wall_s": self.wall_s, "cpu_s": self.cpu_s, "segment_s": self.segment_s,
                "precut_view": self.precut_view}


def orbit_eye(point: np.ndarray, tangent: np.ndarray, eye: np.ndarray, angle_rad: float, distance_m: float
              ) -> np.ndarray:
    """Return the eye (world, m) ``distance_m`` from ``point`` on the line of sight from ``eye``, turned by
    ``angle_rad`` about the branch axis (``point``, unit ``tangent``)."""
    d = np.asarray(point, float) - np.asarray(eye, float)
    d /= np.linalg.norm(d)
    k = np.asarray(tangent, float)
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    d_rot = d * c + np.cross(k, d) * s + k * np.dot(k, d) * (1.0 - c)
    return np.asarray(point, float) - distance_m * d_rot


def _capture(ep, role: str, config: CloseLookConfig, point: np.ndarray | None = None
             ) -> tuple[LookView, float, dict, object]:
    """Return (LookView, seconds segmenting, note, StereoFrame) of the wrist pair now; the segmenter's window is
    about the projection of ``point`` (world), when given and in front of the camera."""
    frame = ep.stereo()
    q = ep.scene.data.qpos[ep.scene.arm_qpos_adr].copy()  # measured joint angles
    T_world_cam = ep.scene.T_world_base @ ep.robot.fk(q, LEFT_CAMERA_SITE)
    centre = None
    if point is not None:
        pc = T_world_cam[:3, :3].T @ (np.asarray(point, float) - T_world_cam[:3, 3])
        if pc[2] > 0.05:
            cam = frame.camera
            centre = ((cam.fx * pc[0] / pc[2] + cam.cx, cam.fy * pc[1] / pc[2] + cam.cy), float(pc[2]))
    t0 = time.perf_counter()
    threshold = 0.5
    if config.oracle_mask:
        renderer = ep._wrist
        left = (renderer.segmentation(ARM_PREFIX + LEFT_CAMERA) > 0).astype(np.float32)
        right = (renderer.segmentation(ARM_PREFIX + RIGHT_CAMERA) > 0).astype(np.float32)
    else:
        seg = ep.segmenter()
        threshold = seg.config.threshold  # the segmenter's own: where its masks say wood
        if config.segment_window is None or centre is None:
            left, right = seg.probability(frame.left), seg.probability(frame.right)
        else:  # only round the branch: the right eye's window moved by the disparity at the estimate's depth
            uv, z = centre
            d = frame.camera.fx * frame.camera.baseline / max(z, 0.05)
            left = seg.probability_window(frame.left, uv, config.segment_window)
            right = seg.probability_window(frame.right, (uv[0] - d, uv[1]), config.segment_window)
    dt = time.perf_counter() - t0
    view = LookView(left, right, frame.camera, T_world_cam, role, threshold)
    note = {"role": role, "sim_time_s": ep.sim_time, "T_world_cam": T_world_cam.tolist()}
    return view, dt, note, frame


def _tell(ep, view: LookView, frame, result: LocalisedSegment) -> None:
    """Return None; pass the newest view, its StereoFrame and the result so far to the episode's observers."""
    ep.notify("close_view", view.role, ep.sim_time, frame, view.T_world_cam, view, result)


def close_look(ep, estimate: BranchEstimate, config: CloseLookConfig | None = None, precut=None) -> CloseLook:
    """Return the CloseLook of the branch near ``estimate`` (world), seen from where the arm stands, then moved.

    ``ep`` is a running episode's state (its scene, robot, moves and wrist renderer); the arm ends at the last
    view it took. ``precut`` (a LocalisedSegment -> CutPlan or Unreachable) plans the cut to the axis found:
    the last view is then taken from that plan's pre-cut pose (the cutting range, 0.20 m), and the look returns
    the rest of the plan; without it the last view is taken from ``close_distance_m`` in front of the axis.
    """
    config = config or CloseLookConfig()
    t_wall, t_sim, t_cpu = time.perf_counter(), ep.sim_time, time.process_time()
    views, notes, skipped = [], [], []
    memo: dict = {}
    seg_s = 0.0
    v, dt, note, frame = _capture(ep, "find", config, estimate.point)
    views.append(v)
    notes.append(note)
    seg_s += dt
    result = localise_segment(views, estimate, config.stages, memo=memo)
    _tell(ep, views[-1], frame, result)
    first_eye = views[0].T_world_cam[:3, 3]
    look_distance = float(np.linalg.norm(estimate.point - first_eye))
    T_bw = np.linalg.inv(ep.scene.T_world_base)

    def take(role: str, point: np.ndarray, tangent: np.ndarray, angle: float, distance: float) -> bool:
        """Return True after moving to a view of ``point`` (world) and capturing it; False (said why) if not."""
        nonlocal seg_s, frame
        what = f"{role} view {np.rad2deg(angle):+.0f} deg at {distance:.2f} m"
        if ep.sim_time - t_sim >= config.max_sim_s:
            skipped.append(f"{what}: the close look's {config.max_sim_s:g} s of arm motion are spent")
            return False
        eye = orbit_eye(point, tangent, first_eye, angle, distance)
        cam_y = ep.scene.T_world_base[:3, :3] @ ep.robot.fk(ep.q, LEFT_CAMERA_SITE)[:3, 1]
        up = (-tangent if np.dot(cam_y, tangent) > 0 else tangent) if config.roll else np.array([0.0, 0.0, 1.0])
        sol = solve_view_ik(ep.robot, T_bw[:3, :3] @ eye + T_bw[:3, 3], T_bw[:3, :3] @ point + T_bw[:3, 3], ep.q,
                            ep.rng, n_seeds=config.ik_seeds, up=T_bw[:3, :3] @ up)
        if isinstance(sol, Unreachable):
            skipped.append(f"{what}: no view pose ({sol.reason})")
            return False
        ep.notify("phase", "look", ep.sim_time, note=f"close look: {what}")
        moved = ep.move_to(sol.q, f"look_{role}", looking=True)
        if isinstance(moved, Unreachable):
            skipped.append(f"{what}: no collision-free move ({moved.reason[:100]})")
            return False
        if not moved.completed:
            raise CloseLookPhysics(f"physics during the close look: {moved.instability}")
        v, dt, note, frame = _capture(ep, role, config, point)
        views.append(v)
        notes.append(note)
        seg_s += dt
        return True

    # Look again from beside when the first view did not show the branch (a leaf or a flower in the way).
    for angle in (config.look_again_rad, -config.look_again_rad) if config.look_again_rad > 0 else ():
        if result.found:
            break
        if take("find", estimate.point, estimate.tangent, angle, look_distance):
            result = localise_segment(views, estimate, config.stages, memo=memo)
            _tell(ep, views[-1], frame, result)
    moves = [("sweep", +config.sweep_rad, config.sweep_distance_m), ("sweep", -config.sweep_rad,
                                                                        config.sweep_distance_m)]
    if precut is None:
        moves.append(("close", 0.0, config.close_distance_m))
    moves = [p for p in moves if p[0] in config.stages and not (p[0] == "sweep" and config.sweep_rad == 0.0)]
    for role, angle, distance in moves if result.found else ():
        if take(role, result.point, result.tangent, angle, distance):
            new = localise_segment(views, estimate, config.stages, memo=memo)
            if new.found:
                result = new
            _tell(ep, views[-1], frame, new)
    plan, precut_view = None, None
    if precut is not None and "close" in config.stages and result.found:
        # The last look from the cutting range: the pre-cut pose of the cut planned straight in to the axis found.
        plan = precut(result)
        if isinstance(plan, Unreachable):
            skipped.append(f"close view at the pre-cut pose: {plan.reason[:120]}")
            plan = None
        else:
            names = [seg.name for seg in plan.plan.segments]
            k = names.index("to_precut") + 1
            moved = ep.execute(Plan(plan.plan.segments[:k]), looking=True)
            if not moved.completed:
                raise CloseLookPhysics(f"physics during the close look: {moved.instability}")
            plan = replace(plan, plan=Plan(plan.plan.segments[k:]))
            v, dt, note, frame = _capture(ep, "close", config, result.point)
            precut_view = len(views)
            views.append(v)
            notes.append(note)
            seg_s += dt
            new = localise_segment(views, estimate, config.stages, memo=memo)
            if new.found:
                result = new
            _tell(ep, views[-1], frame, new)
    return CloseLook(result, tuple(views), tuple(notes), tuple(skipped), ep.sim_time - t_sim,
                     time.perf_counter() - t_wall, seg_s, estimate, plan, time.process_time() - t_cpu, precut_view)
