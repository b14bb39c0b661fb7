"""Trajectories: Ruckig segments and Cartesian lines stay within every limit; a cut plan chains correctly."""

import numpy as np
import pytest

from rosebot.control.bench import READY_Q, bench_world
from rosebot.control.errors import ControlError
from rosebot.control.ik import CutTarget, Unreachable
from rosebot.control.planner import PlanOptions, cartesian_line, plan_cut, plan_transit
from rosebot.control.robot import Robot
from rosebot.control.segments import JointSegment, Plan, check_limits, jaw_motion, joint_motion


@pytest.fixture(scope="module")
def robot():
    return Robot()


def test_random_joint_motions_respect_all_limits(robot):
    rng = np.random.default_rng(0)
    for _ in range(15):
        q0, q1 = robot.random_configuration(rng), robot.random_configuration(rng)
        seg = joint_motion(q0, q1, robot.limits)
        assert np.allclose(seg.q_start, q0) and np.allclose(seg.q_end, q1)
        rep = check_limits(seg, robot.limits, dt=1e-3)
        assert rep.ok, rep
        assert rep.velocity_ratio > 0.5 or rep.acceleration_ratio > 0.5  # time-optimal: some limit is used
        q, qd, qdd = seg.state(seg.duration)
        assert np.allclose(qd, 0) and np.allclose(qdd, 0)


def test_limit_check_catches_a_violation(robot):
    seg = joint_motion(np.zeros(6), np.full(6, 1.0), robot.limits)
    assert not check_limits(seg, robot.limits.scaled(0.5)).ok


def test_cartesian_line_is_straight_and_within_limits(robot):
    q0 = np.array([0.2, -1.3, 1.7, -1.8, -1.4, 0.3])
    T0 = robot.fk(q0)
    T1 = T0.copy()
    T1[:3, 3] += 0.05 * T0[:3, 2]  # 5 cm along the approach
    seg = cartesian_line(robot, q0, T1, "approach")
    assert not isinstance(seg, Unreachable)
    ts = np.linspace(0, seg.duration, 200)
    Q = seg.states(ts)[0]
    for q in Q:
        T = robot.fk(q)
        d = T[:3, 3] - T0[:3, 3]
        off_line = d - (d @ T0[:3, 2]) * T0[:3, 2]
        assert np.linalg.norm(off_line) < 1e-4
        assert np.allclose(T[:3, :3], T0[:3, :3], atol=1e-3)
    assert np.allclose(robot.fk(seg.q_end)[:3, 3], T1[:3, 3], atol=1e-4)
    assert check_limits(seg, robot.limits).ok
    back = seg.reversed("retreat")
    assert np.allclose(back.q_start, seg.q_end) and np.allclose(back.q_end, seg.q_start)
    # the Cartesian speed stays under the planner's line speed
    p = np.array([robot.fk(q)[:3, 3] for q in Q])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(ts)
    assert speed.max() <= PlanOptions().line_speed * 1.01


def test_cut_plan_chains_and_respects_limits(robot):
    world, target, obstacle = bench_world(robot)
    cp = plan_cut(robot, target, READY_Q, np.random.default_rng(0), world, obstacle)
    assert not isinstance(cp, Unreachable), cp
    names = [s.name for s in cp.plan.segments]
    core = ["to_precut", "approach", "close_jaws", "open_jaws", "retreat"]
    k = names.index("to_precut")
    assert names[k:k + 5] == core and names[k - 1] == "to_view" and names[0].startswith("to_")
    assert names[k + 5:] in ([], ["retreat_out"])  # back out to the staging pose when there is one
    assert np.allclose(cp.plan.segments[k - 1].q_end, cp.q_view)
    assert np.allclose(cp.plan.segments[0].q_start, READY_Q)
    rep = check_limits(cp.plan, robot.limits, dt=2e-3)
    assert rep.ok, rep
    opts = PlanOptions()
    T_cut, T_pre, T_view = robot.fk(cp.q_cut), robot.fk(cp.q_precut), robot.fk(cp.q_view)
    assert np.linalg.norm(T_cut[:3, 3] - target.point) < 1e-4
    assert np.linalg.norm(T_pre[:3, 3] - (T_cut[:3, 3] - opts.precut_distance_m * T_cut[:3, 2])) < 1e-4
    assert np.linalg.norm(T_view[:3, 3] - (T_cut[:3, 3] - opts.view_distance_m * T_cut[:3, 2])) < 1e-4
    jaw = cp.plan.sample(0.01).jaw
    assert jaw.max() == pytest.approx(robot.cutter.jaw_closed_rad, abs=1e-3) and jaw[0] == robot.cutter.jaw_open_rad
    # the planned path is collision-free (the jaws may touch the target branch only)
    samples = cp.plan.sample(0.01)
    hits = world.with_allowed((g, obstacle) for g in ("fixed_jaw", "moving_blade")).check_path(samples.q)
    assert hits == []


