"""Inverse kinematics for a cut pose: damped least squares on Pinocchio's Jacobian, several seeds.

A cut pose puts the cutter's ``cut_point`` frame (the jaw centre) on the cut point with its y axis (the
cutting-plane normal) along the branch tangent and its z axis (the approach) pointing from the approach
side into the branch, so that the open jaws face the branch. The roll about the branch is free within
``IKOptions.max_roll_rad`` of the requested approach: it is a seventh unknown of the solve, and either
sign of the tangent is a valid plane normal. All poses are in the robot base frame (m, rad).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from rosebot.control.errors import ControlError
from rosebot.control.frames import CUT_SITE
from rosebot.control.robot import Robot

__all__ = [
    "CutTarget",
    "IKOptions",
    "IKSolution",
    "Unreachable",
    "cut_ik_solutions",
    "pose_error",
    "solve_cut_ik",
    "solve_pose_ik",
]

_E_ROLL = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])  # twist of a rotation about the target's own y axis
_E_NULL = np.array([0.0] * 6 + [1.0])  # the roll unknown among the seven (six joints, roll)


def _vec3(name: str, value: object) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ControlError(f"{name} must be 3 finite numbers, got {value!r}")
    return a


@dataclass(frozen=True)
class CutTarget:
    """A cut in the robot base frame: point (m), unit branch tangent, unit approach direction (made ⟂ tangent)."""

    point: np.ndarray
    tangent: np.ndarray
    approach: np.ndarray
    diameter_m: float | None = None
    branch_id: int | None = None

    def __post_init__(self) -> None:
        p = _vec3("CutTarget.point", self.point)
        t = _vec3("CutTarget.tangent", self.tangent)
        a = _vec3("CutTarget.approach", self.approach)
        nt = np.linalg.norm(t)
        if nt < 1e-9:
            raise ControlError("CutTarget.tangent must be a non-zero direction")
        t = t / nt
        na = np.linalg.norm(a)
        if na < 1e-9:
            raise ControlError("CutTarget.approach must be a non-zero direction")
        a_perp = a / na - np.dot(a / na, t) * t
        if np.linalg.norm(a_perp) < 0.1:
            raise ControlError(
                "CutTarget.approach must not be (nearly) parallel to the tangent: it needs an angle > 6 deg, "
                f"got approach {a.tolist()} and tangent {t.tolist()}"
            )
        a_perp /= np.linalg.norm(a_perp)
        if self.diameter_m is not None and not (np.isfinite(self.diameter_m) and self.diameter_m > 0):
            raise ControlError(f"CutTarget.diameter_m must be positive (m) or None, got {self.diameter_m}")
        for name, v in (("point", p), ("tangent", t), ("approach", a_perp)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    def frame(self, roll: float = 0.0, tangent_sign: int = 1) -> np.ndarray:
        """Return the 4x4 cut_point pose (base frame, m) for this cut at ``roll`` (rad) about the tangent."""
        if tangent_sign not in (1, -1):
            raise ControlError(f"tangent_sign must be +1 or -1, got {tangent_sign}")
        y = tangent_sign * self.tangent
        z = self.approach
        x = np.cross(y, z)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, z]) @ pin.exp3(np.array([0.0, roll, 0.0]))
        T[:3, 3] = self.point
        return T

    def to_dict(self) -> dict:
        """Return the target as a JSON-ready dict (robot base frame, m)."""
        return {"point_m": self.point.tolist(), "tangent": self.tangent.tolist(), "approach": self.approach.tolist(),
                "diameter_m": self.diameter_m, "branch_id": self.branch_id, "frame": "robot base"}

    @classmethod
    def from_dict(cls, d: dict) -> CutTarget:
        """Return a CutTarget from :meth:`to_dict`'s dict."""
        return cls(d["point_m"], d["tangent"], d["approach"], d.get("diameter_m"), d.get("branch_id"))

    def offset(self, distance: float) -> np.ndarray:
        """Return the point ``distance`` (m) back from the cut point along the approach (base frame, m)."""
        return self.point - distance * self.approach


