"""Joint trajectories for a cut: Ruckig state-to-state segments chained with straight Cartesian lines.

A cut is ``to_stage`` (Ruckig, direct or through a via posture, to a pose far back on the approach line)
-> ``to_view`` (straight line in to the view pose) -> ``to_precut`` (Ruckig) -> ``approach`` (straight
line of the jaw centre along the approach, sampled through IK, splined in joint space and
time-parameterised by a 1-DOF Ruckig profile on the arc length) -> ``close_jaws`` -> ``open_jaws`` ->
``retreat`` (the line back out to the view pose) -> ``retreat_out`` (on to the staging pose, where the
next cut starts). Without a usable staging pose, ``to_view`` is a Ruckig move and the plan ends at the
view pose.
Ruckig Community has no intermediate waypoints, so every segment starts and ends at rest and they chain.
Velocity, acceleration and jerk limits are the arm's (``Robot.limits``, read from the MJCF); angles are
in rad, times in s, poses in the robot base frame (m).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from rosebot.control.collision import CUTTER_JAW_GEOMS, Collision, CollisionWorld, add_pushes
from rosebot.control.errors import ControlError
from rosebot.control.ik import (
    CutTarget,
    IKOptions,
    IKSolution,
    Unreachable,
    cut_ik_solutions,
    solve_pose_ik,
)
from rosebot.control.robot import Robot
from rosebot.control.segments import (
    JointSegment,
    PathSegment,
    Plan,
    Segment,
    check_limits,
    jaw_motion,
    joint_motion,
    path_profile,
)

__all__ = [
    "CutPlan",
    "PlanOptions",
    "cartesian_line",
    "cut_pose_world",
    "expected_push",
    "plan_cut",
    "plan_move",
    "plan_pushing_least",
    "plan_transit",
]


@dataclass(frozen=True)
class PlanOptions:
    """Cut-sequence settings: distances (m), Cartesian line speed/accel/jerk (m/s, m/s^2, m/s^3), times (s).

    ``line_speed`` is the jaws' speed on the approach into the branch; ``transit_line_speed`` that of the lines
    clear of it (out to the view and staging poses and back in). ``cut_margin_m`` (m), when set, is the clearance
    kept at the cut pose, on the approach and retreat lines and on the move to the pre-cut pose, in place of the
    world's margin (which the transits keep): where the plant model is exact, less is needed close to the cut.
    """

    view_distance_m: float = 0.12
    precut_distance_m: float = 0.05
    line_speed: float = 0.08
    transit_line_speed: float = 0.2
    line_acceleration: float = 0.8
    line_jerk: float = 8.0
    line_step_m: float = 0.0025
    max_joint_step_rad: float = 0.15
    jaw_close_s: float = 0.3
    jaw_open_s: float = 0.25
    collision_step_rad: float = 0.005
    speed_scale: float = 1.0
    staging_distances_m: tuple[float, ...] = (0.25, 0.18)
    cut_margin_m: float | None = None

    def __post_init__(self) -> None:
        if self.cut_margin_m is not None and not (np.isfinite(self.cut_margin_m) and self.cut_margin_m >= 0):
            raise ControlError(f"PlanOptions.cut_margin_m must be None or >= 0 (m), got {self.cut_margin_m}")
        for name in ("view_distance_m", "precut_distance_m", "line_speed", "transit_line_speed", "line_acceleration",
                     "line_jerk",
                     "line_step_m", "max_joint_step_rad", "jaw_close_s", "jaw_open_s", "collision_step_rad"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ControlError(f"PlanOptions.{name} must be positive, got {v}")
        if self.view_distance_m < self.precut_distance_m:
            raise ControlError(f"PlanOptions.view_distance_m ({self.view_distance_m}) must be >= "
                               f"precut_distance_m ({self.precut_distance_m})")
        if not (0 < self.speed_scale <= 1):
            raise ControlError(f"PlanOptions.speed_scale must be in (0, 1], got {self.speed_scale}")
        if any(not d > self.view_distance_m for d in self.staging_distances_m):
            raise ControlError(f"PlanOptions.staging_distances_m must all exceed view_distance_m "
                               f"({self.view_distance_m}), got {self.staging_distances_m}")


def _interp_pose(T0: np.ndarray, T1: np.ndarray, u: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (1 - u) * T0[:3, 3] + u * T1[:3, 3]
    T[:3, :3] = T0[:3, :3] @ pin.exp3(u * pin.log3(T0[:3, :3].T @ T1[:3, :3]))
    return T


def cartesian_line(robot: Robot, q_start: object, T_end: np.ndarray, name: str = "line",
                   options: PlanOptions | None = None, jaw_angle: float = 0.0,
                   ik_options: IKOptions | None = None, speed: float | None = None) -> PathSegment | Unreachable:
    """Return the PathSegment moving cut_point in a straight line from FK(``q_start``) to ``T_end`` (base, m).

    The line is sampled every ``line_step_m`` and solved by IK seeded from the previous sample; the joint
    samples are splined in arc length and timed by a 1-DOF Ruckig profile whose limits keep every joint
    within the arm's limits (checked on samples, tightened until they hold).
    """
    options = options or PlanOptions()
    q_start = robot.check_q(q_start, "q_start")
    T_end = np.asarray(T_end, dtype=float)
    if T_end.shape != (4, 4):
        raise ControlError(f"T_end must be a 4x4 pose, got shape {T_end.shape}")
    T_start = robot.fk(q_start)
    length = float(np.linalg.norm(T_end[:3, 3] - T_start[:3, 3]))
    if length < 1e-6:
        raise ControlError(f"{name}: the line is shorter than 1 um; nothing to move")
    n = max(2, int(np.ceil(length / options.line_step_m)))
    s = np.linspace(0.0, length, n + 1)
    qs = [q_start]
    for k in range(1, n + 1):
        sol = solve_pose_ik(robot, _interp_pose(T_start, T_end, k / n), qs[-1], options=ik_options)
        if isinstance(sol, Unreachable):
            return Unreachable(f"{name}: line sample {k}/{n} at {s[k]:.3f} m: {sol.reason}",
                               sol.position_error_m, sol.rotation_error_rad, stage="plan")
        jump = float(np.max(np.abs(sol.q - qs[-1])))
        if jump > options.max_joint_step_rad:
            return Unreachable(f"{name}: joint jump {jump:.3f} rad at sample {k}/{n} (singularity or joint limit)",
                               stage="plan")
        qs.append(sol.q)
    spline = CubicSpline(s, np.array(qs), axis=0)
    limits = robot.limits
    dense = np.linspace(0.0, length, 20 * n + 1)
    d1 = np.max(np.abs(spline(dense, 1)), axis=0)
    v = min(options.line_speed if speed is None else float(speed), float(np.min(limits.v_max / np.maximum(d1, 1e-9))))
    a = min(options.line_acceleration, float(np.min(limits.a_max / np.maximum(d1, 1e-9))))
    j = min(options.line_jerk, float(np.min(limits.j_max / np.maximum(d1, 1e-9))))
    knots_q = np.array(qs)
    for _ in range(20):
        prof = path_profile(length, v, a, j, name)
        seg = PathSegment(name, float(prof.duration), spline, prof, length, False, float(jaw_angle), s, knots_q,
                          (float(v), float(a), float(j)))
        report = check_limits(seg, limits, dt=min(1e-3, prof.duration / 50))
        if report.ok:
            return seg
        v, a, j = 0.8 * v, 0.7 * a, 0.6 * j
    return Unreachable(f"{name}: could not time the path within the joint limits", stage="plan")


def _collision_samples(seg: Segment, step_rad: float) -> np.ndarray:
    """Return joint samples (K, 6) of ``seg`` no further apart than about ``step_rad`` on any joint."""
    dist = float(np.max(np.abs(seg.q_end - seg.q_start)))
    coarse = np.array([seg.state(t)[0] for t in np.linspace(0, seg.duration, 9)])
    travel = max(dist, float(np.max(np.sum(np.abs(np.diff(coarse, axis=0)), axis=0))))
    k = max(2, int(np.ceil(travel / step_rad)) + 1)
    return np.array([seg.state(t)[0] for t in np.linspace(0.0, seg.duration, k)])


#: The segments of a CutPlan near the cut: they keep ``PlanOptions.cut_margin_m`` where it is set.
NEAR_CUT_SEGMENTS = ("to_precut", "approach", "close_jaws", "open_jaws", "retreat")
#: How much closer (m) than where it starts a move may come to wood it starts in, while it leaves it.
LEAVE_SLACK_M = 0.001


def _first_collision(world: CollisionWorld | None, seg: Segment, step_rad: float,
                     leave_start: bool = False) -> Collision | None:
    """Return the first contact along ``seg`` in ``world``, or None.

    With ``leave_start``, obstacles the arm touches at the segment's first sample may be touched until the path
    first clears them, as long as it comes no closer to any of them than it starts (``LEAVE_SLACK_M``): the arm
    may back out of wood it stands in, never go deeper. Touching them again after that counts.
    """
    if world is None:
        return None
    qs = _collision_samples(seg, step_rad)
    leaving: set[str] = set()
    if leave_start:
        names = {o.name for o in world.obstacles}
        leaving = {c.obstacle for c in world.check(qs[0]) if c.obstacle in names}
    if not leaving:
        hits = world.check_path(qs, first_only=True)
        return hits[0][1] if hits else None
    start = world.clearance(qs[0], leaving)
    for k, q in enumerate(qs):
        hits = world.check(q)
        for c in hits:
            if c.obstacle not in leaving:
                return c
        leaving = {c.obstacle for c in hits}
        for name, d in world.clearance(q, leaving).items():
            if d < start[name] - LEAVE_SLACK_M:
                return next(c for c in hits if c.obstacle == name)
        if not leaving:
            rest = world.check_path(qs[k + 1:], first_only=True) if k + 1 < len(qs) else []
            return rest[0][1] if rest else None
    return None


def plan_move(robot: Robot, q0: object, q1: object, world: CollisionWorld | None = None,
              options: PlanOptions | None = None, name: str = "move") -> JointSegment | Unreachable:
    """Return a collision-checked Ruckig JointSegment from ``q0`` to ``q1`` (rad), or Unreachable.

    Where ``q0`` already touches obstacles (the arm stands in wood a plant model has only now found, or in a
    twig that sprang back onto it), the move may go on touching them until it first clears them.
    """
    options = options or PlanOptions()
    seg = joint_motion(q0, q1, robot.limits.scaled(options.speed_scale), name, robot.cutter.jaw_open_rad)
    hit = _first_collision(world, seg, options.collision_step_rad, leave_start=True)
    if hit is not None:
        return Unreachable(f"{name}: {hit}", 0.0, 0.0, (hit,), stage="plan")
    return seg


@dataclass(frozen=True)
class CutPlan:
    """A planned cut: the whole Plan, the cut-pose IK solution, and the view / pre-cut / cut configurations.

    Joint angles in rad; ``T_cut`` is the cut_point pose in the robot base frame (m); ``rejected`` says why
    the IK candidates tried before this one were given up; ``cut_margin_m`` the clearance (m) its segments near the
    cut (``NEAR_CUT_SEGMENTS``) kept, None where they kept the world's.
    """

    plan: Plan
    target: CutTarget
    ik: IKSolution
    q_view: np.ndarray
    q_precut: np.ndarray
    T_cut: np.ndarray
    rejected: tuple[str, ...] = ()
    cut_margin_m: float | None = None

    @property
    def q_cut(self) -> np.ndarray:
        """Return the cut-pose joint angles (rad)."""
        return self.ik.q

    def to_dict(self) -> dict:
        """Return the plan as a JSON-ready dict (robot base frame; rad, m, s) that :meth:`from_dict` rebuilds."""
        return {"target": self.target.to_dict(), "ik": self.ik.to_dict(), "q_view": np.asarray(self.q_view).tolist(),
                "q_precut": np.asarray(self.q_precut).tolist(), "T_cut": np.asarray(self.T_cut).tolist(),
                "rejected": list(self.rejected), "plan": self.plan.to_dict(), "cut_margin_m": self.cut_margin_m}

    @classmethod
    def from_dict(cls, d: dict) -> CutPlan:
        """Return the CutPlan of :meth:`to_dict`'s dict (its trajectory replanned exactly)."""
        return cls(Plan.from_dict(d["plan"]), CutTarget.from_dict(d["target"]), IKSolution.from_dict(d["ik"]),
                   np.asarray(d["q_view"], dtype=float), np.asarray(d["q_precut"], dtype=float),
                   np.asarray(d["T_cut"], dtype=float), tuple(d.get("rejected", ())), d.get("cut_margin_m"))


