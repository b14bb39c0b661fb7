"""The data that flows between stages are frozen dataclasses that survive to_dict/from_dict unchanged.

StereoFrame -> Reconstruction -> Cut -> CutPlan -> CutOutcome -> EpisodeReport, and the plant protocol the
pruning rules read, satisfied by both the ground truth and a reconstruction.
"""

import dataclasses
import json

import numpy as np
import pytest

from rosebot.control.bench import READY_Q, bench_world
from rosebot.control.planner import CutPlan, plan_cut
from rosebot.control.robot import Robot
from rosebot.pruning import Cut, PlantModel, PruningError, RuleResult, Tool, check_plant, run_rule
from rosebot.sim.episodes.report import CutOutcome, EpisodeReport, EpisodeSummary
from rosebot.sim.render.capture import render_capture
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.vision.camera import StereoFrame
from rosebot.vision.reconstruction import CAMERA_FRAME, Branch3D, Reconstruction

TOOL = Tool(0.014)


def _json(d):
    return json.loads(json.dumps(d))


def _reconstruction() -> Reconstruction:
    pts = np.column_stack([np.linspace(-0.05, 0.05, 12), np.linspace(0.1, -0.1, 12), np.full(12, 0.35)])
    b = Branch3D(id=0, points=pts, uv=np.zeros((12, 2)), width_m=np.full(12, 0.006), width_px=np.full(12, 5.0),
                 colour=np.tile([120, 90, 40], (12, 1)).astype(np.uint8))
    return Reconstruction(branches=(b,), nodes=np.zeros((0, 3)), roots=(0,))


@pytest.mark.parametrize("cls", [StereoFrame, Reconstruction, Cut, RuleResult, CutPlan, CutOutcome, EpisodeSummary,
                                 EpisodeReport, Tool])
def test_contracts_are_frozen_dataclasses(cls):
    assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen
    assert hasattr(cls, "to_dict") and hasattr(cls, "from_dict")


def test_stereo_frame_round_trip_is_bit_exact():
    _, frame, _ = render_capture(0, width=180, height=120)
    back = StereoFrame.from_dict(_json(frame.to_dict()))
    for name in ("left", "right", "depth", "segmentation"):
        assert np.array_equal(getattr(back, name), getattr(frame, name)), name
    assert back.camera == frame.camera and np.array_equal(back.T_world_cam, frame.T_world_cam)


def test_reconstruction_moves_frames_and_round_trips():
    rec = _reconstruction()
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # optical (y down, z forward) -> z up
    T[:3, 3] = [0.1, 0.2, 0.3]
    world = rec.transformed(T, "world")
    assert world.frame == "world" and world.z_up and not rec.z_up
    assert np.allclose(world.branches[0].points, rec.branches[0].points @ T[:3, :3].T + T[:3, 3])
    back = Reconstruction.from_dict(_json(world.to_dict()))
    assert back.frame == "world" and np.allclose(back.branches[0].points, world.branches[0].points, atol=1e-6)
    assert back.features == world.features == frozenset({"parent", "colour"})


def test_both_plant_kinds_satisfy_the_pruning_protocol():
    sk = generate_plant(np.random.default_rng(5151))
    rec = _reconstruction()
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    for plant in (sk, rec.transformed(T, "world")):
        assert isinstance(plant, PlantModel)
        check_plant(plant)
        result = run_rule("clean_cut_points", plant, TOOL)
        assert result.cuts, type(plant).__name__
        assert all(c.frame == plant.frame for c in result.cuts)
    with pytest.raises(PruningError, match="not z-up"):
        check_plant(rec)
    assert rec.frame == CAMERA_FRAME


def test_clean_cut_points_are_relative_to_the_plant_and_say_why_not():
    sk = generate_plant(np.random.default_rng(5151))  # a 0.30 m bush: an absolute 0.20 m floor left 1 of 64 points
    assert sk.height == pytest.approx(0.30, abs=0.01)
    result = run_rule("clean_cut_points", sk, TOOL)
    with_cuts = {c.branch_id for c in result.cuts}
    noted = {b for b, _ in result.notes}
    assert len(result.cuts) >= 8 and len(with_cuts) >= 5
    assert with_cuts | noted == set(sk.ids) and not (with_cuts & noted)  # every branch: a cut or a reason
    for c in result.cuts:
        assert c.diameter_m <= TOOL.max_diameter_m and c.point[2] >= 0.25 * sk.height
        assert abs(np.dot(c.normal, sk.branch(c.branch_id).tangent_at(c.s_m))) > 0.99


def test_cut_rule_result_round_trip():
    result = run_rule("clean_cut_points", generate_plant(np.random.default_rng(1)), TOOL)
    back = RuleResult.from_dict(_json(result.to_dict()))
    assert back.to_dict() == result.to_dict()
    c = result.cuts[0]
    assert Cut.from_dict(_json(c.to_dict())).to_dict() == c.to_dict()
    T = np.eye(4)
    T[:3, 3] = [0.55, 0, 0]
    assert np.allclose(c.transformed(T, "world").point, c.point + [0.55, 0, 0])


def test_cut_plan_round_trip_replans_the_same_trajectory():
    robot = Robot()
    world, target, obstacle = bench_world(robot)
    plan = plan_cut(robot, target, READY_Q, np.random.default_rng(0), world, obstacle)
    back = CutPlan.from_dict(_json(plan.to_dict()))
    a, b = plan.plan.sample(0.002), back.plan.sample(0.002)
    assert back.plan.duration == pytest.approx(plan.plan.duration, abs=1e-12)
    assert np.abs(a.q - b.q).max() < 1e-12 and np.abs(a.qd - b.qd).max() < 1e-12 and np.array_equal(a.jaw, b.jaw)
    assert [s.name for s in back.plan.segments] == [s.name for s in plan.plan.segments]


def test_outcome_and_report_round_trip():
    cut = Cut(3, [0.5, 0.0, 0.4], [0, 0, 1], 0.005, "clean_cut_points", "a reason", "world", 0.1, [1, 0, 0])
    ok = CutOutcome(cut, True, lateral_error_m=0.001, along_error_m=0.0005, within_tolerance=True, severed_branch_id=3,
                    jaw_centre_m=[0.5, 0.001, 0.4], tracking_max_error_m=0.0002, sim_time_s=3.2)
    assert ok.aimed_branch_id == 3 and ok.succeeded
    failed = CutOutcome(cut, False, failure_kind="ik", failure="no cut pose")
    summary = EpisodeSummary.of([ok, failed], ik_failures=1, wall_s=1.0, sim_s=9.0)
    assert summary.cuts_attempted == 1 and summary.unplanned_cuts == 1 and summary.cut_success_rate == 1.0
    report = EpisodeReport("ground_truth_cuts", 0, "garden", summary, (ok, failed), {"cuts": 2},
                           ("only 1 of 2 cuts could be planned",))
    d = _json(report.to_dict())
    assert not d["ok"] and EpisodeReport.from_dict(d).to_dict() == d
    with pytest.raises(ValueError, match="within_tolerance"):
        CutOutcome(cut, True, lateral_error_m=0.001, within_tolerance=True, severed_branch_id=7)  # not the aimed one