@dataclass(frozen=True)
class IKOptions:
    """Solver settings: tolerances (m, rad), iterations, damping, seeds, roll freedom (rad), tangent signs.

    A solve converges when the position and rotation errors are under their tolerances; it then takes
    ``polish_iterations`` more Newton steps (quadratic convergence: the residual drops far below them).
    A seed still ``stall_error_m`` away after ``stall_iterations`` iterations is given up.
    """

    position_tol_m: float = 1e-4
    rotation_tol_rad: float = 1e-3
    max_iterations: int = 100
    damping: float = 1e-4
    max_step: float = 0.5
    n_seeds: int = 8
    max_roll_rad: float = np.pi / 3
    tangent_signs: tuple[int, ...] = (1, -1)
    duplicate_tol_rad: float = 0.05
    roll_gain: float = 0.2
    min_singular_value: float = 0.02
    polish_iterations: int = 2
    stall_iterations: int = 30
    stall_error_m: float = 0.02

    def __post_init__(self) -> None:
        for name in ("position_tol_m", "rotation_tol_rad", "damping", "max_step", "duplicate_tol_rad",
                     "roll_gain", "min_singular_value", "stall_error_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ControlError(f"IKOptions.{name} must be positive, got {v}")
        for name in ("max_iterations", "n_seeds", "stall_iterations"):
            if int(getattr(self, name)) < 1:
                raise ControlError(f"IKOptions.{name} must be >= 1, got {getattr(self, name)}")
        if int(self.polish_iterations) < 0:
            raise ControlError(f"IKOptions.polish_iterations must be >= 0, got {self.polish_iterations}")
        if not (0 <= self.max_roll_rad <= np.pi):
            raise ControlError(f"IKOptions.max_roll_rad must be in [0, pi], got {self.max_roll_rad}")
        if not self.tangent_signs or any(s not in (1, -1) for s in self.tangent_signs):
            raise ControlError(f"IKOptions.tangent_signs must be a non-empty subset of (1, -1), got "
                               f"{self.tangent_signs}")


@dataclass(frozen=True)
class IKSolution:
    """A converged IK solution: joint angles (rad), roll (rad), tangent sign, residuals (m, rad), iterations."""

    q: np.ndarray
    roll_rad: float = 0.0
    tangent_sign: int = 1
    position_error_m: float = 0.0
    rotation_error_rad: float = 0.0
    iterations: int = 0

    def __post_init__(self) -> None:
        q = np.array(self.q, dtype=float)
        if q.shape != (6,):
            raise ControlError(f"IKSolution.q must have shape (6,), got {q.shape}")
        q.setflags(write=False)
        object.__setattr__(self, "q", q)

    def to_dict(self) -> dict:
        """Return the solution as a JSON-ready dict (rad, m)."""
        return {"q": self.q.tolist(), "roll_rad": float(self.roll_rad), "tangent_sign": int(self.tangent_sign),
                "position_error_m": float(self.position_error_m),
                "rotation_error_rad": float(self.rotation_error_rad), "iterations": int(self.iterations)}

    @classmethod
    def from_dict(cls, d: dict) -> IKSolution:
        """Return an IKSolution from :meth:`to_dict`'s dict."""
        return cls(d["q"], d["roll_rad"], d["tangent_sign"], d["position_error_m"], d["rotation_error_rad"],
                   d["iterations"])


@dataclass(frozen=True)
class Unreachable:
    """No valid solution: why, the smallest residual reached (m, rad), and any collisions that ruled one out."""

    reason: str
    position_error_m: float = float("inf")
    rotation_error_rad: float = float("inf")
    collisions: tuple = field(default=())
    #: Where it failed: "ik" (the cut pose itself) or "plan" (approach line, view pose, transit moves).
    stage: str = "ik"

    def __post_init__(self) -> None:
        if not isinstance(self.reason, str) or not self.reason:
            raise ControlError(f"Unreachable.reason must be a non-empty string, got {self.reason!r}")
        if self.stage not in ("ik", "plan"):
            raise ControlError(f"Unreachable.stage must be 'ik' or 'plan', got {self.stage!r}")
        object.__setattr__(self, "collisions", tuple(self.collisions))

    def __bool__(self) -> bool:
        return False


def pose_error(T: np.ndarray, T_target: np.ndarray) -> tuple[float, float]:
    """Return (position error in m, rotation angle error in rad) between two 4x4 poses."""
    T, T_target = np.asarray(T, dtype=float), np.asarray(T_target, dtype=float)
    dp = float(np.linalg.norm(T[:3, 3] - T_target[:3, 3]))
    dR = T_target[:3, :3].T @ T[:3, :3]
    return dp, float(np.arccos(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0)))