def _shifted(T: np.ndarray, back: float) -> np.ndarray:
    """Return ``T`` moved ``back`` metres against its own z axis (the approach)."""
    out = np.array(T, dtype=float)
    out[:3, 3] -= back * out[:3, 2]
    return out


def plan_transit(robot: Robot, q0: object, q1: object, world: CollisionWorld | None = None,
                 via: Sequence[np.ndarray] = (), options: PlanOptions | None = None,
                 name: str = "to_view") -> tuple[JointSegment, ...] | Unreachable:
    """Return collision-free Ruckig segments from ``q0`` to ``q1`` (rad): direct, else through one ``via`` posture."""
    direct = plan_move(robot, q0, q1, world, options, name)
    if not isinstance(direct, Unreachable):
        return (direct,)
    reasons = [direct.reason]
    for k, v in enumerate(via):
        v = robot.nearest_equivalent(robot.check_q(v, f"via[{k}]"), robot.check_q(q0, "q0"))
        first = plan_move(robot, q0, v, world, options, f"{name}_via")
        second = plan_move(robot, v, q1, world, options, name) if not isinstance(first, Unreachable) else first
        if not isinstance(second, Unreachable):
            return (first, second)
        reasons.append(f"via {k}: {second.reason}")
    return Unreachable("; ".join(reasons), 0.0, 0.0, direct.collisions, stage="plan")


