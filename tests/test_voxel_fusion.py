"""Volumetric fusion and the 3D skeleton (rosebot.vision.voxel_fusion, .skeleton3d) against exact ground truth.

Two scenes: a rod above the ground ray-cast exactly here (depth and mask per pixel, no renderer), and a
seeded bush rendered by the simulator from the survey ring with its true labels and depth.
"""

import cv2
import numpy as np
import pytest

from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError
from rosebot.vision.model_metrics import model_scores, plant_from_arrays
from rosebot.vision.reconstruction import Reconstruction
from rosebot.vision.skeleton3d import skeleton_model, volumetric_model
from rosebot.vision.voxel_fusion import Cylinder, FusionView, fuse_views, width_px_image

ROD_XY, ROD_R, ROD_Z = np.array([0.55, 0.0]), 0.005, (0.10, 0.50)
BOUNDS = Cylinder((0.55, 0.0), 0.3, 0.0, 1.0)


def _look_at(eye, target):
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


def _rod_view(T, camera):
    """Return the FusionView of a vertical rod (radius 5 mm, z 0.1-0.5 m) over the ground, ray-cast exactly."""
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(float)
    d = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1) @ T[:3, :3].T
    o = T[:3, 3]
    # Rod: |o_xy + t d_xy - c|^2 = r^2; t is the z-depth since the camera ray has z = 1.
    oc = o[:2] - ROD_XY
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = 2 * (oc[0] * d[..., 0] + oc[1] * d[..., 1])
    c = oc @ oc - ROD_R ** 2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore"):
        t_rod = (-b - np.sqrt(disc)) / (2 * a)
    z_hit = o[2] + t_rod * d[..., 2]
    rod = (disc > 0) & (t_rod > 0) & (z_hit >= ROD_Z[0]) & (z_hit <= ROD_Z[1])
    with np.errstate(divide="ignore"):
        t_ground = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
    depth = np.where(rod, t_rod, t_ground)
    rgb = np.where(rod[..., None], np.array([120, 80, 40], np.uint8), np.array([40, 140, 40], np.uint8))
    return FusionView(rgb=rgb.astype(np.uint8), branch=rod, depth=depth, camera=camera, T_world_cam=T)


@pytest.fixture(scope="module")
def rod_views():
    camera = CameraModel(width=320, height=240, fx=300.0, fy=300.0, cx=159.5, cy=119.5, baseline=0.03)
    views = []
    for a in np.deg2rad([0.0, 50.0, -50.0, 100.0]):
        eye = np.array([*(ROD_XY + 0.55 * np.array([-np.cos(a), np.sin(a)])), 0.4])
        views.append(_rod_view(_look_at(eye, [*ROD_XY, 0.3]), camera))
    return views


def _rod_truth():
    z = np.linspace(*ROD_Z, 41)
    return plant_from_arrays([np.column_stack([np.full(41, ROD_XY[0]), np.full(41, ROD_XY[1]), z])],
                             [np.full(41, ROD_R)], [None])


def test_a_rod_seen_from_four_sides_is_one_branch_on_its_axis(rod_views):
    model = volumetric_model(rod_views, BOUNDS)
    assert isinstance(model, Reconstruction) and model.frame == "world" and model.z_up
    assert len(model.branches) == 1 and model.roots == (0,) and model.branches[0].parent is None
    b = model.branches[0]
    off_axis = np.linalg.norm(b.points[:, :2] - ROD_XY, axis=1)
    # 3 mm voxels: the axis lies on a voxel edge; the path may end at a corner of the end cap
    assert np.median(off_axis) < 0.0025 and np.percentile(off_axis, 95) < 0.004 and off_axis.max() < 0.008
    assert b.length_m == pytest.approx(0.4, abs=0.02) and b.points[0, 2] < b.points[-1, 2]  # base to tip
    assert np.median(b.radii) == pytest.approx(ROD_R, abs=0.0015)
    assert np.all(np.abs(b.colours.mean(0) * 255 - (120, 80, 40)) < 3)  # the rod's colour, not the ground's
    s = model_scores(model, _rod_truth())
    assert s.f1 == 1.0 and s.completeness[0.005] > 0.9 and s.diameter_error_m < 0.002