def _dls(robot: Robot, T0: pin.SE3, q0: np.ndarray, fid: int, options: IKOptions,
         max_roll: float) -> tuple[np.ndarray, float, int, float, float, bool]:
    """Return (q, roll, iterations, position error, rotation error, converged) of one damped-LS solve."""
    model, data = robot.model, robot.data
    lo, hi = robot.limits.q_min, robot.limits.q_max
    q = np.clip(q0, lo, hi)
    roll = 0.0
    free_roll = max_roll > 0
    eye = options.damping * np.eye(6)
    pe = re = float("inf")
    converged = None  # (q, roll, iteration, position error, rotation error) when the tolerance was first met
    for it in range(options.max_iterations + options.polish_iterations + 1):
        pin.computeJointJacobians(model, data, q)
        T = pin.updateFramePlacement(model, data, fid)
        Td = T0 * pin.exp6(pin.Motion(np.zeros(3), np.array([0.0, roll, 0.0]))) if free_roll else T0
        M = Td.actInv(T)
        e = pin.log6(M).vector
        pe, re = float(np.linalg.norm(M.translation)), float(np.linalg.norm(e[3:]))
        if converged is None and pe < options.position_tol_m and re < options.rotation_tol_rad:
            converged = (q, roll, it, pe, re)
        if converged is not None:
            if pe + re > converged[3] + converged[4]:  # polishing made it worse (a joint limit): stop
                return (*converged, True)
            if it - converged[2] >= options.polish_iterations or pe + re < 1e-10:
                return q, roll, it, pe, re, True
        elif it >= options.max_iterations or (it >= options.stall_iterations and pe > options.stall_error_m):
            break
        Jlog = pin.Jlog6(M)
        J = Jlog @ pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
        if free_roll:
            J = np.hstack([J, -(Jlog @ (M.inverse().action @ _E_ROLL))[:, None]])
        J_pinv = J.T @ np.linalg.inv(J @ J.T + eye)
        dx = -J_pinv @ e
        if free_roll and converged is None:  # pull the roll towards the requested approach (null space)
            dx -= options.roll_gain * roll * (_E_NULL - J_pinv @ J[:, 6])
        n = float(np.linalg.norm(dx))
        if n > options.max_step:
            dx *= options.max_step / n
        q = np.clip(q + dx[:6], lo, hi)
        if free_roll:
            roll = float(np.clip(roll + dx[6], -max_roll, max_roll))
    return q, roll, options.max_iterations, pe, re, False


