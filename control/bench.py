"""Bench rows of the control package and the IK study over random reachable poses.

``bench_cases()`` gives ``rosebot bench`` three rows, each run once per call on inputs prepared here:

* ``control.ik``: one cut-pose IK (8 seeds x 2 tangent signs, nearest solution kept) of a reachable pose;
* ``control.trajectory``: a Ruckig 6-DOF rest-to-rest move plus a 5 cm Cartesian approach line (IK every
  2.5 mm, spline, 1-DOF Ruckig timing, sampled limit check);
* ``control.cut``: a whole collision-checked cut plan (IK, approach and retreat lines, transit, pre-cut)
  against a small bush of branch capsules, the ground and the mower box.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from rosebot.control.collision import Box, CollisionWorld, HalfSpace, branch_capsules
from rosebot.control.errors import ControlError
from rosebot.control.ik import CutTarget, IKOptions, Unreachable, solve_cut_ik, solve_pose_ik
from rosebot.control.planner import PlanOptions, cartesian_line, plan_cut
from rosebot.control.robot import Robot
from rosebot.control.segments import joint_motion

__all__ = ["bench_cases", "bench_world", "ik_study"]

BenchCase = tuple[str, Callable[[], object]]

#: A configuration reaching forward and down over a plant in front of the robot (rad).
READY_Q = np.array([0.0, -1.2, 1.6, -1.9, -1.5708, 0.0])


def bench_world(robot: Robot) -> tuple[CollisionWorld, CutTarget, str]:
    """Return a small test bush as a CollisionWorld (base frame), a cut target on it and its obstacle name.

    The ground is 0.30 m below the base and the mower a box behind it, as in the scene; five straight
    canes (4 mm radius) fan out of a crown 0.55 m in front of the robot. The target is 0.8 of the way up
    the cane leaning left, approached along +x (away from the robot).
    """
    crown = np.array([0.55, 0.0, -0.30])
    obstacles: list = [HalfSpace("ground", [0, 0, 1], -0.30), Box("mower", [-0.15, 0.0, -0.15], [0.36, 0.26, 0.12])]
    tips = [np.array([-0.15, 0.0, 0.65]), np.array([0.1, 0.2, 0.6]), np.array([0.1, -0.2, 0.6]),
            np.array([0.25, 0.05, 0.5]), np.array([0.05, -0.05, 0.7])]
    for k, tip in enumerate(tips):
        pts = np.linspace(crown, crown + tip, 8)
        obstacles += branch_capsules(f"cane{k}", pts, np.full(8, 0.004))
    d = tips[1] / np.linalg.norm(tips[1])
    target = CutTarget(crown + 0.8 * tips[1], d, np.array([1.0, 0.0, 0.0]), 0.008, 1)
    return CollisionWorld(robot, obstacles, margin=0.005), target, "cane1"


def ik_study(robot: Robot, n: int = 1000, seed: int = 0, options: IKOptions | None = None) -> dict:
    """Return success rate, times (ms) and residuals (m, rad) of cut-pose IK over ``n`` random reachable poses.

    Each pose is the cut_point FK of a random configuration; the target keeps its y axis as the branch
    tangent and its z axis as the approach; each solve starts from another random configuration.
    ``near_singular_targets`` counts targets whose own configuration is near a singularity (smallest
    Jacobian singular value below ``options.min_singular_value``): the solver rules such solutions out by
    design, so a target may fail when every solution of it is singular. ``success_rate_regular_targets``
    is the rate over the others. ``single_seed_*`` is one pose IK from a seed 0.1 rad (s.d.) away.
    """
    if int(n) < 1:
        raise ControlError(f"n must be >= 1, got {n}")
    options = options or IKOptions()
    rng = np.random.default_rng(seed)
    times, pos, rot, ok, singular, ok_regular, reasons = [], [], [], 0, 0, 0, {}
    single_times, single_ok = [], 0
    for _ in range(int(n)):
        q_true = robot.random_configuration(rng)
        T = robot.fk(q_true)
        target = CutTarget(T[:3, 3], T[:3, 1], T[:3, 2])
        q0 = robot.random_configuration(rng)
        near_singular = np.linalg.svd(robot.jacobian(q_true), compute_uv=False)[-1] < options.min_singular_value
        singular += int(near_singular)
        t0 = time.perf_counter()
        sol = solve_cut_ik(robot, target, q0, rng, options)
        times.append(time.perf_counter() - t0)
        if isinstance(sol, Unreachable):
            key = sol.reason.split(" (")[0]
            reasons[key] = reasons.get(key, 0) + 1
        else:
            ok += 1
            ok_regular += int(not near_singular)
            pos.append(sol.position_error_m)
            rot.append(sol.rotation_error_rad)
        seed_q = q_true + rng.normal(0.0, 0.1, 6)  # a nearby seed: the tracking / continuation case
        t0 = time.perf_counter()
        single = solve_pose_ik(robot, T, seed_q, options=options)
        single_times.append(time.perf_counter() - t0)
        single_ok += not isinstance(single, Unreachable)
    ms = np.array(times) * 1e3
    return {
        "poses": int(n), "success_rate": ok / n, "near_singular_targets": int(singular),
        "success_rate_regular_targets": ok_regular / max(1, n - singular),
        "median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
        "max_position_error_m": float(max(pos)) if pos else None,
        "median_position_error_m": float(np.median(pos)) if pos else None,
        "max_rotation_error_rad": float(max(rot)) if rot else None,
        "failures": reasons,
        "single_seed_success_rate": single_ok / n,
        "single_seed_median_ms": float(np.median(single_times) * 1e3),
    }


def bench_cases() -> list[BenchCase]:
    """Return the control package's bench rows: control.ik, control.trajectory, control.cut."""
    robot = Robot()
    world, target, obstacle = bench_world(robot)
    ik_target = CutTarget(target.point, target.tangent, target.approach)

    def ik() -> object:
        return solve_cut_ik(robot, ik_target, READY_Q, np.random.default_rng(0))

    sol = solve_cut_ik(robot, ik_target, READY_Q, np.random.default_rng(0))
    if isinstance(sol, Unreachable):
        raise ControlError(f"the bench cut target must be reachable: {sol.reason}")
    T_pre = robot.fk(sol.q)
    T_pre[:3, 3] -= 0.05 * T_pre[:3, 2]
    options = PlanOptions()

    def trajectory() -> object:
        move = joint_motion(READY_Q, sol.q, robot.limits, "move")
        line = cartesian_line(robot, sol.q, T_pre, "line", options)
        return move, line

    def cut() -> object:
        return plan_cut(robot, target, READY_Q, np.random.default_rng(0), world, obstacle, options)

    if isinstance(cut(), Unreachable):
        raise ControlError("the bench cut must be plannable")
    return [("control.ik", ik), ("control.trajectory", trajectory), ("control.cut", cut)]
