"""CameraModel algebra: projection and back-projection invert each other; scaling keeps rays; JSON round trip."""

import json
import re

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


def _write(tmp_path, d, name="camera.json"):
    path = tmp_path / name
    path.write_text(d if isinstance(d, str) else json.dumps(d))
    return path


@pytest.mark.parametrize("key, value, words", [
    ("fx", "abc", "'fx' must be a number"),
    ("fx", None, "'fx' must be a number"),
    ("fx", "300", "'fx' must be a number"),
    ("baseline", True, "'baseline' must be a number"),
    ("width", 720.5, "'width' must be a whole number"),
    ("height", [480], "'height' must be a number"),
    ("fy", -1.0, "fy must be positive"),
    ("T_world_left", [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "'T_world_left' must be a 4x4 array of numbers, got shape"),
    ("T_world_left", [["a"] * 4] * 4, "'T_world_left' must be a 4x4 array of numbers"),
    ("T_world_left", [[1, 0], [0]], "'T_world_left' must be a 4x4 array of numbers"),
    ("T_world_left", [[None] * 4] * 4, "'T_world_left' must be a 4x4 array of numbers"),
    ("T_world_left", [[float("nan")] * 4] * 4, "'T_world_left' must hold finite numbers"),
    ("T_world_left", "identity", "'T_world_left' must be a 4x4 array"),
])
def test_malformed_camera_json_names_the_file_and_key(tmp_path, key, value, words):
    d = {**CAM.to_dict(), key: value}
    path = _write(tmp_path, d)
    with pytest.raises(VisionError, match=re.escape(words)) as e:
        load_camera_json(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_camera_json_that_is_not_an_object_or_not_json(tmp_path):
    for content, words in (("[1, 2, 3]", "must hold a JSON object"), ("{fx: 1", "not valid JSON"),
                           ('{"width": 720}', "missing keys")):
        path = _write(tmp_path, content)
        with pytest.raises(VisionError, match=re.escape(words)) as e:
            load_camera_json(path)
        assert str(path) in str(e.value)
    png = tmp_path / "left.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    with pytest.raises(VisionError, match="not a JSON text file"):
        load_camera_json(png)
    with pytest.raises(VisionError, match="does not exist .*folder"):
        load_camera_json(tmp_path)
    with pytest.raises(VisionError, match="camera must be a JSON object"):
        CameraModel.from_dict([1, 2])


def test_camera_model_refuses_non_numbers():
    with pytest.raises(VisionError, match="fx must be a number"):
        CameraModel(width=720, height=480, fx="abc", fy=300.0, cx=359.5, cy=239.5, baseline=0.03)
    with pytest.raises(VisionError, match="width must be a positive integer"):
        CameraModel(width=True, height=480, fx=300.0, fy=300.0, cx=359.5, cy=239.5, baseline=0.03)
    # Integral floats for the size are fine in a file (e.g. written by another tool).
    assert CameraModel.from_dict({**CAM.to_dict(), "width": 720.0}) == CAM


def test_num_disparities_reaches_the_nearest_depth_in_multiples_of_16():
    from rosebot.vision.camera import NEAREST_DEPTH_M

    cam = CameraModel(width=720, height=480, fx=600.0, fy=600.0, cx=359.5, cy=239.5, baseline=0.03)
    assert cam.num_disparities() == 128  # 600 * 0.03 / 0.15 = 120 px
    assert cam.min_depth(cam.num_disparities()) <= NEAREST_DEPTH_M
    assert cam.min_depth(cam.num_disparities() - 16) > NEAREST_DEPTH_M  # the smallest that reaches it
    paper = CameraModel(width=720, height=480, fx=300.0, fy=300.0, cx=359.5, cy=239.5, baseline=0.03)
    assert paper.num_disparities() == 64  # the paper's range at f = 300 px
    assert cam.num_disparities(0.18) == 112  # exactly 100 px -> 112
    assert cam.scaled(360, 240).num_disparities() == 64
    with pytest.raises(VisionError, match="nearest_depth_m"):
        cam.num_disparities(0.0)
