"""Cut-pose IK: the cut frame's conventions, convergence on reachable poses, nearest solution, Unreachable."""

import numpy as np
import pytest

from rosebot.control.bench import ik_study
from rosebot.control.errors import ControlError
from rosebot.control.ik import (
    CutTarget,
    IKOptions,
    IKSolution,
    Unreachable,
    cut_ik_solutions,
    pose_error,
    solve_cut_ik,
    solve_pose_ik,
)
from rosebot.control.robot import Robot


@pytest.fixture(scope="module")
def robot():
    return Robot()


def _target_from(robot, q):
    T = robot.fk(q)
    return CutTarget(T[:3, 3], T[:3, 1], T[:3, 2]), T


def test_cut_frame_conventions():
    t = CutTarget([0.5, 0.0, 0.1], [0, 0, 2.0], [1.0, 0.0, 0.3])
    assert np.allclose(t.tangent, [0, 0, 1]) and np.allclose(t.approach, [1, 0, 0])  # made unit and ⟂
    for sign in (1, -1):
        for roll in (0.0, 0.4):
            T = t.frame(roll, sign)
            R = T[:3, :3]
            assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
            assert np.allclose(R[:, 1], sign * t.tangent)  # the cutting-plane normal is the tangent
            assert np.isclose(np.arccos(np.clip(R[:, 2] @ t.approach, -1, 1)), roll)  # roll about the branch
    assert np.allclose(t.offset(0.05), [0.45, 0.0, 0.1])


def test_cut_target_validation():
    with pytest.raises(ControlError, match="parallel"):
        CutTarget([0.5, 0, 0], [0, 0, 1], [0, 0.01, 1])
    with pytest.raises(ControlError, match="tangent"):
        CutTarget([0.5, 0, 0], [0, 0, 0], [1, 0, 0])
    with pytest.raises(ControlError, match="point"):
        CutTarget([0.5, 0], [0, 0, 1], [1, 0, 0])
    with pytest.raises(ControlError, match="diameter_m"):
        CutTarget([0.5, 0, 0], [0, 0, 1], [1, 0, 0], diameter_m=-1.0)
    with pytest.raises(ControlError, match="n_seeds"):
        IKOptions(n_seeds=0)
    with pytest.raises(ControlError, match="tangent_signs"):
        IKOptions(tangent_signs=(2,))


def test_reachable_poses_converge_within_tolerance(robot):
    rng = np.random.default_rng(0)
    opts = IKOptions()
    solved = 0
    for _ in range(40):
        q_true = robot.random_configuration(rng)
        if np.linalg.svd(robot.jacobian(q_true), compute_uv=False)[-1] < opts.min_singular_value:
            continue
        target, _ = _target_from(robot, q_true)
        sol = solve_cut_ik(robot, target, robot.random_configuration(rng), rng, opts)
        assert isinstance(sol, IKSolution), sol
        solved += 1
        T = robot.fk(sol.q)
        assert np.linalg.norm(T[:3, 3] - target.point) < opts.position_tol_m
        assert abs(abs(T[:3, 1] @ target.tangent) - 1) < opts.rotation_tol_rad  # plane ⟂ branch
        roll = np.arccos(np.clip(T[:3, 2] @ target.approach, -1, 1))
        assert roll <= opts.max_roll_rad + opts.rotation_tol_rad  # jaws face the branch from the approach side
        assert pose_error(T, target.frame(sol.roll_rad, sol.tangent_sign))[1] < opts.rotation_tol_rad
        assert robot.within_limits(sol.q)
    assert solved >= 30


def test_solutions_are_sorted_nearest_first(robot):
    rng = np.random.default_rng(1)
    q_true = np.array([0.2, -1.3, 1.7, -1.8, -1.4, 0.3])
    target, _ = _target_from(robot, q_true)
    sols = cut_ik_solutions(robot, target, q_true + 0.05, rng)
    assert isinstance(sols, list) and len(sols) >= 2
    d = [np.linalg.norm(s.q - (q_true + 0.05)) for s in sols]
    assert d == sorted(d)
    assert d[0] < 0.3  # the solution beside the current configuration, not another branch of the IK


def test_beyond_reach_is_unreachable_with_the_residual(robot):
    target = CutTarget([2.0, 0.0, 0.2], [0, 0, 1], [1, 0, 0])
    res = solve_cut_ik(robot, target, np.zeros(6), np.random.default_rng(0))
    assert isinstance(res, Unreachable) and not res
    assert res.stage == "ik" and "converged" in res.reason
    assert res.position_error_m > 0.5  # the arm reaches ~1.1 m; the point is 2 m out


def test_too_thick_is_unreachable(robot):
    target = CutTarget([0.5, 0.0, 0.1], [0, 0, 1], [1, 0, 0], diameter_m=0.02)
    res = solve_cut_ik(robot, target, np.zeros(6), np.random.default_rng(0))
    assert isinstance(res, Unreachable) and "jaw opening" in res.reason


def test_collision_check_rules_solutions_out(robot):
    rng = np.random.default_rng(2)
    target, _ = _target_from(robot, np.array([0.2, -1.3, 1.7, -1.8, -1.4, 0.3]))
    res = solve_cut_ik(robot, target, np.zeros(6), rng, collision_check=lambda q: ["wall"])
    assert isinstance(res, Unreachable) and res.collisions == ("wall",) and "collide" in res.reason


def test_pose_ik_from_a_nearby_seed(robot):
    q_true = np.array([-0.4, -1.0, 1.2, -1.5, -1.6, 0.8])
    T = robot.fk(q_true)
    sol = solve_pose_ik(robot, T, q_true + 0.1)
    assert isinstance(sol, IKSolution)
    assert np.allclose(sol.q, q_true, atol=1e-6)
    assert pose_error(robot.fk(sol.q), T)[0] < 1e-8  # polished well below the 1e-4 m tolerance


def test_ik_study_success_rate(robot):
    study = ik_study(robot, n=30, seed=3)
    assert study["success_rate_regular_targets"] >= 0.95 and study["success_rate"] >= 0.9
    assert study["max_position_error_m"] < 1e-4 and study["max_rotation_error_rad"] < 1e-3