def _reach_view(robot: Robot, q_current: np.ndarray, q_view: np.ndarray, T_cut: np.ndarray,
                world: CollisionWorld | None, via: Sequence[np.ndarray], options: PlanOptions,
                ik_options: IKOptions | None) -> tuple[tuple[Segment, ...], tuple[Segment, ...]] | Unreachable:
    """Return (segments current -> view pose, segments view pose -> staging pose) or Unreachable.

    Tried in order: each staging distance (a pose further back on the approach line, outside the plant,
    reached by a joint move and left on the line itself), then the view pose directly.
    """
    reasons = []
    for back in options.staging_distances_m:
        out = cartesian_line(robot, q_view, _shifted(T_cut, back), "retreat_out", options,
                             robot.cutter.jaw_open_rad, ik_options, options.transit_line_speed)
        if not isinstance(out, Unreachable):
            hit = _first_collision(world, out, options.collision_step_rad)
            out = out if hit is None else Unreachable(f"retreat_out: {hit}", 0.0, 0.0, (hit,), stage="plan")
        if isinstance(out, Unreachable):
            reasons.append(f"staging {back:.2f} m: {out.reason}")
            continue
        transit = plan_transit(robot, q_current, out.q_end, world, via, options, "to_stage")
        if isinstance(transit, Unreachable):
            reasons.append(f"staging {back:.2f} m: {transit.reason}")
            continue
        return (*transit, out.reversed("to_view")), (out,)
    transit = plan_transit(robot, q_current, q_view, world, via, options, "to_view")
    if isinstance(transit, Unreachable):
        return Unreachable("; ".join([*reasons, transit.reason]), 0.0, 0.0, transit.collisions, stage="plan")
    return transit, ()


