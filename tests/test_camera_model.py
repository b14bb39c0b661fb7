"""CameraModel algebra: projection and back-projection invert each other; scaling keeps rays; JSON round trip."""

import numpy as np
import pytest

from rosebot.vision.camera import CameraModel, StereoFrame, load_camera_json, save_camera_json
from rosebot.vision.errors import VisionError

CAM = CameraModel(width=720, height=480, fx=300.0, fy=300.0, cx=359.5, cy=239.5, baseline=0.03)


def test_project_backproject_round_trip():
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-0.2, 0.2, 50), rng.uniform(-0.2, 0.2, 50), rng.uniform(0.15, 1.5, 50)])
    uv = CAM.project(p)
    back = CAM.backproject(uv[:, 0], uv[:, 1], p[:, 2])
    np.testing.assert_allclose(back, p, atol=1e-12)


def test_principal_point_and_K():
    np.testing.assert_allclose(CAM.project(np.array([0.0, 0.0, 1.0])), [[359.5, 239.5]])
    np.testing.assert_allclose(CAM.K @ np.array([0.1, -0.2, 1.0]), [*CAM.project(np.array([0.1, -0.2, 1.0]))[0], 1])


def test_disparity_depth_inverse_and_tool_tip_coverage():
    z = np.array([0.15, 0.3, 1.0])
    np.testing.assert_allclose(CAM.disparity_to_depth(CAM.depth_to_disparity(z)), z)
    # The tool tip at 0.15 m must be within 64 disparities (the paper's StereoBM setting).
    assert CAM.depth_to_disparity(np.array([0.15]))[0] <= 64
    assert CAM.min_depth(64) <= 0.15
    assert np.isnan(CAM.depth_to_disparity(np.array([np.inf, 0.0, -1.0]))).all()


def test_scaled_keeps_rays():
    half = CAM.scaled(360, 240)
    p = np.array([[0.05, -0.02, 0.4]])
    u_full = CAM.project(p)[0]
    u_half = half.project(p)[0]
    np.testing.assert_allclose((u_full + 0.5) / 2 - 0.5, u_half, atol=1e-12)


def test_json_round_trip(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 0.3]
    save_camera_json(tmp_path / "camera.json", CAM, T)
    cam, T2 = load_camera_json(tmp_path / "camera.json")
    assert cam == CAM
    np.testing.assert_allclose(T2, T)


@pytest.mark.parametrize("field,value", [("width", 0), ("height", -5), ("fx", 0.0), ("baseline", -0.03)])
def test_bad_camera_values_name_the_field(field, value):
    kwargs = dict(width=720, height=480, fx=300.0, fy=300.0, cx=359.5, cy=239.5, baseline=0.03)
    kwargs[field] = value
    with pytest.raises(VisionError, match=field):
        CameraModel(**kwargs)


def test_stereo_frame_checks_shapes():
    img = np.zeros((480, 720, 3), np.uint8)
    with pytest.raises(VisionError, match="right"):
        StereoFrame(left=img, right=img[:, :, 0], camera=CAM, T_world_cam=np.eye(4))
    with pytest.raises(VisionError, match="points_cam"):
        CAM.project(np.zeros((3, 2)))