def test_wood_one_view_alone_sees_is_carved_by_the_views_that_see_through_it(rod_views):
    v0 = rod_views[0]
    spot = np.array([0.50, 0.12, 0.30])  # 13 cm beside the rod, in front of the ground in every view
    pc = np.linalg.inv(v0.T_world_cam) @ np.append(spot, 1.0)
    u, v = v0.camera.project(pc[None, :3])[0]
    vv, uu = np.mgrid[0 : v0.camera.height, 0 : v0.camera.width]
    blob = (uu - u) ** 2 + (vv - v) ** 2 <= 6.0 ** 2
    fake = FusionView(rgb=v0.rgb, branch=v0.branch | blob, depth=np.where(blob, pc[2], v0.depth),
                      camera=v0.camera, T_world_cam=v0.T_world_cam)
    grid_alone = fuse_views([fake], BOUNDS)
    grid_all = fuse_views([fake, *rod_views[1:]], BOUNDS)
    near = np.linalg.norm(grid_alone.centres - spot, axis=1) < 0.02
    assert grid_alone.occupied[near].sum() > 10  # alone, the blob is wood
    near_all = np.linalg.norm(grid_all.centres - spot, axis=1) < 0.02
    assert near_all.sum() > 10 and not grid_all.occupied[near_all].any() and grid_all.free[near_all].min() >= 2
    model = skeleton_model(grid_all)
    assert min(np.linalg.norm(b.points - spot, axis=1).min() for b in model.branches) > 0.05
    assert len(model.branches) == 1


def test_width_evidence_is_the_masks_width_across_the_branch():
    mask = np.zeros((40, 60), bool)
    mask[10:17, 5:55] = True  # a bar 7 px wide
    mask[25:28, 5:55] = True  # and one 3 px wide
    w = width_px_image(mask)
    assert np.all(w[13, 10:50] == pytest.approx(7.0, abs=0.5)) and np.all(w[26, 10:50] == pytest.approx(3.0, abs=0.5))
    assert w[~mask].max() == 0.0


def test_bad_input_is_refused_with_the_argument_named(rod_views):
    v = rod_views[0]
    with pytest.raises(VisionError, match="FusionView.depth"):
        FusionView(rgb=v.rgb, branch=v.branch, depth=v.depth[:-1], camera=v.camera, T_world_cam=v.T_world_cam)
    with pytest.raises(VisionError, match="FusionView.branch"):
        FusionView(rgb=v.rgb, branch=v.branch * 2.0, depth=v.depth, camera=v.camera, T_world_cam=v.T_world_cam)
    with pytest.raises(VisionError, match="T_world_cam"):
        FusionView(rgb=v.rgb, branch=v.branch, depth=v.depth, camera=v.camera, T_world_cam=np.eye(3))
    with pytest.raises(VisionError, match="views"):
        fuse_views([], BOUNDS)
    with pytest.raises(VisionError, match="bounds"):
        fuse_views([v], (0.55, 0.0, 0.3))
    with pytest.raises(VisionError, match="voxel_m"):
        fuse_views([v], BOUNDS, voxel_m=0.0)
    with pytest.raises(VisionError, match="free_weight"):
        fuse_views([v], BOUNDS, free_weight=1.0)
    with pytest.raises(VisionError, match="radius_m"):
        Cylinder((0.0, 0.0), -1.0)
    with pytest.raises(VisionError, match="spur_m"):
        skeleton_model(fuse_views([v], BOUNDS), spur_m=-1.0)


# -- a rendered bush ------------------------------------------------------------------------------------------

#: The survey ring of an episode (sim/episodes/episode.py): the eye 0.28 m from the arm's base towards the bush,
#: turned by these bearings, 0.85 m up, looking at the bush's axis 0.32 m up; the base 0.56 m from the bush.
RING_BEARINGS_DEG = (0.0, 35.0, -35.0, 55.0, -55.0)
#: Measured on this scene (seed 2, brick_wall, winter, 5 views, 3 mm voxels, true labels and depth): 3D branch
#: F1 1.0 and parent correctness 0.71; the bars leave room for other platforms' rendering.
MIN_F1, MIN_PARENT = 0.9, 0.6


