"""View poses: look_at's algebra, and IK that puts the left camera where asked, looking at the target."""

import numpy as np
import pytest

from rosebot.control.errors import ControlError
from rosebot.control.frames import LEFT_CAMERA_SITE
from rosebot.control.ik import IKSolution
from rosebot.control.robot import Robot
from rosebot.control.view_ik import look_at, solve_view_ik
from rosebot.sim.world.scene import HOME_Q


def test_look_at_is_a_rotation_pointing_at_the_target():
    T = look_at([0.1, 0.2, 0.5], [0.6, -0.1, 0.2])
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    d = np.array([0.5, -0.3, -0.3])
    np.testing.assert_allclose(R[:, 2], d / np.linalg.norm(d))
    assert R[2, 1] < 0  # image down points toward the ground
    assert abs(R[2, 0]) < 1e-12  # image rows stay level
    with pytest.raises(ControlError, match="differ"):
        look_at([0, 0, 0], [0, 0, 0])


def test_view_ik_puts_the_camera_at_the_eye():
    robot = Robot()
    eye, target = np.array([0.1, 0.1, 0.25]), np.array([0.55, 0.0, 0.05])
    sol = solve_view_ik(robot, eye, target, HOME_Q, np.random.default_rng(0))
    assert isinstance(sol, IKSolution)
    T = robot.fk(sol.q, LEFT_CAMERA_SITE)
    np.testing.assert_allclose(T[:3, 3], eye, atol=1e-4)
    np.testing.assert_allclose(T[:3, :3], look_at(eye, target)[:3, :3], atol=2e-3)
