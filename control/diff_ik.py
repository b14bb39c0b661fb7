"""Differential IK: the joint velocities that move a frame of the arm (the cutter's ``cut_point``) at a twist.

The twist is in the frame's own axes (Pinocchio's ``LOCAL``): ``(vx, vy, vz, wx, wy, wz)``, m/s and rad/s; for
``cut_point`` z is the approach, y the jaw hinge (the branch tangent's place), x across the opening. The joint
velocities (rad/s) solve a damped least-squares problem with box bounds::

    minimise ||J(q) qd - twist||^2 + damping^2 ||qd||^2   subject to   lo <= qd <= hi

where ``J`` is the frame's 6x6 ``LOCAL`` Jacobian and the bounds hold, joint by joint:

* the velocity limit ``|qd| <= v_max * velocity_scale`` (the MJCF's ``<custom>`` numerics, via ``Robot.limits``);
* the position limits: no step of ``dt`` passes ``q_min + margin`` or ``q_max - margin``, and the joint can still
  brake before it in steps of ``dt`` at ``a_max`` (``|qd| <= a_max dt (sqrt(1/4 + 2 d / (a_max dt^2)) - 1/2)`` at
  distance ``d`` from the limit: ``sqrt(2 a_max d)`` as ``dt`` goes to 0);
* with ``qd_prev`` the acceleration limit ``|qd - qd_prev| <= a_max dt`` (dropped for a joint where it conflicts
  with the two above, which come first).

The box-constrained problem is solved exactly by a bounded-variable least-squares active set (Stark and
Parker's BVLS, six unknowns), so a saturated joint leaves the others to do what they can of the twist. The
solve is a few 6x6 linear solves: cheap enough to run at the control rate (500 Hz). Pure control: Pinocchio and
numpy, no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rosebot.control.errors import ControlError
from rosebot.control.frames import CUT_SITE
from rosebot.control.robot import Robot

__all__ = ["DiffIKOptions", "DiffIKResult", "frame_twist", "joint_bounds", "solve_bounded_dls", "twist_to_qd"]


@dataclass(frozen=True)
class DiffIKOptions:
    """Settings: damping (m, rad), share of the velocity limit, distance kept from a joint limit (rad)."""

    damping: float = 1e-2
    velocity_scale: float = 1.0
    limit_margin_rad: float = 0.02
    use_acceleration_limits: bool = True
    max_iterations: int = 20

    def __post_init__(self) -> None:
        if not (np.isfinite(self.damping) and self.damping >= 0):
            raise ControlError(f"DiffIKOptions.damping must be >= 0 (m, rad), got {self.damping!r}")
        if not (0 < self.velocity_scale <= 1):
            raise ControlError(f"DiffIKOptions.velocity_scale must be in (0, 1], got {self.velocity_scale!r}")
        if not (np.isfinite(self.limit_margin_rad) and self.limit_margin_rad >= 0):
            raise ControlError(f"DiffIKOptions.limit_margin_rad must be >= 0 (rad), got {self.limit_margin_rad!r}")
        if isinstance(self.max_iterations, bool) or int(self.max_iterations) < 1:
            raise ControlError(f"DiffIKOptions.max_iterations must be >= 1, got {self.max_iterations!r}")


_DEFAULT = DiffIKOptions()


@dataclass(frozen=True)
class DiffIKResult:
    """Joint velocities (rad/s), the twist they give to first order (frame axes; m/s, rad/s), saturated joints."""

    qd: np.ndarray
    twist: np.ndarray
    saturated: tuple[int, ...]


def joint_bounds(robot: Robot, q: np.ndarray, dt: float, qd_prev: np.ndarray | None = None,
                 options: DiffIKOptions | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return the (lo, hi) joint-velocity bounds (rad/s) at ``q`` (rad) for a step of ``dt`` (s); see the module."""
    options = options or _DEFAULT
    lim = robot.limits
    v_max = lim.v_max * options.velocity_scale
    d_lo = np.maximum(q - lim.q_min - options.limit_margin_rad, 0.0)
    d_hi = np.maximum(lim.q_max - options.limit_margin_rad - q, 0.0)
    adt = lim.a_max * dt
    lo = -np.minimum(np.minimum(v_max, d_lo / dt), adt * (np.sqrt(0.25 + 2.0 * d_lo / (adt * dt)) - 0.5))
    hi = np.minimum(np.minimum(v_max, d_hi / dt), adt * (np.sqrt(0.25 + 2.0 * d_hi / (adt * dt)) - 0.5))
    if qd_prev is not None and options.use_acceleration_limits:
        da = lim.a_max * dt
        lo_a, hi_a = np.maximum(lo, qd_prev - da), np.minimum(hi, qd_prev + da)
        ok = lo_a <= hi_a  # where they conflict, position and velocity win
        if ok.all():
            return lo_a, hi_a
        lo, hi = np.where(ok, lo_a, lo), np.where(ok, hi_a, hi)
    return lo, hi