def solve_pose_ik(robot: Robot, T_target: np.ndarray, q_seed: object, frame: str = CUT_SITE,
                  options: IKOptions | None = None) -> IKSolution | Unreachable:
    """Return the IKSolution (rad) putting ``frame`` at the 4x4 base-frame pose ``T_target``, from one seed."""
    options = options or IKOptions()
    T = np.asarray(T_target, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ControlError(f"T_target must be a finite 4x4 pose, got shape {T.shape}")
    q_seed = robot.check_q(q_seed, "q_seed")
    q, _, it, pe, re, ok = _dls(robot, pin.SE3(T), q_seed, robot.frame_id(frame), options, 0.0)
    if not ok:
        return Unreachable(f"pose IK did not converge in {options.max_iterations} iterations", pe, re)
    return IKSolution(q=q, position_error_m=pe, rotation_error_rad=re, iterations=it)


CollisionCheck = Callable[[np.ndarray], Sequence[object]]


def cut_ik_solutions(robot: Robot, target: CutTarget, q_current: object, rng: np.random.Generator,
                     options: IKOptions | None = None,
                     collision_check: CollisionCheck | None = None) -> list[IKSolution] | Unreachable:
    """Return the distinct valid cut-pose solutions sorted by joint distance to ``q_current``, or Unreachable.

    Seeds: ``q_current`` first, then ``n_seeds - 1`` random configurations from ``rng``, each for every
    tangent sign. Solutions are moved by multiples of 2 pi to lie nearest ``q_current`` within the ranges;
    near-singular solutions (smallest Jacobian singular value below ``min_singular_value``) and those for
    which ``collision_check(q)`` returns a non-empty list are ruled out.
    """
    options = options or IKOptions()
    if not isinstance(target, CutTarget):
        raise ControlError(f"target must be a CutTarget, got {type(target).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise ControlError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    q_current = robot.check_q(q_current, "q_current")
    if target.diameter_m is not None and target.diameter_m > robot.cutter.jaw_opening_m:
        return Unreachable(
            f"branch diameter {target.diameter_m * 1e3:.1f} mm exceeds the jaw opening "
            f"{robot.cutter.jaw_opening_m * 1e3:.1f} mm"
        )
    fid = robot.frame_id(CUT_SITE)
    seeds = [q_current] + [robot.random_configuration(rng) for _ in range(options.n_seeds - 1)]
    found: list[tuple[float, IKSolution]] = []
    best = (float("inf"), float("inf"))
    singular = 0
    for sign in options.tangent_signs:
        T0 = pin.SE3(target.frame(0.0, sign))
        for seed in seeds:
            q, roll, it, pe, re, ok = _dls(robot, T0, seed, fid, options, options.max_roll_rad)
            if pe + re < best[0] + best[1]:
                best = (pe, re)
            if not ok:
                continue
            if np.linalg.svd(robot.jacobian(q), compute_uv=False)[-1] < options.min_singular_value:
                singular += 1
                continue
            q = robot.nearest_equivalent(q, q_current)
            dist = float(np.linalg.norm(q - q_current))
            if any(np.max(np.abs(s.q - q)) < options.duplicate_tol_rad for _, s in found):
                continue
            found.append((dist, IKSolution(q, roll, sign, pe, re, it)))
    if not found:
        if singular:
            return Unreachable(f"all {singular} converged solutions are near a singularity "
                               f"(smallest Jacobian singular value < {options.min_singular_value:g})", 0.0, 0.0)
        return Unreachable(
            f"no seed of {len(seeds) * len(options.tangent_signs)} converged to "
            f"{options.position_tol_m:g} m / {options.rotation_tol_rad:g} rad", *best
        )
    found.sort(key=lambda x: x[0])
    if collision_check is None:
        return [s for _, s in found]
    free, first_hits = [], ()
    for _, s in found:
        hits = tuple(collision_check(s.q))
        if hits:
            first_hits = first_hits or hits
        else:
            free.append(s)
    if not free:
        names = ", ".join(str(h) for h in first_hits[:3])
        return Unreachable(f"all {len(found)} IK solutions collide (nearest: {names})", 0.0, 0.0, first_hits)
    return free


def solve_cut_ik(robot: Robot, target: CutTarget, q_current: object, rng: np.random.Generator,
                 options: IKOptions | None = None,
                 collision_check: CollisionCheck | None = None) -> IKSolution | Unreachable:
    """Return the valid cut-pose solution nearest ``q_current`` (rad), or Unreachable with the residual."""
    sols = cut_ik_solutions(robot, target, q_current, rng, options, collision_check)
    return sols[0] if isinstance(sols, list) else sols
