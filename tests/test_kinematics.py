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


def test_tilted_camera_sees_the_jaws_and_the_approach_axis(robot, scene):
    """The optical axis turns 12 deg down from the approach about x; jaw centre and far approach axis are in view."""
    from rosebot.sim.render.renderer import camera_model

    q = np.array([0.3, -1.1, 1.4, -0.9, -1.2, 0.5])
    poses = robot.fk_frames(q, (CUT_SITE, LEFT_CAMERA_SITE, RIGHT_CAMERA_SITE))
    T_cut, T_left, T_right = poses[CUT_SITE], poses[LEFT_CAMERA_SITE], poses[RIGHT_CAMERA_SITE]
    R = T_cut[:3, :3].T @ T_left[:3, :3]  # optical frame in the cut frame
    assert np.allclose(R[:, 0], [1, 0, 0], atol=1e-9)  # turned about x only: the pair stays rectified
    tilt = np.arctan2(R[1, 2], R[2, 2])  # the optical axis leans toward +y, the jaws' side
    assert tilt == pytest.approx(np.deg2rad(12.0), abs=1e-6)
    assert np.allclose(T_left[:3, :3], T_right[:3, :3], atol=1e-12)
    cam = camera_model(scene.model)
    assert (cam.width, cam.height, cam.fx, cam.baseline) == (720, 480, pytest.approx(600.0), pytest.approx(0.03))
    to_cam = np.linalg.inv(T_left)
    jaw = (to_cam @ T_cut[:, 3])[:3]
    far = (to_cam @ (T_cut @ np.array([0.0, 0.0, 5.0, 1.0])))[:3]  # 5 m ahead on the approach axis
    (u_j, v_j), (u_f, v_f) = cam.project(np.stack([jaw, far]))
    assert 0 <= u_j < cam.width and cam.height / 2 < v_j < cam.height - 60  # the jaws: low in the image
    assert 0 <= u_f < cam.width and 60 < v_f < cam.height / 2  # where the cutter goes: high in the image
