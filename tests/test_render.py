"""Rendering against ground truth the simulator knows exactly: pinhole projection, disparity, metric depth."""

import numpy as np
import pytest
import trimesh

from rosebot.sim.errors import SimError
from rosebot.sim.render.renderer import Renderer, camera_model, camera_pose
from rosebot.sim.world.scene import BranchMesh, PlantGeometry, build_scene


def _world_from_cam(scene, p_cam):
    """World point of a point given in the HOME left optical frame."""
    from rosebot.sim.world.scene import HOME_Q

    scene.set_arm(HOME_Q)
    T = camera_pose(scene.data)
    return T[:3, :3] @ np.asarray(p_cam) + T[:3, 3], T


@pytest.fixture(scope="module")
def sphere_scene():
    probe = build_scene()
    p_cam = np.array([0.04, -0.03, 0.40])
    center, _ = _world_from_cam(probe, p_cam)
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.012)
    # The plant frame is the world frame shifted to the crown position; put the sphere's centre there.
    plant = PlantGeometry(branches=[BranchMesh(1, sphere)], position=tuple(center))
    scene = build_scene([plant])
    renderer = Renderer(scene)
    frame = renderer.stereo()
    yield scene, renderer, frame, p_cam
    renderer.close()


def test_camera_model_from_mjcf():
    cam = camera_model(build_scene().model)
    assert (cam.width, cam.height) == (720, 480)
    assert cam.baseline == pytest.approx(0.03, abs=1e-9)
    assert cam.fx == pytest.approx(600.0, rel=1e-6)
    # The camera's own matching range covers the tool tip, 0.15 m in front of the cameras.
    assert cam.fx * cam.baseline / 0.15 <= cam.num_disparities() == 128


def test_sphere_projects_where_pinhole_says(sphere_scene):
    _, _, frame, p_cam = sphere_scene
    vs, us = np.nonzero(frame.segmentation == 1)
    assert len(us) > 200
    expected = frame.camera.project(p_cam)[0]
    np.testing.assert_allclose([us.mean(), vs.mean()], expected, atol=0.5)


def test_disparity_matches_column_shift(sphere_scene):
    _, renderer, frame, p_cam = sphere_scene
    right_seg = renderer.segmentation("arm/right_camera")
    vl, ul = np.nonzero(frame.segmentation == 1)
    vr, ur = np.nonzero(right_seg == 1)
    shift = ul.mean() - ur.mean()
    d = frame.camera.fx * frame.camera.baseline / p_cam[2]
    assert shift == pytest.approx(d, abs=0.5)
    assert vl.mean() == pytest.approx(vr.mean(), abs=0.1)  # rectified: same rows


def test_depth_is_metres(sphere_scene):
    _, _, frame, p_cam = sphere_scene
    u, v = np.round(frame.camera.project(p_cam)[0]).astype(int)
    # The sphere's front surface along the ray through its centre: distance |p| - r, z scaled by the ray.
    ray = p_cam / np.linalg.norm(p_cam)
    z_front = (np.linalg.norm(p_cam) - 0.012) * ray[2]
    assert frame.depth[v, u] == pytest.approx(z_front, abs=1e-3)
    # The same depth gives the disparity of StereoFrame.disparity.
    assert frame.disparity[v, u] == pytest.approx(frame.camera.fx * 0.03 / frame.depth[v, u])


def test_box_face_depth_is_exact():
    probe = build_scene()
    z = 0.5
    center, T = _world_from_cam(probe, np.array([0.0, 0.0, z + 0.05]))
    box = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    box.apply_transform(np.block([[T[:3, :3], np.zeros((3, 1))], [np.zeros((1, 3)), 1]]))
    scene = build_scene([PlantGeometry(branches=[BranchMesh(1, box)], position=tuple(center))])
    with Renderer(scene) as r:
        frame = r.stereo()
    inner = frame.depth[230:250, 350:370]
    np.testing.assert_allclose(inner, z, atol=2e-4)
    assert np.isfinite(frame.depth).all() or np.isinf(frame.depth).any()


def test_same_seed_same_images():
    a = build_scene(seed=3)
    b = build_scene(seed=3)
    with Renderer(a, 180, 120) as ra, Renderer(b, 180, 120) as rb:
        fa, fb = ra.stereo(), rb.stereo()
    np.testing.assert_array_equal(fa.left, fb.left)
    np.testing.assert_array_equal(fa.depth, fb.depth)


def test_low_resolution_rescales_intrinsics():
    with Renderer(build_scene(), 360, 240) as r:
        frame = r.stereo()
    assert frame.left.shape == (240, 360, 3)
    assert frame.camera.fx == pytest.approx(300.0, rel=1e-6)


def test_bad_input_names_the_argument():
    with pytest.raises(SimError, match="env"):
        build_scene(env="moon")
    with pytest.raises(SimError, match="branches"):
        PlantGeometry(branches=[])
    scene = build_scene()
    with pytest.raises(SimError, match="width and height"):
        Renderer(scene, width=0, height=100)
    with Renderer(scene, 90, 60) as r, pytest.raises(SimError, match="cameras are"):
        r.rgb("no_such_camera")
    with pytest.raises(SimError, match="sites are"):
        scene.site_pose("nope")


def test_msaa_smooths_rgb_edges_and_keeps_depth_and_labels_exact(sphere_scene):
    from scipy import ndimage

    scene = sphere_scene[0]
    with Renderer(scene, 360, 240) as plain, Renderer(scene, 360, 240, msaa=4) as smooth:
        a, b = plain.stereo(), smooth.stereo()
        geoms = plain.geom_ids()
    np.testing.assert_array_equal(a.segmentation, b.segmentation)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert b.segmentation.max() == 1  # the sphere is labelled, and labels are never blended
    changed = np.abs(a.left.astype(int) - b.left.astype(int)).max(axis=2) > 8
    assert changed.sum() > 50
    edges = (geoms != ndimage.grey_erosion(geoms, size=3)) | (geoms != ndimage.grey_dilation(geoms, size=3))
    near_edge = ndimage.binary_dilation(edges, iterations=1)
    assert changed[near_edge].sum() >= 0.9 * changed.sum()  # anti-aliasing changes the edges, not the surfaces


def test_msaa_must_be_a_sample_count():
    scene = build_scene()
    for bad in (3, -1, True, 2.0):
        with pytest.raises(SimError, match="msaa must be one of"):
            Renderer(scene, 90, 60, msaa=bad)


def test_closing_a_renderer_leaves_the_others_images_fresh():
    from rosebot.sim.world.scene import ARM_PREFIX

    scene = build_scene()
    a, b = Renderer(scene, 180, 120), Renderer(scene, 180, 120)
    view = a.view()
    b.stereo(depth=False, segmentation=False)  # b's context is current now
    a.close()  # frees a's GL objects: they must not be b's
    a = Renderer(scene, 180, 120)
    b.close()  # while the new a's context is current
    try:
        np.testing.assert_array_equal(a.view(), view)
        assert np.abs(a.rgb(ARM_PREFIX + "left_camera").astype(int) - view).mean() > 5  # not a stale buffer
    finally:
        a.close()
