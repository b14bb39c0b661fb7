"""The arm as Pinocchio sees it: kinematics, Jacobians, collision geometry and limits, all from the one MJCF.

``Robot`` loads ``ur5e_cutter.xml`` with ``pinocchio.buildModelFromMJCF`` and locks the moving jaw open,
leaving the six arm joints (shoulder_pan .. wrist_3). Every pose is in the robot base frame (the MJCF's
``base`` body, z up), in metres and radians. The motion limits, the control rate and the cutter's jaw
numbers are read from the MJCF's ``<custom>`` numerics, where they are defined once.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from rosebot.control.cutter import CutterGeometry, _numeric, load_cutter_geometry, read_custom_numerics
from rosebot.control.errors import ControlError, check_choice
from rosebot.control.frames import (
    ARM_JOINTS,
    CUT_SITE,
    JAW_JOINT,
    LEFT_CAMERA_SITE,
    RIGHT_CAMERA_SITE,
    arm_mjcf_path,
)

__all__ = ["CutterGeometry", "MotionLimits", "Robot", "load_cutter_geometry", "load_motion_limits",
           "read_custom_numerics"]

_REFERENCES = {
    "local_world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    "local": pin.ReferenceFrame.LOCAL,
    "world": pin.ReferenceFrame.WORLD,
}


def _vec6(name: str, value: object) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        raise ControlError(f"{name} must be 6 finite numbers (shoulder_pan..wrist_3), got {value!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint limits of the six arm joints: position (rad), velocity (rad/s), acceleration, jerk; rate (Hz)."""

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray
    control_rate_hz: float

    def __post_init__(self) -> None:
        for name in ("q_min", "q_max", "v_max", "a_max", "j_max"):
            object.__setattr__(self, name, _vec6(f"MotionLimits.{name}", getattr(self, name)))
        if not np.all(self.q_min < self.q_max):
            raise ControlError(f"MotionLimits.q_min must be < q_max, got {self.q_min} and {self.q_max}")
        for name in ("v_max", "a_max", "j_max"):
            if not np.all(getattr(self, name) > 0):
                raise ControlError(f"MotionLimits.{name} must be positive, got {getattr(self, name)}")
        if not (np.isfinite(self.control_rate_hz) and self.control_rate_hz > 0):
            raise ControlError(f"MotionLimits.control_rate_hz must be positive (Hz), got {self.control_rate_hz}")

    @property
    def dt(self) -> float:
        """Return the control period (s)."""
        return 1.0 / self.control_rate_hz

    def scaled(self, factor: float) -> MotionLimits:
        """Return these limits with velocity, acceleration and jerk multiplied by ``factor`` in (0, 1]."""
        if not (0 < factor <= 1):
            raise ControlError(f"factor must be in (0, 1], got {factor}")
        return MotionLimits(self.q_min, self.q_max, self.v_max * factor, self.a_max * factor,
                            self.j_max * factor, self.control_rate_hz)


def load_motion_limits(path: str | Path | None = None) -> MotionLimits:
    """Return the arm's MotionLimits: joint ranges from the MJCF joints, the rest from its custom numerics."""
    path = Path(path) if path is not None else arm_mjcf_path()
    values = read_custom_numerics(path)
    model = pin.buildModelFromMJCF(str(path))
    idx = [model.joints[model.getJointId(j)].idx_q for j in ARM_JOINTS]
    return MotionLimits(
        q_min=model.lowerPositionLimit[idx],
        q_max=model.upperPositionLimit[idx],
        v_max=_numeric(values, "max_velocity", 6),
        a_max=_numeric(values, "max_acceleration", 6),
        j_max=_numeric(values, "max_jerk", 6),
        control_rate_hz=float(_numeric(values, "control_rate_hz", 1)[0]),
    )


def _body_parents(path: Path) -> dict[str, str]:
    """Return {body name: parent body name} of the MJCF's body tree ("" for top-level bodies)."""
    out: dict[str, str] = {}

    def walk(el: ET.Element, parent: str) -> None:
        for child in el:
            if child.tag == "body":
                name = child.get("name", "")
                out[name] = parent
                walk(child, name)

    for wb in ET.parse(path).getroot().iter("worldbody"):
        walk(wb, "")
    return out