def solve_bounded_dls(J: np.ndarray, target: np.ndarray, lo: np.ndarray, hi: np.ndarray, damping: float,
                      max_iterations: int = 20) -> np.ndarray:
    """Return x minimising ||J x - target||^2 + damping^2 ||x||^2 with lo <= x <= hi (BVLS active set).

    Units are the caller's (here rad/s for x). ``lo <= hi`` must hold element-wise.
    """
    n = J.shape[1]
    H = J.T @ J
    H.flat[::n + 1] += damping**2
    g = J.T @ target
    x0 = np.linalg.solve(H, g)
    x = np.clip(x0, lo, hi)
    free = x == x0
    if free.all():
        return x
    for _ in range(max_iterations):
        # Solve on the free variables with the bound ones held.
        while True:
            xf = x.copy()
            if free.any():
                F = np.flatnonzero(free)
                rhs = g[F] - H[np.ix_(F, ~free)] @ x[~free]
                xf[F] = np.linalg.solve(H[np.ix_(F, F)], rhs)
            bad = free & ((xf < lo - 1e-15) | (xf > hi + 1e-15))
            if not bad.any():
                x = xf
                break
            # Step towards the free solution until the first variable reaches its bound; hold it there.
            with np.errstate(divide="ignore", invalid="ignore"):
                alpha = np.where(xf < lo, (lo - x) / (xf - x), (hi - x) / (xf - x))
            alpha = np.where(bad, np.clip(alpha, 0.0, 1.0), np.inf)
            k = int(np.argmin(alpha))
            x = x + alpha[k] * (xf - x)
            x[k] = lo[k] if xf[k] < lo[k] else hi[k]
            free[k] = False
            x = np.clip(x, lo, hi)
        # KKT: a held variable stays held only while the gradient pushes it against its bound.
        grad = H @ x - g
        release = ~free & (((x <= lo) & (grad < -1e-12)) | ((x >= hi) & (grad > 1e-12)))
        if not release.any():
            return x
        k = int(np.argmax(np.where(release, np.abs(grad), -1.0)))
        free[k] = True
    return x


def frame_twist(robot: Robot, q: np.ndarray, qd: np.ndarray, frame: str = CUT_SITE) -> np.ndarray:
    """Return the twist (frame axes: m/s, rad/s) of ``frame`` at ``q`` (rad) moving at ``qd`` (rad/s)."""
    return robot.jacobian(q, frame, "local") @ np.asarray(qd, dtype=float)


def twist_to_qd(robot: Robot, q: object, twist: object, dt: float, qd_prev: object | None = None,
                frame: str = CUT_SITE, options: DiffIKOptions | None = None) -> DiffIKResult:
    """Return the DiffIKResult: joint velocities (rad/s) at ``q`` (rad) giving ``frame`` the ``twist`` (own axes).

    ``twist`` is (vx, vy, vz, wx, wy, wz) in m/s and rad/s in ``frame``'s axes; ``dt`` (s) the step the velocities
    are held for; ``qd_prev`` (rad/s) the previous command, for the acceleration limits (None: none).
    """
    options = options or _DEFAULT
    q = np.asarray(q, dtype=float)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ControlError(f"q must be 6 finite joint angles (rad, shoulder_pan..wrist_3), got {q!r}")
    v = np.asarray(twist, dtype=float)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise ControlError(f"twist must be 6 finite numbers (vx, vy, vz m/s, wx, wy, wz rad/s), got {twist!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ControlError(f"dt must be a positive time step (s), got {dt!r}")
    prev = None if qd_prev is None else np.asarray(qd_prev, dtype=float)
    if prev is not None and (prev.shape != (6,) or not np.all(np.isfinite(prev))):
        raise ControlError(f"qd_prev must be 6 finite joint velocities (rad/s) or None, got {qd_prev!r}")
    J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.frame_id(frame), pin.ReferenceFrame.LOCAL)
    lo, hi = joint_bounds(robot, q, dt, prev, options)
    qd = solve_bounded_dls(J, v, lo, hi, options.damping, options.max_iterations)
    saturated = tuple(np.flatnonzero(((qd <= lo + 1e-12) | (qd >= hi - 1e-12)) & (hi > lo)).tolist())
    return DiffIKResult(qd=qd, twist=J @ qd, saturated=saturated)
