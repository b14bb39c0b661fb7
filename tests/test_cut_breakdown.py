"""``rosebot evaluate``'s cut breakdown: attempted cuts' errors by class, and why the others were not attempted."""

import pytest

from rosebot.sim.episodes.cut_breakdown import LOST_BRANCH_NEAR_M, cut_breakdown


def _cut(attempted, lateral=None, within=False, kind=None, aim=None, diameter=0.005, look_eye=None):
    c = {"attempted": attempted, "lateral_error_m": lateral, "within_tolerance": within, "failure_kind": kind,
         "aim_distance_m": aim, "branch_diameter_m": diameter, "across_jaws_error_m": lateral,
         "approach_error_m": 0.0 if lateral is not None else None, "along_error_m": 0.002 if lateral else None,
         "target_m": [0.0, 0.0, 0.5], "close_look": None}
    if look_eye is not None:
        T = [[1, 0, 0, look_eye[0]], [0, 1, 0, look_eye[1]], [0, 0, 1, look_eye[2]], [0, 0, 0, 1]]
        c["close_look"] = {"views": [{"T_world_cam": T}], "sim_s": 2.0, "wall_s": 1.5}
    return c


def test_errors_are_split_by_class_and_losses_by_whether_a_branch_was_there():
    reports = [
        {"season": "winter", "cuts": [_cut(True, 0.001, True, diameter=0.003, look_eye=(0.0, 0.27, 0.5)),
                                      _cut(True, 0.006, False, diameter=0.008, look_eye=(0.0, 0.20, 0.5)),
                                      _cut(False, kind="lost_from_view", aim=0.005)]},
        {"season": "summer", "cuts": [_cut(False, kind="lost_from_view", aim=LOST_BRANCH_NEAR_M + 0.01),
                                      _cut(False, kind="given_up", aim=0.001), _cut(False, kind="ik", aim=0.0)]},
    ]
    b = cut_breakdown(reports)
    assert b["chosen"] == 6 and b["attempted"] == 2 and b["within_tolerance_rate"] == 0.5
    assert b["lateral_m"]["median"] == pytest.approx(0.0035)
    assert b["by_diameter"]["< 4 mm"]["within_tolerance"] == 1 and b["by_diameter"]["7-10 mm"]["attempted"] == 1
    assert b["by_distance"]["0.25-0.29 m"]["attempted"] == 1 and b["by_distance"]["< 0.25 m"]["attempted"] == 1
    assert set(b["by_season"]) == {"winter"}
    assert b["not_attempted"] == {"given_up": 1, "ik": 1, "lost_from_view (branch there)": 1,
                                  "lost_from_view (phantom)": 1}
    assert b["lost_from_view_with_branch_rate"] == pytest.approx(1 / 6)
    assert b["close_look"]["looks"] == 2 and b["close_look"]["sim_s"]["median"] == 2.0
    assert b["not_planned_blocked_by"] == {"no_collision": 1}  # the IK failure had no collision to show


def test_cuts_not_planned_count_once_for_each_kind_of_obstacle_they_met():
    jaws_on_cane = {**_cut(False, kind="ik"), "blocked_by": {"target_cane": ["plant0/branch3"],
                                                             "robot": ["mower_hull"]}}
    arm_on_cane = {**_cut(False, kind="planning"), "blocked_by": {"target_cane": ["plant0/branch9"]}}
    lost = {**_cut(False, kind="lost_from_view", aim=0.001), "blocked_by": None}
    b = cut_breakdown([{"season": "spring", "cuts": [jaws_on_cane, arm_on_cane, lost, _cut(True, 0.001, True)]}])
    assert b["not_planned_blocked_by"] == {"robot": 1, "target_cane": 2}


def test_no_cuts_give_empty_figures_not_errors():
    b = cut_breakdown([{"season": "winter", "cuts": []}])
    assert b["chosen"] == 0 and b["attempted"] == 0 and b["lateral_m"] is None
    assert b["lost_from_view_with_branch_rate"] is None and b["not_attempted"] == {}
    assert b["not_planned_blocked_by"] == {}