def test_the_cut_keeps_its_own_margin_and_the_transits_the_worlds(robot):
    from rosebot.control.collision import Capsule, CollisionWorld
    from rosebot.control.planner import cut_pose_world

    world, target, obstacle = bench_world(robot)
    cp = plan_cut(robot, target, READY_Q, np.random.default_rng(0), world, obstacle)
    T = robot.fk(cp.q_cut)

    def twig(off):  # a twig along the approach, ``off`` (m) beside the cut point
        p = target.point + off * T[:3, 0]
        return Capsule("twig", p - 0.03 * T[:3, 2], p + 0.03 * T[:3, 2], 0.001)

    lo, hi = 0.0, 0.1  # find where the twig is 3.5 mm clear of the tool at the cut pose
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if CollisionWorld(robot, [twig(mid)]).clearance(cp.q_cut, ["twig"])["twig"] < 0.0035 \
            else (lo, mid)
    near = twig(hi)
    w = CollisionWorld(robot, [*world.obstacles, near], margin=0.005)
    assert w.clearance(cp.q_cut, ["twig"])["twig"] == pytest.approx(0.0035, abs=1e-4)
    opts = PlanOptions(cut_margin_m=0.002)
    assert "twig" in {c.obstacle for c in cut_pose_world(w, obstacle).check(cp.q_cut)}
    assert not cut_pose_world(w, obstacle, opts).check(cp.q_cut)  # 2 mm kept, the jaws may touch the target
    plan = plan_cut(robot, target, READY_Q, np.random.default_rng(0), w, obstacle, opts)
    assert not isinstance(plan, Unreachable), plan
    names = [g.name for g in plan.plan.segments]
    k = names.index("to_precut")
    transits = Plan(plan.plan.segments[:k]).sample(0.01).q
    assert w.check_path(transits) == []  # the transits keep the world's 5 mm
    cut_part = Plan(plan.plan.segments[k:k + 5]).sample(0.01).q
    assert cut_pose_world(w, obstacle, opts).check_path(cut_part) == []
    # the push a plan expects judges each segment with the clearance it kept: a pushable twig 3.5 mm off the
    # cut pose is no push for the segments near the cut, though it is one within the world's 5 mm
    from rosebot.control.collision import PushLimits
    from rosebot.control.compliance import Compliance
    from rosebot.control.planner import expected_push

    soft = Capsule("twig", near.p0, near.p1, near.radius, Compliance(20.0, 0.1, 0.04))
    push_world = CollisionWorld(robot, [*world.obstacles, soft], margin=0.005, push=PushLimits())
    assert "twig" in push_world.push_path(plan.plan.sample(0.01).q)["branches"]
    assert "twig" not in expected_push(plan, push_world, 0.01)["branches"]
    assert plan.cut_margin_m == 0.002 and type(plan).from_dict(plan.to_dict()).cut_margin_m == 0.002
    with pytest.raises(ControlError, match="cut_margin_m"):
        PlanOptions(cut_margin_m=-0.001)


