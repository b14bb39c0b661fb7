"""rosebot.control: the robot model (Pinocchio, from the same MJCF as MuJoCo), IK, trajectories, cutting."""

from rosebot.control.robot_model import arm_mjcf_path

__all__ = ["arm_mjcf_path"]
