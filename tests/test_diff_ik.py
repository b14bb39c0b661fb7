"""Differential IK (rosebot.control.diff_ik): the Jacobian, the twist it reproduces, the limits it keeps."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import lsq_linear

from rosebot.control.diff_ik import DiffIKOptions, frame_twist, joint_bounds, solve_bounded_dls, twist_to_qd
from rosebot.control.errors import ControlError
from rosebot.control.frames import CUT_SITE
from rosebot.control.robot import Robot

#: A well-conditioned working pose (rad): the UR's "elbow up" pose (smallest Jacobian singular value 0.21).
Q_WORK = np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0])


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def _local_displacement(robot: Robot, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Return log6(T(q0)^-1 T(q1)): the displacement of cut_point in its own axes (m, rad)."""
    T0, T1 = pin.SE3(robot.fk(q0)), pin.SE3(robot.fk(q1))
    return pin.log6(T0.actInv(T1)).vector


def test_local_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(0)
    eps = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng)
        J = robot.jacobian(q, CUT_SITE, "local")
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps
            fd = _local_displacement(robot, q, q + dq) / eps
            np.testing.assert_allclose(J[:, i], fd, atol=2e-5)
        qd = rng.normal(size=6)
        np.testing.assert_allclose(frame_twist(robot, q, qd), J @ qd)


def test_commanded_twist_is_reproduced_to_first_order(robot):
    twist = np.array([0.05, -0.02, 0.08, 0.1, -0.2, 0.3])
    res = twist_to_qd(robot, Q_WORK, twist, dt=0.002, options=DiffIKOptions(damping=0.0))
    assert res.saturated == ()
    np.testing.assert_allclose(res.twist, twist, atol=1e-9)
    # Holding qd for h moves the frame by twist * h + O(h^2): the error shrinks 10x per 10x shorter step.
    errs = [np.linalg.norm(_local_displacement(robot, Q_WORK, Q_WORK + res.qd * h) / h - twist) for h in (1e-2, 1e-3)]
    assert errs[1] < 0.15 * errs[0]
    assert errs[1] < 2e-3
    # The default damping costs little of the twist at a working pose.
    damped = twist_to_qd(robot, Q_WORK, twist, dt=0.002)
    assert np.linalg.norm(damped.twist - twist) < 2e-3 * np.linalg.norm(twist)


def test_bounded_solver_is_optimal_against_scipy():
    rng = np.random.default_rng(1)
    for _ in range(200):
        J, b = rng.normal(size=(6, 6)), 3 * rng.normal(size=6)
        lo, hi = -rng.uniform(0, 1, 6), rng.uniform(0, 1, 6)
        x = solve_bounded_dls(J, b, lo, hi, damping=0.1)
        A, bb = np.vstack([J, 0.1 * np.eye(6)]), np.concatenate([b, np.zeros(6)])
        y = lsq_linear(A, bb, bounds=(lo, hi), method="bvls", tol=1e-14).x
        assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        assert np.sum((A @ x - bb) ** 2) <= np.sum((A @ y - bb) ** 2) + 1e-10


def test_velocity_limits_hold_for_any_twist(robot):
    big = np.array([5.0, -5.0, 5.0, 20.0, 20.0, -20.0])
    opts = DiffIKOptions(velocity_scale=0.5)
    res = twist_to_qd(robot, Q_WORK, big, dt=0.002, options=opts)
    assert np.all(np.abs(res.qd) <= 0.5 * robot.limits.v_max + 1e-12)
    assert res.saturated  # the twist cannot be had within the limits


def test_position_limits_hold_while_driven_into_them(robot):
    """Commanding, step after step, the twist that would turn the elbow past its limit stops it short of it."""
    dt, margin = 0.002, 0.02
    q = Q_WORK.copy()
    q[2] = robot.limits.q_max[2] - 0.6
    opts = DiffIKOptions(limit_margin_rad=margin)
    qd_prev = np.zeros(6)
    for _ in range(1500):
        push = robot.jacobian(q, CUT_SITE, "local") @ np.eye(6)[2]  # the twist the elbow alone gives
        res = twist_to_qd(robot, q, push, dt, qd_prev, options=opts)
        assert np.all(np.abs(res.qd) <= robot.limits.v_max + 1e-12)
        dqd = np.abs(res.qd - qd_prev)
        others = np.arange(6) != 2
        assert np.all(dqd[others] <= robot.limits.a_max[others] * dt + 1e-9)
        # The braking joint keeps its acceleration limit but where the last steps before the limit conflict.
        assert dqd[2] <= 2 * robot.limits.a_max[2] * dt
        q = q + res.qd * dt
        qd_prev = res.qd
        assert q[2] <= robot.limits.q_max[2] - margin + 1e-9
    assert q[2] > robot.limits.q_max[2] - margin - 0.01  # it got there, and stopped


def test_joint_bounds_brake_before_the_limit(robot):
    q = Q_WORK.copy()
    q[0] = robot.limits.q_max[0] - 0.02 - 0.01  # 0.01 rad left before the margin
    a, dt = robot.limits.a_max[0], 0.1
    lo, hi = joint_bounds(robot, q, dt=dt)
    # Braking at a_max in steps of dt from hi stops within the 0.01 rad left.
    v, travelled = hi[0], 0.0
    while v > 1e-12:
        travelled += v * dt
        v -= a * dt
    assert 0 < hi[0] <= 0.01 / dt and travelled <= 0.01 + 1e-12
    assert lo[0] == pytest.approx(-robot.limits.v_max[0])


def test_bad_input_names_the_argument(robot):
    with pytest.raises(ControlError, match="twist"):
        twist_to_qd(robot, Q_WORK, np.zeros(5), 0.002)
    with pytest.raises(ControlError, match="dt"):
        twist_to_qd(robot, Q_WORK, np.zeros(6), 0.0)
    with pytest.raises(ControlError, match="q must"):
        twist_to_qd(robot, np.full(6, np.nan), np.zeros(6), 0.002)
    with pytest.raises(ControlError, match="qd_prev"):
        twist_to_qd(robot, Q_WORK, np.zeros(6), 0.002, qd_prev=np.zeros(3))
    with pytest.raises(ControlError, match="velocity_scale"):
        DiffIKOptions(velocity_scale=0.0)
