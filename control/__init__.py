"""rosebot.control: the robot model (Pinocchio, from the same MJCF as MuJoCo), IK, trajectories, cut accuracy.

Cut targets are given in the robot base frame (``arm/base`` in the scene): metres and radians. Control
knows the robot, not vision nor the simulator: it takes targets and runs on a real arm as it does here.
Names are resolved on first use (PEP 562), so ``import rosebot.control.accuracy`` needs no Pinocchio.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "CutError": "rosebot.control.accuracy",
    "cut_error": "rosebot.control.accuracy",
    "cut_tolerance": "rosebot.control.accuracy",
    "approach_directions": "rosebot.control.approach",
    "ControlError": "rosebot.control.errors",
    "CutterGeometry": "rosebot.control.cutter",
    "load_cutter_geometry": "rosebot.control.cutter",
    "arm_mjcf_path": "rosebot.control.frames",
    "CutTarget": "rosebot.control.ik",
    "IKSolution": "rosebot.control.ik",
    "Unreachable": "rosebot.control.ik",
    "solve_cut_ik": "rosebot.control.ik",
    "solve_pose_ik": "rosebot.control.ik",
    "CutPlan": "rosebot.control.planner",
    "PlanOptions": "rosebot.control.planner",
    "plan_cut": "rosebot.control.planner",
    "MotionLimits": "rosebot.control.robot",
    "Robot": "rosebot.control.robot",
    "load_motion_limits": "rosebot.control.robot",
    "solve_view_ik": "rosebot.control.view_ik",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rosebot.control' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
