"""Pinocchio's kinematics of the one MJCF agree with MuJoCo's: cut_point, both camera frames, Jacobians."""

import mujoco
import numpy as np
import pytest

from rosebot.control.frames import CUT_SITE, LEFT_CAMERA, LEFT_CAMERA_SITE, RIGHT_CAMERA, RIGHT_CAMERA_SITE
from rosebot.control.robot import Robot
from rosebot.sim.render.renderer import camera_pose
from rosebot.sim.world.scene import ARM_PREFIX, build_scene


@pytest.fixture(scope="module")
def robot():
    return Robot()


@pytest.fixture(scope="module")
def scene():
    return build_scene([])


def test_fk_matches_mujoco_at_100_random_configurations(robot, scene):
    rng = np.random.default_rng(0)
    T_wb = scene.T_world_base
    sites = (CUT_SITE, LEFT_CAMERA_SITE, RIGHT_CAMERA_SITE)
    for _ in range(100):
        q = robot.random_configuration(rng, span=2 * np.pi)
        scene.set_arm(q)
        poses = robot.fk_frames(q, sites)
        for site in sites:
            T_mj = scene.site_pose(ARM_PREFIX + site)
            T_pin = T_wb @ poses[site]
            assert np.max(np.abs(T_mj[:3, 3] - T_pin[:3, 3])) < 1e-6, site
            assert np.max(np.abs(T_mj[:3, :3] - T_pin[:3, :3])) < 1e-6, site
        # The MuJoCo cameras' optical frames are the camera sites of the same name.
        for cam, site in ((LEFT_CAMERA, LEFT_CAMERA_SITE), (RIGHT_CAMERA, RIGHT_CAMERA_SITE)):
            T_cam = camera_pose(scene.data, ARM_PREFIX + cam)
            assert np.allclose(T_cam, T_wb @ poses[site], atol=1e-6), cam


def test_jacobian_matches_mujoco(robot, scene):
    rng = np.random.default_rng(1)
    m, d = scene.model, scene.data
    sid = m.site(ARM_PREFIX + CUT_SITE).id
    dofs = [m.joint(ARM_PREFIX + n).dofadr[0] for n in robot.model.names[1:]]
    for _ in range(20):
        q = robot.random_configuration(rng)
        scene.set_arm(q)
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, sid)
        J = robot.jacobian(q)  # base frame axes = world axes (the base is not rotated)
        assert np.allclose(J[:3], jacp[:, dofs], atol=1e-9)
        assert np.allclose(J[3:], jacr[:, dofs], atol=1e-9)


@pytest.mark.parametrize("frame", [CUT_SITE, LEFT_CAMERA_SITE])
def test_jacobian_matches_finite_differences(robot, frame):
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(10):
        q = robot.random_configuration(rng)
        J = robot.jacobian(q, frame)
        T0 = robot.fk(q, frame)
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            Tp, Tm = robot.fk(q + dq, frame), robot.fk(q - dq, frame)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T0[:3, :3].T  # skew(omega)
            w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
            assert np.allclose(J[:3, j], v, atol=1e-6)
            assert np.allclose(J[3:, j], w, atol=1e-6)


def test_local_jacobian_is_the_rotated_world_one(robot):
    q = np.array([0.3, -1.1, 1.4, -0.9, -1.2, 0.5])
    R = robot.fk(q)[:3, :3]
    J_w, J_l = robot.jacobian(q), robot.jacobian(q, reference="local")
    assert np.allclose(J_l[:3], R.T @ J_w[:3]) and np.allclose(J_l[3:], R.T @ J_w[3:])