def test_transit_goes_through_a_via_posture_when_direct_collides(robot):
    from rosebot.control.collision import Box, CollisionWorld

    q0, q1 = np.array([-1.0, -1.2, 1.6, -1.9, -1.57, 0.0]), np.array([1.0, -1.2, 1.6, -1.9, -1.57, 0.0])
    mid = robot.fk(np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0]))[:3, 3]
    world = CollisionWorld(robot, [Box("post", mid, [0.03, 0.03, 0.03])])
    assert isinstance(plan_transit(robot, q0, q1, world), Unreachable)
    up = np.array([0.0, -1.57, 0.5, -1.57, -1.57, 0.0])
    segs = plan_transit(robot, q0, q1, world, via=[up])
    assert isinstance(segs, tuple) and len(segs) == 2
    assert np.allclose(segs[0].q_end, segs[1].q_start)


def test_a_move_may_leave_wood_it_starts_in_but_not_go_deeper_or_come_back(robot):
    from rosebot.control.collision import Box, CollisionWorld
    from rosebot.control.planner import plan_move

    q0 = np.array([-1.0, -1.2, 1.6, -1.9, -1.57, 0.0])
    q1, q2 = q0 + [0.6, 0, 0, 0, 0, 0], q0 + [-0.6, 0, 0, 0, 0, 0]
    # a post the jaws stand in (a plant model found it only now), lying the way q2 is
    post = Box("post", robot.fk(q0 + [-0.05, 0, 0, 0, 0, 0])[:3, 3], [0.03, 0.03, 0.03])
    world = CollisionWorld(robot, [post])
    assert world.check(q0) and world.clearance(q0, ["post"])["post"] < 0
    with pytest.raises(ControlError, match="names"):
        world.clearance(q0, ["hedge"])
    away = plan_move(robot, q0, q1, world)
    assert not isinstance(away, Unreachable) and not world.check(away.q_end)
    # it may not go deeper into it on the way out ...
    deeper = plan_move(robot, q0, q2, world)
    assert isinstance(deeper, Unreachable) and "post" in deeper.reason
    # ... and once clear of it, the post is an obstacle again: swinging back through it is refused
    there_and_back = plan_move(robot, q1, q2, world)
    assert isinstance(there_and_back, Unreachable) and "post" in there_and_back.reason
    # obstacles it did not start in stay obstacles all the way
    wall = Box("wall", robot.fk(q0 + [0.3, 0, 0, 0, 0, 0])[:3, 3], [0.03, 0.03, 0.03])
    blocked = plan_move(robot, q0, q1, CollisionWorld(robot, [post, wall]))
    assert isinstance(blocked, Unreachable) and "wall" in blocked.reason


def test_plan_rejects_gaps_and_bad_segments(robot):
    a = joint_motion(np.zeros(6), np.full(6, 0.1), robot.limits)
    b = jaw_motion(np.zeros(6), 0.0, 0.4, 0.3, "close")
    with pytest.raises(ControlError, match="do not chain"):
        Plan((a, b))
    with pytest.raises(ControlError, match="non-empty"):
        Plan(())
    with pytest.raises(ControlError, match="duration"):
        jaw_motion(np.zeros(6), 0.0, 0.4, 0.0, "close")
    with pytest.raises(ControlError, match="trajectory"):
        JointSegment("x", 1.0)
    with pytest.raises(ControlError, match="view_distance_m"):
        PlanOptions(view_distance_m=0.01)
    with pytest.raises(ControlError, match="q1"):
        joint_motion(np.zeros(6), np.full(6, 10.0), robot.limits)


def test_plan_of_a_target_beyond_reach_says_so(robot):
    target = CutTarget([1.8, 0.0, 0.3], [0, 0, 1], [1, 0, 0])
    res = plan_cut(robot, target, READY_Q, np.random.default_rng(0))
    assert isinstance(res, Unreachable) and res.stage == "ik" and res.position_error_m > 0.3
