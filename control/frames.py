"""Where the arm's MJCF lives and the named frames the rest of rosebot uses (one source of truth)."""

from __future__ import annotations

from pathlib import Path

from rosebot.assets import asset_path

__all__ = [
    "ARM_JOINTS",
    "CUT_SITE",
    "JAW_JOINT",
    "LEFT_CAMERA",
    "LEFT_CAMERA_SITE",
    "RIGHT_CAMERA",
    "RIGHT_CAMERA_SITE",
    "arm_mjcf_path",
]

ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
JAW_JOINT = "jaw_joint"
CUT_SITE = "cut_point"
LEFT_CAMERA = "left_camera"
RIGHT_CAMERA = "right_camera"
LEFT_CAMERA_SITE = "left_camera_optical"
RIGHT_CAMERA_SITE = "right_camera_optical"


def arm_mjcf_path() -> Path:
    """Return the path of the arm + cutter + stereo rig MJCF read by both MuJoCo and Pinocchio."""
    return asset_path("robot", "ur5e_cutter.xml")