class Robot:
    """The six-joint arm (jaw locked open) as a Pinocchio model plus its coal collision geometry."""

    def __init__(self, mjcf_path: str | Path | None = None) -> None:
        path = Path(mjcf_path) if mjcf_path is not None else arm_mjcf_path()
        self.mjcf_path = path
        self.limits = load_motion_limits(path)
        self.cutter = load_cutter_geometry(path)
        full = pin.buildModelFromMJCF(str(path))
        geom = pin.buildGeomFromMJCF(full, str(path), pin.GeometryType.COLLISION)
        q_lock = pin.neutral(full)
        jaw = full.getJointId(JAW_JOINT)
        q_lock[full.joints[jaw].idx_q] = self.cutter.jaw_open_rad
        self.model, self.collision_model = pin.buildReducedModel(full, geom, [jaw], q_lock)
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if tuple(names) != ARM_JOINTS:
            raise ControlError(f"the MJCF's arm joints must be {ARM_JOINTS} in order, got {tuple(names)}")
        self.data = self.model.createData()
        #: MJCF body tree: {body name: parent body name} ("" for a body at the top of the file).
        self.body_parents = _body_parents(path)
        self._frames: dict[str, int] = {}
        for name in (CUT_SITE, LEFT_CAMERA_SITE, RIGHT_CAMERA_SITE, "flange"):
            self.frame_id(name)

    @property
    def frame_names(self) -> list[str]:
        """Return the names of every frame of the model (bodies, joints, sites)."""
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str) -> int:
        """Return the Pinocchio frame index of frame ``name`` (a site or body of the MJCF)."""
        fid = self._frames.get(name)
        if fid is None:
            if not self.model.existFrame(name):
                raise ControlError(f"frame {name!r} does not exist; frames are {self.frame_names}")
            fid = self._frames[name] = self.model.getFrameId(name)
        return fid

    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """Return ``q`` as a float (6,) array of joint angles (rad); raise ControlError otherwise."""
        a = np.asarray(q, dtype=float)
        if a.shape != (6,) or not np.all(np.isfinite(a)):
            raise ControlError(f"{name} must be 6 finite joint angles (rad, shoulder_pan..wrist_3), got {q!r}")
        return a

    def fk(self, q: object, frame: str = CUT_SITE) -> np.ndarray:
        """Return the 4x4 pose (m) of ``frame`` in the robot base frame at joint angles ``q`` (rad)."""
        q = self.check_q(q)
        fid = self.frame_id(frame)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def fk_frames(self, q: object, frames: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Return {frame: 4x4 pose in the base frame (m)} of ``frames`` at joint angles ``q`` (rad)."""
        q = self.check_q(q)
        ids = [self.frame_id(f) for f in frames]
        pin.forwardKinematics(self.model, self.data, q)
        return {f: pin.updateFramePlacement(self.model, self.data, i).homogeneous
                for f, i in zip(frames, ids, strict=True)}

    def jacobian(self, q: object, frame: str = CUT_SITE, reference: str = "local_world_aligned") -> np.ndarray:
        """Return the 6x6 Jacobian [linear (m/rad); angular (rad/rad)] of ``frame`` in ``reference`` at ``q``."""
        q = self.check_q(q)
        check_choice("reference", reference, _REFERENCES)
        fid = self.frame_id(frame)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, _REFERENCES[reference])

    def within_limits(self, q: object, tol: float = 1e-9) -> bool:
        """Return True when every joint angle of ``q`` (rad) lies in its range (with ``tol`` rad slack)."""
        q = self.check_q(q)
        return bool(np.all(q >= self.limits.q_min - tol) and np.all(q <= self.limits.q_max + tol))

    def clamp(self, q: object) -> np.ndarray:
        """Return ``q`` (rad) clipped into the joint ranges."""
        return np.clip(self.check_q(q), self.limits.q_min, self.limits.q_max)

    def nearest_equivalent(self, q: object, q_ref: object) -> np.ndarray:
        """Return the angles equal to ``q`` modulo 2 pi, inside the ranges, nearest ``q_ref`` joint by joint (rad)."""
        q, q_ref = self.check_q(q), self.check_q(q_ref, "q_ref")
        k = np.round((q_ref - q) / (2 * np.pi))
        out = q + 2 * np.pi * k
        for _ in range(2):  # step back inside the range when the nearest copy lies outside it
            out = np.where(out > self.limits.q_max, out - 2 * np.pi, out)
            out = np.where(out < self.limits.q_min, out + 2 * np.pi, out)
        return np.where((out >= self.limits.q_min) & (out <= self.limits.q_max), out, q)

    def random_configuration(self, rng: np.random.Generator, span: float = np.pi) -> np.ndarray:
        """Return joint angles (rad) drawn uniformly from the ranges intersected with [-span, span]."""
        if not isinstance(rng, np.random.Generator):
            raise ControlError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        lo = np.maximum(self.limits.q_min, -span)
        hi = np.minimum(self.limits.q_max, span)
        return rng.uniform(lo, hi)
