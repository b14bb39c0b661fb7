"""View poses: put the wrist camera at an eye point looking at a target, by IK on the camera's own frame.

Poses are in the robot base frame (m). The camera frame is the left camera's optical frame (x right,
y down, z forward); "looking at" means its z axis points from the eye to the target with the image
upright (image down is world down, projected onto the image plane).
"""

from __future__ import annotations

import numpy as np

from rosebot.control.errors import ControlError
from rosebot.control.frames import LEFT_CAMERA_SITE
from rosebot.control.ik import IKSolution, Unreachable, solve_pose_ik
from rosebot.control.robot import Robot

__all__ = ["look_at", "solve_view_ik"]


def look_at(eye: object, target: object, up: object = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Return the 4x4 optical-frame pose (same frame as ``eye``/``target``, m) at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, dtype=float).reshape(3) for v in (eye, target, up))
    z = target - eye
    if np.linalg.norm(z) < 1e-9:
        raise ControlError("eye and target must differ (m)")
    z /= np.linalg.norm(z)
    y = -up - np.dot(-up, z) * z  # image down = world down, projected onto the image plane
    if np.linalg.norm(y) < 1e-6:
        raise ControlError("the viewing direction must not be parallel to up")
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    T[:3, 3] = eye
    return T


def solve_view_ik(robot: Robot, eye: object, target: object, q_seed: object, rng: np.random.Generator,
                  n_seeds: int = 16, up: object = (0.0, 0.0, 1.0)) -> IKSolution | Unreachable:
    """Return the joint angles (rad) putting the left camera at ``eye`` looking at ``target`` (base frame, m).

    ``up`` (base frame) sets the roll about the line of sight: image down is ``-up`` projected on the image.
    """
    if n_seeds < 1:
        raise ControlError(f"n_seeds must be >= 1, got {n_seeds}")
    T = look_at(eye, target, up)
    q_seed = robot.check_q(q_seed, "q_seed")
    best: IKSolution | None = None
    last: Unreachable | None = None
    seeds = [q_seed] + [robot.random_configuration(rng) for _ in range(n_seeds - 1)]
    for seed in seeds:
        sol = solve_pose_ik(robot, T, seed, frame=LEFT_CAMERA_SITE)
        if isinstance(sol, Unreachable):
            last = sol
            continue
        q = robot.nearest_equivalent(sol.q, q_seed)
        if best is None or np.linalg.norm(q - q_seed) < np.linalg.norm(best.q - q_seed):
            best = IKSolution(q=q, position_error_m=sol.position_error_m,
                              rotation_error_rad=sol.rotation_error_rad, iterations=sol.iterations)
    if best is None:
        assert last is not None
        return Unreachable(f"no view pose from {len(seeds)} seeds: {last.reason}", last.position_error_m,
                           last.rotation_error_rad)
    return best
