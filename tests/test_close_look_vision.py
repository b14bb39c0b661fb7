"""vision.close_look against exact geometry: a cylinder's silhouette rendered from posed pinhole views."""

from dataclasses import replace

import numpy as np
import pytest

from rosebot.control.view_ik import look_at
from rosebot.vision.camera import CameraModel
from rosebot.vision.close_look import (
    STAGES,
    BranchEstimate,
    LookView,
    find_branch,
    give_up_reason,
    localise_segment,
    measure_line,
    triangulate_axis,
)
from rosebot.vision.errors import VisionError

CAM = CameraModel(360, 240, 300.0, 300.0, 179.5, 119.5, 0.03)


def silhouette(T_world_eye, axis_point, tangent, radius, ss=3):
    """Return the (H, W) pixel coverage in [0, 1] of an infinite cylinder seen by the eye (3x3 supersampled)."""
    h, w = CAM.shape
    us = (np.arange(w * ss) + 0.5) / ss - 0.5
    vs = (np.arange(h * ss) + 0.5) / ss - 0.5
    U, V = np.meshgrid(us, vs)
    rays = np.stack([(U - CAM.cx) / CAM.fx, (V - CAM.cy) / CAM.fy, np.ones_like(U)], -1) @ T_world_eye[:3, :3].T
    n = np.cross(rays, tangent)
    dist = np.abs(n @ (axis_point - T_world_eye[:3, 3])) / np.linalg.norm(n, axis=-1)
    return (dist <= radius).astype(np.float32).reshape(h, ss, w, ss).mean(axis=(1, 3))


def view(eye, target, up, axes, role="find"):
    """Return the LookView from ``eye`` looking at ``target`` of the cylinders ``axes`` [(point, tangent, r)]."""
    T = look_at(eye, target, up)
    off = np.eye(4)
    off[0, 3] = CAM.baseline
    left = np.max([silhouette(T, p, t, r) for p, t, r in axes], axis=0)
    right = np.max([silhouette(T @ off, p, t, r) for p, t, r in axes], axis=0)
    return LookView(left, right, CAM, T, role)


P = np.array([0.5, 0.1, 0.6])
T_AXIS = np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0])
R = 0.003


def lateral(p):
    e = p - P
    return float(np.linalg.norm(e - e.dot(T_AXIS) * T_AXIS))


@pytest.fixture(scope="module")
def views():
    base = P + np.array([-0.27, 0.0, 0.0])
    axes = [(P, T_AXIS, R)]
    return [view(base, P, T_AXIS, axes), view(base + [0, 0.03, 0], P, T_AXIS, axes, "sweep"),
            view(base + [0, -0.03, 0], P, T_AXIS, axes, "sweep"), view(P + [-0.2, 0, 0], P, T_AXIS, axes, "close")]


def test_the_axis_of_a_cylinder_is_found_to_a_fraction_of_a_millimetre(views):
    est = BranchEstimate(P + [0.01, 0.012, -0.005], T_AXIS + [0.1, 0, 0], 0.005, 0.025)
    res = localise_segment(views, est)
    assert res.found
    assert lateral(res.point) < 2e-4
    assert abs(res.diameter_m - 2 * R) < 0.0008
    assert np.degrees(np.arccos(abs(res.tangent @ T_AXIS))) < 1.0
    assert len(res.views_used) == 4 and 0 < res.uncertainty_m < 0.003
    # the cut point is the axis point nearest the estimate's point
    assert abs((res.point - est.point) @ res.tangent) < 1e-4


def test_more_views_shrink_the_uncertainty(views):
    est = BranchEstimate(P + [0.005, 0.005, 0.0], T_AXIS, 0.006, 0.02)
    one = localise_segment(views, est, STAGES - {"sweep", "close"})
    all_ = localise_segment(views, est)
    assert one.found and all_.found
    assert all_.uncertainty_m < 0.6 * one.uncertainty_m


def test_the_branch_is_searched_within_the_estimates_radius_only(views):
    far = BranchEstimate(P + [0.0, 0.04, 0.0], T_AXIS, 0.006, 0.02)  # the branch is 4 cm from it, radius 2 cm
    res = localise_segment(views, far)
    assert not res.found and "20 mm" in res.reason
    wide = BranchEstimate(P + [0.0, 0.04, 0.0], T_AXIS, 0.006, 0.05)
    assert localise_segment(views, wide).found


def test_of_two_parallel_branches_the_nearer_the_estimate_wins():
    other = P + np.array([0.0, 0.02, 0.0])  # a second cane 2 cm beside the target
    axes = [(P, T_AXIS, R), (other, T_AXIS, R)]
    v = view(P + [-0.27, 0, 0], P, T_AXIS, axes)
    near_target = BranchEstimate(P + [0.0, 0.006, 0.0], T_AXIS, 0.006, 0.025)
    near_other = BranchEstimate(other + [0.0, -0.006, 0.0], T_AXIS, 0.006, 0.025)
    assert lateral(find_branch(v, near_target)[0]) < 0.001
    q = find_branch(v, near_other)[0]
    assert np.linalg.norm((q - other) - ((q - other) @ T_AXIS) * T_AXIS) < 0.001


def test_a_branch_along_the_baseline_gives_no_depth_from_one_pair():
    t = np.array([0.0, 1.0, 0.0])  # horizontal in the image: parallel to the baseline
    v = view(P + [-0.27, 0, 0], P, np.array([0.0, 0.0, 1.0]), [(P, t, R)])
    left = measure_line(v, "left", P, t)
    right = measure_line(v, "right", P, t)
    assert left is not None and right is not None
    assert triangulate_axis([left, right], P, t) is None  # the two planes coincide


def test_bad_input_is_refused_in_one_line():
    with pytest.raises(VisionError, match="radius_m"):
        BranchEstimate(P, T_AXIS, 0.006, 0.0)
    with pytest.raises(VisionError, match="role"):
        LookView(np.zeros(CAM.shape), None, CAM, np.eye(4), "glance")
    with pytest.raises(VisionError, match="left_prob"):
        LookView(np.zeros((2, 2)), None, CAM, np.eye(4))
    with pytest.raises(VisionError, match="stages"):
        localise_segment([], BranchEstimate(P, T_AXIS, 0.006, 0.02), frozenset({"wishful"}))


def test_a_cut_is_given_up_when_the_axis_is_not_sure_or_not_checked(views):
    est = BranchEstimate(P + [0.005, 0.005, 0.0], T_AXIS, 0.006, 0.02)
    res = localise_segment(views, est)
    assert give_up_reason(res, 0.004, last_view=3) is None
    assert "tolerance" in give_up_reason(res, 0.1 * res.uncertainty_m)
    one_pair = localise_segment(views[:1], est, STAGES - {"stereo"})  # one eye of one view: no axis at all
    assert not one_pair.found and give_up_reason(one_pair, 0.004)
    stereo_only = localise_segment(views[:1], est)  # two planes always meet: nothing checks them
    assert stereo_only.found and "image lines" in give_up_reason(stereo_only, 0.1)
    no_check = replace(res, views_used=(0, 1, 2))
    assert "pre-cut" in give_up_reason(no_check, 0.004, last_view=3)