@pytest.fixture(scope="module")
def bush():
    from rosebot.sim.datasets.rig import DatasetRig, look_at
    from rosebot.sim.world.environments import PLANT_SITE
    from rosebot.sim.world.plant_generator import generate_plant

    skeleton = generate_plant(np.random.default_rng(2), season="winter")
    rig = DatasetRig.build(skeleton, "brick_wall", 2, 0.6, randomize=False, cutter=False)
    try:
        plant = np.asarray(PLANT_SITE, float)
        base = plant - 0.56 * np.array([1.0, 0.0])
        views = []
        for a in np.deg2rad(RING_BEARINGS_DEG):
            eye = np.array([*(base + 0.28 * np.array([np.cos(a), np.sin(a)])), 0.85])
            T = look_at(eye, np.array([*plant, 0.32]), 0.0)
            rig.set_pose(T)
            rgb, depth = rig.renderer.rgb("rig/left_camera", depth=True)
            labels = rig.renderer.segmentation("rig/left_camera")
            views.append(FusionView(rgb=rgb, branch=labels > 0, depth=depth, camera=rig.camera, T_world_cam=T))
        T_wp = rig.T_world_plant
    finally:
        rig.close()
    return skeleton, T_wp, views, Cylinder(tuple(PLANT_SITE), 0.45, 0.0, 1.3)


def _in_view(skeleton, T_wp, views):
    p = np.concatenate([b.points for b in skeleton.branches]) @ T_wp[:3, :3].T + T_wp[:3, 3]
    seen = np.zeros(len(p), bool)
    for v in views:
        pc = (p - v.T_world_cam[:3, 3]) @ v.T_world_cam[:3, :3]
        front = pc[:, 2] > 0.05
        uv = v.camera.project(np.where(front[:, None], pc, 1.0))
        seen |= front & (uv[:, 0] >= 0) & (uv[:, 0] < v.camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < v.camera.height)
    return seen


def test_a_rendered_bush_with_true_labels_and_depth_gives_its_branches_and_tree(bush):
    skeleton, T_wp, views, bounds = bush
    model = volumetric_model(views, bounds)
    s = model_scores(model, skeleton, T_truth=T_wp, visible=_in_view(skeleton, T_wp, views))
    assert s.f1 >= MIN_F1 and s.parent_correctness >= MIN_PARENT, s.to_dict()
    assert s.accuracy[0.01] > 0.95 and s.completeness[0.02] > 0.9
    assert s.diameter_error_m < 0.003
    # The rules' plant protocol: branches base to tip, ids unique, parents among them, z up, colour known.
    ids = {b.id for b in model.branches}
    assert len(ids) == len(model.branches) and all(b.parent is None or b.parent in ids for b in model.branches)
    assert {"parent", "colour"} <= model.features and model.z_up
    assert all(b.colours.shape == (len(b.points), 3) and np.all(b.radii > 0) for b in model.branches)


def test_a_phantom_in_one_rendered_view_is_carved_by_the_others(bush):
    skeleton, T_wp, views, bounds = bush
    truth = np.concatenate([b.points for b in skeleton.branches]) @ T_wp[:3, :3].T + T_wp[:3, 3]
    v0 = views[0]
    cam, T = v0.camera, v0.T_world_cam
    # A fake branch, 60 px long, 0.45 m out along the first rays (on a coarse grid) that cross free bush space.
    spot = None
    for vq in range(60, cam.height - 60, 20):
        for uq in range(60, cam.width - 120, 20):
            ok = True
            for du in range(0, 61, 10):
                ray = T[:3, :3] @ np.array([(uq + du - cam.cx) / cam.fx, (vq - cam.cy) / cam.fy, 1.0])
                p = T[:3, 3] + 0.45 * ray
                near = v0.branch[vq - 8 : vq + 9, uq + du - 8 : uq + du + 9].any()
                ok &= bool(bounds.contains(p[None])[0] and np.linalg.norm(truth - p, axis=1).min() > 0.06 and
                           v0.depth[vq, uq + du] > 0.6 and not near)
            if ok:
                spot = T[:3, 3] + 0.45 * T[:3, :3] @ np.array([(uq + 30 - cam.cx) / cam.fx, (vq - cam.cy) / cam.fy, 1])
                pix = (vq, uq)
                break
        if spot is not None:
            break
    assert spot is not None
    blob = np.zeros(cam.shape, np.uint8)
    cv2.line(blob, (pix[1], pix[0]), (pix[1] + 60, pix[0]), 1, thickness=5)
    blob = blob.astype(bool)
    fake = FusionView(rgb=v0.rgb, branch=v0.branch | blob, depth=np.where(blob, np.float32(0.45), v0.depth),
                      camera=cam, T_world_cam=T)
    alone = skeleton_model(fuse_views([fake], bounds))
    assert min(np.linalg.norm(b.points - spot, axis=1).min() for b in alone.branches) < 0.01
    model = skeleton_model(fuse_views([fake, *views[1:]], bounds))
    assert min(np.linalg.norm(b.points - spot, axis=1).min() for b in model.branches) > 0.02
