"""Cutting in the simulation on a hand-drawn plant with known centrelines, and the ``rosebot cut`` run.

The plant: cane 1 straight up from the crown (8 mm thick), branch 2 leaving it at 0.55 m, and cane 3
(18 mm: too thick for the 14 mm jaws) 0.2 m to the side. A scripted cut at 0.35 m up cane 1 goes through
the whole stack (IK, trajectory, tracking at 500 Hz, jaws, severing).
"""

import argparse
import json

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from rosebot.control.accuracy import cut_error
from rosebot.control.collision import CollisionWorld
from rosebot.control.ik import CutTarget, Unreachable, solve_cut_ik
from rosebot.control.planner import plan_cut
from rosebot.control.robot import Robot
from rosebot.sim.cli.cut import register
from rosebot.sim.episodes.ground_truth_cuts import CutRunConfig
from rosebot.sim.episodes.report import SUMMARY_KEYS, EpisodeReport
from rosebot.sim.errors import SimError
from rosebot.sim.robot.execution import execute_plan
from rosebot.sim.robot.obstacles import plant_obstacles, scene_obstacles
from rosebot.sim.robot.pieces import piece_body
from rosebot.sim.robot.severing import PlantCutter
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.plant_skeleton import CROWN, Branch, PlantSkeleton, plant_pose
from rosebot.sim.world.scene import ARM_PREFIX, HOME_Q, build_scene

CUT_HEIGHT = 0.35


def _line(a, b, n):
    return np.linspace(a, b, n)


def _skeleton():
    cane = Branch(1, CROWN, 0, 0.0, _line([0, 0, 0], [0, 0, 0.7], 15), np.full(15, 0.004))
    side = Branch(2, 1, 1, 0.55, _line([0, 0, 0.55], [0, 0.15, 0.75], 8), np.full(8, 0.003))
    thick = Branch(3, CROWN, 0, 0.0, _line([0, -0.2, 0], [0, -0.2, 0.6], 15), np.full(15, 0.009))
    return PlantSkeleton((cane, side, thick))


def _setup():
    sk = _skeleton()
    geo = plant_geometry(sk, position=(0.55, 0.0, 0.0))
    scene = build_scene([geo])
    return sk, geo, scene, plant_pose(geo.position, geo.yaw)


def _to_base(scene, p_world):
    T = np.linalg.inv(scene.T_world_base)
    return T[:3, :3] @ p_world + T[:3, 3]


@pytest.fixture(scope="module")
def robot():
    return Robot()


@pytest.fixture(scope="module")
def scripted(robot):
    """Plan and execute the scripted cut on cane 1; return everything the tests look at."""
    sk, geo, scene, T_wp = _setup()
    world = CollisionWorld(robot, scene_obstacles(scene) + plant_obstacles(sk, T_wp, scene.T_world_base),
                           margin=0.005)
    p_world = T_wp[:3, :3] @ [0, 0, CUT_HEIGHT] + T_wp[:3, 3]
    target = CutTarget(_to_base(scene, p_world), [0, 0, 1], [1, 1, 0], 0.008, 1)
    plan = plan_cut(robot, target, HOME_Q, np.random.default_rng(0), world, "plant0/branch1", via=(HOME_Q,))
    assert not isinstance(plan, Unreachable), plan
    cutter = PlantCutter(scene, [sk])
    report = execute_plan(scene, plan.plan, robot, [cutter], settle_s=0.5)
    return dict(skeleton=sk, scene=scene, cutter=cutter, report=report, plan=plan, p_world=p_world, T_wp=T_wp)


def test_scripted_cut_severs_that_branch_within_2_mm(scripted):
    cutter, sk = scripted["cutter"], scripted["skeleton"]
    assert len(cutter.events) == 1
    ev = cutter.events[0]
    assert ev.outcome == "severed" and ev.severed_branch_id == 1
    assert set(ev.detached_ids) == {1, 2}  # the cane's upper piece and the branch above the cut
    centre = (np.linalg.inv(scripted["T_wp"]) @ np.append(ev.jaw_centre, 1))[:3]
    cane = sk.branch(1)
    err = cut_error(centre, cane.points, cane.radii, [0, 0, CUT_HEIGHT])
    assert err.lateral_m < 0.002 and err.along_m < 0.002 and err.within_tolerance
    assert ev.lateral_m == pytest.approx(err.lateral_m)


def test_ground_truth_records_the_cut(scripted):
    kept = scripted["cutter"].skeletons[0]
    assert sorted(kept.ids) == [1, 3]
    assert kept.branch(1).points[-1, 2] == pytest.approx(CUT_HEIGHT, abs=0.002)  # the cane now ends at the cut
    rec = kept.params["cuts"][-1]
    assert rec["branch_id"] == 1 and rec["point"][2] == pytest.approx(CUT_HEIGHT, abs=0.002)
    assert 0 < rec["time_s"] <= scripted["report"].sim_s
    (index, detached, body), = scripted["cutter"].detached
    assert index == 0 and sorted(detached.ids) == [1, 2] and body is not None


def test_the_cut_off_part_falls_and_leaves_the_plant(scripted):
    scene = scripted["scene"]
    m, d = scene.model, scene.data
    _, detached, body = scripted["cutter"].detached[0]
    # its centre of mass started above the cut (plant frame = world here, up to the crown's offset) ...
    assert piece_body(detached).com[2] > CUT_HEIGHT
    for _ in range(250):
        mujoco.mj_step(m, d)
    # ... and lies on the ground now: at rest, or frozen where it came to rest
    assert d.body(body).xipos[2] < 0.1
    if body in scripted["cutter"].frozen:
        assert m.body(body).jntnum == 0
    else:
        assert np.linalg.norm(d.qvel[m.jnt_dofadr[m.body(body).jntadr[0]]:][:3]) < 0.05
    names = {m.geom(i).name for i in range(m.ngeom)}
    assert "plant0/branch2" not in names and "plant0/branch1" in names
    assert scene.geom_label[m.geom("plant0/branch1").id] == 1
    piece = [i for i in range(m.ngeom) if m.geom(i).name.startswith(body + "/")]
    assert piece and all(scene.geom_label[i] == 0 for i in piece)


