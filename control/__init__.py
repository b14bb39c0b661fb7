"""rosebot.control: the robot model (Pinocchio, from the same MJCF as MuJoCo), IK, trajectories, cut accuracy.

Cut targets are given in the robot base frame (``arm/base`` in the scene): metres and radians.
"""

from rosebot.control.accuracy import CutError, cut_error, cut_tolerance
from rosebot.control.frames import arm_mjcf_path
from rosebot.control.ik import CutTarget, IKSolution, Unreachable, solve_cut_ik, solve_pose_ik
from rosebot.control.robot import MotionLimits, Robot, load_motion_limits

__all__ = [
    "CutError",
    "CutTarget",
    "IKSolution",
    "MotionLimits",
    "Robot",
    "Unreachable",
    "arm_mjcf_path",
    "cut_error",
    "cut_tolerance",
    "load_motion_limits",
    "solve_cut_ik",
    "solve_pose_ik",
]