def cut_pose_world(world: CollisionWorld | None, target_obstacle: str | None,
                   options: PlanOptions | None = None) -> CollisionWorld | None:
    """Return the world a cut pose and its approach and retreat lines are checked in: ``world`` with the jaws
    allowed to touch ``target_obstacle`` (the branch being cut) and ``options.cut_margin_m`` of clearance."""
    if world is None:
        return None
    options = options or PlanOptions()
    out = world if options.cut_margin_m is None else world.with_margin(options.cut_margin_m)
    if target_obstacle is not None:
        out = out.with_allowed((g, target_obstacle) for g in CUTTER_JAW_GEOMS)
    return out


def plan_cut(robot: Robot, target: CutTarget, q_current: object, rng: np.random.Generator,
             world: CollisionWorld | None = None, target_obstacle: str | None = None,
             options: PlanOptions | None = None, ik_options: IKOptions | None = None,
             via: Sequence[np.ndarray] = (), max_candidates: int = 6) -> CutPlan | Unreachable:
    """Return the CutPlan from ``q_current`` (rad) for ``target`` (base frame), or Unreachable saying why.

    Cut-pose IK candidates are tried nearest first. For each, the approach line (pre-cut -> cut) and the
    retreat line (cut -> view pose, ``view_distance_m`` back along the approach) are solved by IK. The
    view pose is reached from a staging pose further back on the same line (``staging_distances_m``,
    reached by a joint move, direct or through one of the ``via`` postures), else directly; the retreat
    goes back out to that staging pose, where the next cut starts. A candidate is rejected when a line
    fails IK or any segment's sampled path touches an obstacle of ``world``. The jaws may touch
    ``target_obstacle`` (the branch being cut) on the approach and retreat lines. The cut pose, those lines and
    the move to the pre-cut pose keep ``options.cut_margin_m`` of clearance where it is set
    (:func:`cut_pose_world`), the rest the world's margin.
    """
    options = options or PlanOptions()
    q_current = robot.check_q(q_current, "q_current")
    near = world if world is None or options.cut_margin_m is None else world.with_margin(options.cut_margin_m)
    cut_world = cut_pose_world(near, target_obstacle)  # ``near`` already keeps the cut's margin
    check = cut_world.check if cut_world is not None else None
    sols = cut_ik_solutions(robot, target, q_current, rng, ik_options, check)
    if isinstance(sols, Unreachable):
        return sols
    jaw_open, jaw_closed = robot.cutter.jaw_open_rad, robot.cutter.jaw_closed_rad
    rejected: list[str] = []
    collisions: list[Collision] = []
    for sol in sols[:max_candidates]:
        T_cut = robot.fk(sol.q)
        lines = []
        for name, back, speed in (("approach", options.precut_distance_m, options.line_speed),
                                  ("retreat", options.view_distance_m, options.transit_line_speed)):
            line = cartesian_line(robot, sol.q, _shifted(T_cut, back), name, options, jaw_open, ik_options, speed)
            if isinstance(line, Unreachable):
                break
            hit = _first_collision(cut_world, line, options.collision_step_rad)
            if hit is not None:
                line = Unreachable(f"{name}: {hit}", 0.0, 0.0, (hit,), stage="plan")
                break
            lines.append(line)
        if len(lines) < 2:
            rejected.append(line.reason)
            collisions.extend(line.collisions)
            continue
        short, retreat = lines
        approach = short.reversed("approach")
        q_pre, q_view = short.q_end, retreat.q_end
        to_pre = plan_move(robot, q_view, q_pre, near, options, "to_precut")
        if isinstance(to_pre, Unreachable):
            rejected.append(to_pre.reason)
            collisions.extend(to_pre.collisions)
            continue
        reach = _reach_view(robot, q_current, q_view, T_cut, world, via, options, ik_options)
        if isinstance(reach, Unreachable):
            rejected.append(reach.reason)
            collisions.extend(reach.collisions)
            continue
        inward, outward = reach
        segs: Sequence[Segment] = (
            *inward, to_pre, approach,
            jaw_motion(sol.q, jaw_open, jaw_closed, options.jaw_close_s, "close_jaws"),
            jaw_motion(sol.q, jaw_closed, jaw_open, options.jaw_open_s, "open_jaws"),
            retreat, *outward,
        )
        return CutPlan(Plan(tuple(segs)), target, sol, q_view, q_pre, T_cut, tuple(rejected), options.cut_margin_m)
    return Unreachable("no collision-free cut sequence: " + "; ".join(rejected[:4]), 0.0, 0.0,
                       tuple(collisions), stage="plan")