def test_tracking_and_time_per_segment(scripted, robot):
    rep = scripted["report"]
    names = [s.name for s in rep.segments]
    assert names == [s.name for s in scripted["plan"].plan.segments]
    by = {s.name: s for s in rep.segments}
    for name in ("approach", "close_jaws", "retreat"):
        assert by[name].max_position_error_m < 1e-3, by[name]
    assert rep.max_joint_error_rad < 0.01
    assert all(s.steps > 0 and s.wall_s >= 0 for s in rep.segments)
    assert rep.sim_s == pytest.approx(scripted["plan"].plan.duration + 0.5, abs=2 * robot.limits.dt)
    assert rep.q_log.shape == (round(rep.sim_s / robot.limits.dt), 6)


def test_closing_on_nothing_is_a_miss(robot):
    sk, _, scene, _ = _setup()
    cutter = PlantCutter(scene, [sk])
    ev = cutter.close(0.0)  # jaws at HOME_Q, far from every branch
    assert ev.outcome == "miss" and ev.branch_id is None and ev.severed_branch_id is None
    assert cutter.skeletons[0] is sk and cutter.version == 0


def test_too_thick_branch_is_refused(robot):
    sk, _, scene, T_wp = _setup()
    p = _to_base(scene, T_wp[:3, :3] @ [0, -0.2, 0.4] + T_wp[:3, 3])
    planned = plan_cut(robot, CutTarget(p, [0, 0, 1], [1, 0, 0], 0.018, 3), HOME_Q, np.random.default_rng(0))
    assert isinstance(planned, Unreachable) and "jaw opening" in planned.reason
    # put the jaws around it anyway: closing refuses the cut
    sol = solve_cut_ik(robot, CutTarget(p, [0, 0, 1], [1, 0, 0]), HOME_Q, np.random.default_rng(0))
    scene.set_arm(sol.q)
    cutter = PlantCutter(scene, [sk])
    ev = cutter.close(1.0)
    assert ev.outcome == "refused" and ev.branch_id == 3 and ev.diameter_m == pytest.approx(0.018)
    assert sorted(cutter.skeletons[0].ids) == [1, 2, 3]


def test_a_cut_beyond_reach_says_so(robot):
    sk, _, scene, _ = _setup()
    far = CutTarget(_to_base(scene, np.array([2.5, 0.0, 0.4])), [0, 0, 1], [1, 0, 0], 0.006, 1)
    res = plan_cut(robot, far, HOME_Q, np.random.default_rng(0))
    assert isinstance(res, Unreachable) and res.stage == "ik" and res.position_error_m > 0.5


def test_cutter_validates_its_inputs():
    sk, _, scene, _ = _setup()
    with pytest.raises(SimError, match="detach"):
        PlantCutter(scene, [sk], detach="explode")
    with pytest.raises(SimError, match="skeletons"):
        PlantCutter(scene, [])


def test_rosebot_cut_end_to_end(tmp_path):
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    out = tmp_path / "cut"
    args = parser.parse_args(["cut", "--seed", "2", "--cuts", "1", "--out", str(out), "--width", "160",
                              "--height", "96", "--fps", "8"])
    assert args.func(args) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["format"] == "rosebot.report/1" and report["ok"] and report["problems"] == []
    assert tuple(report["summary"]) == SUMMARY_KEYS
    assert len(report["cuts"]) == 1
    assert tuple(report["cuts"][0])[:8] == ("rule", "reason", "branch_id", "target_m", "lateral_error_m",
                                            "along_error_m", "within_tolerance", "severed_branch_id")
    assert EpisodeReport.from_dict(report).to_dict() == report
    s, c = report["summary"], report["cuts"][0]
    assert c["rule"] == "clean_cut_points" and c["reason"]
    assert s["cuts_attempted"] == 1 and s["cuts_within_tolerance"] == 1 and s["cut_success_rate"] == 1.0
    assert s["physics_instabilities"] == 0 and s["cuts_planned"] == 1 and s["unplanned_cuts"] == 0
    assert s["mean_lateral_error_m"] < 0.001 and s["collisions"] == 0 and s["sim_s"] > 0
    assert c["severed_branch_id"] == c["branch_id"] and c["within_tolerance"] and len(c["target_m"]) == 3
    frames = iio.imread(out / "cut.mp4")
    assert frames.shape[1:] == (96, 160, 3) and len(frames) >= 8 * s["sim_s"] * 0.9
    log = json.loads((out / "cut_log.json").read_text())
    assert log["ground_truth_cuts"][0]["branch_id"] == c["branch_id"]


def test_run_config_validation():
    with pytest.raises(SimError, match="cuts"):
        CutRunConfig(cuts=0)
    with pytest.raises(SimError, match="multiples of 8"):
        CutRunConfig(width=100)


def test_site_of_the_jaw_centre_is_the_cut_point(scripted, robot):
    scene = scripted["scene"]
    scene.set_arm(scripted["plan"].q_cut)
    p = scene.site_pose(ARM_PREFIX + "cut_point")[:3, 3]
    assert np.linalg.norm(p - scripted["p_world"]) < 1e-4