def expected_push(plan: CutPlan, world: CollisionWorld, sample_s: float = 0.02) -> dict:
    """Return the most ``plan`` pushes ``world``'s pushable wood (as :meth:`CollisionWorld.push_path`: N in all, by
    branch m, N and strain), sampled every ``sample_s`` s, each segment with the clearance it was planned with.

    Wood the arm already pushes where the plan starts is not the plan's push until the plan first clears it (a
    move backs out of what it starts in, :func:`plan_move`); pushing it again after that counts.
    """
    margin = getattr(plan, "cut_margin_m", None)
    near = world if margin is None else world.with_margin(margin)
    out = {"max_force_n": 0.0, "branches": {}}
    leaving: set[str] | None = None
    for g in plan.plan.segments:
        w = near if g.name in NEAR_CUT_SEGMENTS else world
        for q in Plan((g,)).sample(sample_s).q:
            pushes = w.pushes(q)
            now = {p.obstacle for p in pushes}
            leaving = now if leaving is None else leaving & now
            add_pushes(out, [p for p in pushes if p.obstacle not in leaving])
    return out


def plan_pushing_least(plan_in: Callable[[CollisionWorld], CutPlan | Unreachable], push_world: CollisionWorld,
                       sample_s: float = 0.02) -> tuple[CutPlan | Unreachable, CollisionWorld, dict | None]:
    """Return (plan or Unreachable, the world it holds in, its expected push or None) of the search ``plan_in``.

    The search runs first in ``push_world`` (thin wood pushable within its push limits). A plan found there
    that pushes nothing (:func:`expected_push`, its trajectory sampled every ``sample_s`` s) is taken,
    in the rigid world. One that pushes is taken only when the same search in the rigid world
    (``push_world.rigid()``) finds none. A failure in ``push_world`` is final: a plan that holds with the wood
    rigid holds with it pushable, so the rigid search is not run for nothing.
    """
    if push_world.push is None:
        raise ControlError("push_world has no push limits: give the world the plan may push wood in")
    if not (np.isfinite(sample_s) and sample_s > 0):
        raise ControlError(f"sample_s must be > 0 (s), got {sample_s!r}")
    found = plan_in(push_world)
    if isinstance(found, Unreachable):
        return found, push_world, None
    push = expected_push(found, push_world, sample_s)
    rigid = push_world.rigid()
    if not push["branches"]:
        return found, rigid, None
    plain = plan_in(rigid)
    if not isinstance(plain, Unreachable):
        return plain, rigid, None
    return found, push_world, push
