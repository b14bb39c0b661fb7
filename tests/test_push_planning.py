"""Planning through thin wood: cantilever compliance, push limits in the collision world, what may be pushed.

The hand-drawn plant of ``test_compliant_scene``: cane 1 (8 mm), its side branch 2 (6 mm) and the tip 4 on that
(4 mm) are pushable; cane 3 (18 mm, above ``PUSH_DIAMETER_M``) is rigid. Forces in N, lengths in m.
"""

import numpy as np
import pytest

from rosebot.control.collision import Capsule, CollisionWorld, PushLimits, branch_capsules
from rosebot.control.compliance import Compliance, cantilever_compliance
from rosebot.control.errors import ControlError
from rosebot.control.robot import Robot
from rosebot.sim.episodes.ground_truth_cuts import CutRunConfig, run_cuts
from rosebot.sim.errors import SimError
from rosebot.sim.robot.obstacles import PUSH_LIMITS, plant_obstacles, push_keep_out
from rosebot.sim.world.plant_skeleton import CROWN, Branch, PlantSkeleton
from rosebot.sim.world.scene import HOME_Q
from rosebot.sim.world.wood import PUSH_DIAMETER_M, WoodMaterial


@pytest.fixture(scope="module")
def robot():
    return Robot()


def _skeleton():
    line = np.linspace
    cane = Branch(1, CROWN, 0, 0.0, line([0, 0, 0], [0, 0, 0.7], 15), np.full(15, 0.004))
    side = Branch(2, 1, 1, 0.55, line([0, 0, 0.55], [0, 0.15, 0.75], 8), np.full(8, 0.003))
    tip = Branch(4, 2, 2, 0.2, line([0, 0.15, 0.75], [0, 0.2, 0.8], 4), np.full(4, 0.002))
    thick = Branch(3, CROWN, 0, 0.0, line([0, -0.2, 0], [0, -0.2, 0.6], 15), np.full(15, 0.009))
    return PlantSkeleton((cane, side, tip, thick))


def test_cantilever_compliance_is_euler_bernoulli():
    c = cantilever_compliance(0.2, 0.003, 2e9, 0.02)
    inertia = np.pi * 0.003**4 / 4
    assert c.stiffness_n_per_m == pytest.approx(3 * 2e9 * inertia / 0.2**3)  # 47.7 N/m
    # strain at the clamp = M r / (E I) with M = F s
    delta = 0.01
    assert c.strain_per_m * delta == pytest.approx(c.stiffness_n_per_m * delta * 0.2 * 0.003 / (2e9 * inertia))
    with pytest.raises(ControlError, match="s_m"):
        cantilever_compliance(0.0, 0.003, 2e9, 0.02)
    with pytest.raises(ControlError, match="strain_fraction"):
        PushLimits(3.0, 1.5)


def test_branch_capsules_are_rigid_near_their_clamp_and_softer_further_out():
    pts = np.linspace([0, 0, 0], [0, 0, 0.3], 31)
    caps = branch_capsules("b", pts, np.full(31, 0.002), young_pa=1e9, break_strain=0.04, max_segments=6)
    assert caps[0].compliance is None  # starts at the clamp
    k = [c.compliance.stiffness_n_per_m for c in caps[1:]]
    assert all(a > b for a, b in zip(k, k[1:], strict=False))
    assert all(c.compliance is None for c in branch_capsules("b", pts, np.full(31, 0.002)))
    with pytest.raises(ControlError, match="young_pa and break_strain"):
        branch_capsules("b", pts, np.full(31, 0.002), young_pa=1e9)


def _capsule_through(robot, link: str, compliance):
    """Return a capsule crossing the robot geom ``link`` at home pose (base frame)."""
    world = CollisionWorld(robot, [])
    p = world.link_placements(HOME_Q)[link][:3, 3]
    return Capsule("twig", p - [0, 0.1, 0], p + [0, 0.1, 0], 0.003, compliance)


def test_a_pushable_twig_is_allowed_within_the_limits_and_refused_past_them(robot):
    link = next(n for n in CollisionWorld(robot, []).link_placements(HOME_Q) if "camera" in n or "wrist" in n)
    soft = Compliance(stiffness_n_per_m=20.0, strain_per_m=0.1, break_strain=0.04)
    twig = _capsule_through(robot, link, soft)
    assert CollisionWorld(robot, [twig], margin=0.005).check(HOME_Q)  # no push limits: rigid
    pushing = CollisionWorld(robot, [twig], margin=0.005, push=PushLimits(max_force_n=5.0, max_deflection_m=1.0))
    assert pushing.pushable == ("twig",)
    assert not pushing.check(HOME_Q)
    (push,) = pushing.pushes(HOME_Q)
    assert push.obstacle == "twig" and 0.005 < push.deflection_m < 0.2
    assert push.force_n == pytest.approx(20.0 * push.deflection_m)
    assert pushing.push_path(np.array([HOME_Q, HOME_Q]))["max_force_n"] == pytest.approx(push.force_n)
    assert pushing.rigid().check(HOME_Q)
    # too stiff for the force limit, or bent past half its breaking strain: refused
    stiff = _capsule_through(robot, link, Compliance(1e4, 0.1, 0.04))
    assert CollisionWorld(robot, [stiff], margin=0.005, push=PushLimits(max_force_n=5.0)).check(HOME_Q)
    brittle = _capsule_through(robot, link, Compliance(20.0, 10.0, 0.01))
    assert CollisionWorld(robot, [brittle], margin=0.005, push=PushLimits(max_force_n=5.0)).check(HOME_Q)
    # or pushed further than the deflection limit
    tight = PushLimits(max_force_n=5.0, max_deflection_m=0.5 * push.deflection_m)
    assert CollisionWorld(robot, [twig], margin=0.005, push=tight).check(HOME_Q)
    # a rigid obstacle stays rigid in a pushing world
    rigid = _capsule_through(robot, link, None)
    assert CollisionWorld(robot, [rigid], margin=0.005, push=PushLimits()).check(HOME_Q)



def test_planning_pushes_wood_only_where_no_plan_avoids_it(robot):
    from types import SimpleNamespace

    from rosebot.control.ik import Unreachable
    from rosebot.control.planner import plan_pushing_least
    from rosebot.control.segments import Plan, joint_motion

    link = next(n for n in CollisionWorld(robot, []).link_placements(HOME_Q) if "camera" in n or "wrist" in n)
    twig = _capsule_through(robot, link, Compliance(stiffness_n_per_m=20.0, strain_per_m=0.1, break_strain=0.04))
    push_world = CollisionWorld(robot, [twig], margin=0.005, push=PushLimits(max_force_n=5.0, max_deflection_m=1.0))
    away = HOME_Q + np.array([0.0, 0.6, 0.0, 0.0, 0.0, 0.0])
    assert push_world.pushes(HOME_Q) and not push_world.rigid().check(away)

    def still_at(q):  # a real Plan that barely moves the arm from ``q``
        return SimpleNamespace(plan=Plan((joint_motion(q, q + 1e-3, robot.limits, "hold"),)))

    def into(q):  # a real Plan from clear of the twig to ``q``
        return SimpleNamespace(plan=Plan((joint_motion(away, q, robot.limits, "reach"),)))

    def search(results):
        calls = []

        def plan_in(world):
            calls.append(world.push is not None)
            return results[len(calls) - 1]
        return plan_in, calls

    # a failure with the wood pushable is final: the rigid search would fail too
    plan_in, calls = search([Unreachable("none", stage="ik")])
    plan, world, push = plan_pushing_least(plan_in, push_world)
    assert isinstance(plan, Unreachable) and push is None and calls == [True]
    # a plan that pushes nothing is taken at once, in the rigid world
    clear = still_at(away)
    plan_in, calls = search([clear])
    plan, world, push = plan_pushing_least(plan_in, push_world)
    assert plan is clear and world.push is None and push is None and calls == [True]
    # a plan that pushes the twig gives way to a rigid one where there is one ...
    pushing = into(HOME_Q)
    plan_in, calls = search([pushing, clear])
    plan, world, push = plan_pushing_least(plan_in, push_world)
    assert plan is clear and world.push is None and push is None and calls == [True, False]
    # ... and is taken, with its expected push, where there is none
    plan_in, calls = search([pushing, Unreachable("none", stage="plan")])
    plan, world, push = plan_pushing_least(plan_in, push_world)
    assert plan is pushing and world is push_world and calls == [True, False]
    assert set(push["branches"]) == {"twig"} and 0 < push["max_force_n"] <= 5.0
    # what the arm already pushes where a plan starts is not that plan's push while it backs out of it
    plan_in, calls = search([still_at(HOME_Q)])
    plan, world, push = plan_pushing_least(plan_in, push_world)
    assert world.push is None and push is None and calls == [True]
    with pytest.raises(ControlError, match="push_world"):
        plan_pushing_least(plan_in, push_world.rigid())


def test_what_a_cut_keeps_out_of_pushing_and_what_is_thin_enough():
    sk = _skeleton()
    assert push_keep_out(sk, 2) == {1, 2, 4}  # its whole cane: the cane it grows on, the tip growing on it
    assert push_keep_out(sk, 4) == {1, 2, 4}
    assert push_keep_out(sk, 1) == {1, 2, 4}
    assert push_keep_out(sk, 3) == {3}
    wood = WoodMaterial(e_young=1e9, e_old=3e9)
    T = np.eye(4)
    caps = plant_obstacles(sk, T, T, wood=wood, keep=push_keep_out(sk, 3))
    soft = {c.name for c in caps if c.compliance is not None}
    assert soft == {"plant0/branch1", "plant0/branch2", "plant0/branch4"}  # the other cane
    assert 2 * 0.009 >= PUSH_DIAMETER_M > 2 * 0.004
    # cutting branch 2 keeps its cane still; what is left is the thick cane, rigid
    assert not any(c.compliance for c in plant_obstacles(sk, T, T, wood=wood, keep=push_keep_out(sk, 2)))
    assert not any(c.compliance for c in plant_obstacles(sk, T, T))  # no wood: all rigid


def test_twigs_growing_from_rigid_wood_may_be_pushed_when_cutting_a_sibling():
    line = np.linspace
    # a cane 20 mm thick at the crown tapering to 10 mm at 0.6 m: rigid (>= 16 mm) up to 0.24 m
    cane = Branch(1, CROWN, 0, 0.0, line([0, 0, 0], [0, 0, 0.6], 31), line(0.010, 0.005, 31))
    low = Branch(2, 1, 1, 0.10, line([0, 0, 0.10], [0.15, 0, 0.2], 6), np.full(6, 0.003))
    low_tip = Branch(5, 2, 2, 0.1, line([0.1, 0, 0.166], [0.15, 0.05, 0.2], 4), np.full(4, 0.002))
    mid = Branch(3, 1, 1, 0.20, line([0, 0, 0.20], [-0.15, 0, 0.3], 6), np.full(6, 0.003))
    high = Branch(4, 1, 1, 0.40, line([0, 0, 0.40], [0, 0.15, 0.5], 6), np.full(6, 0.003))
    sk = PlantSkeleton((cane, low, low_tip, mid, high))
    soft_s = 0.24
    assert 2 * float(np.interp(soft_s - 0.02, [0, 0.6], [0.010, 0.005])) >= PUSH_DIAMETER_M
    # the low and middle twigs grow from rigid wood: cutting one leaves the other (and the cane's top) free
    assert push_keep_out(sk, 2) == {2, 5}
    assert push_keep_out(sk, 5) == {2, 5}
    assert push_keep_out(sk, 3) == {3}
    # the high twig grows above the cane's first thin wood: a push there bends the cane below it, and back
    assert push_keep_out(sk, 4) == {1, 4}
    # cutting the cane itself keeps all of it still
    assert push_keep_out(sk, 1) == {1, 2, 3, 4, 5}
    # a model with no radii known keeps the whole cane, as wood of unknown thickness may bend
    unknown = PlantSkeleton(tuple(b if b.id != 1 else Branch(1, CROWN, 0, 0.0, b.points, np.full(31, 0.004))
                                  for b in sk.branches))
    assert push_keep_out(unknown, 2) == {1, 2, 3, 4, 5}
    with pytest.raises(SimError, match="branch_id"):
        push_keep_out(sk, 99)


@pytest.fixture(scope="module")
def compliant_seed2():
    return run_cuts(CutRunConfig(seed=2, cuts=5, video=False, wood="compliant"), log=lambda *_: None)


def test_cutting_through_thin_wood_makes_every_cut_asked(compliant_seed2):
    r = compliant_seed2
    assert r.ok, (r.problems, r.shortfalls)
    assert r.summary.cuts_attempted == 5 and r.summary.physics_instabilities == 0
    assert all(c.within_tolerance for c in r.cuts)
    contact = [c.plant_contact for c in r.cuts]
    assert all(pc is not None and pc["max_contact_force_n"] >= 0 for pc in contact)
    pushed = [pc["planned_push"] for pc in contact if pc["planned_push"] is not None]
    assert pushed, "seed 2's dense bush needs a push for one of its five cuts"
    for p in pushed:
        assert p["max_force_n"] <= PUSH_LIMITS.max_force_n
    agg = r.to_dict()["plant_contact"]
    assert agg["cuts_metered"] == 5 and agg["cuts_planned_to_push"] == len(pushed)


def test_a_compliant_oracle_episode_pushes_within_its_limits_and_reports_the_contact(tmp_path):
    import json

    from rosebot.sim.cli import main

    out = tmp_path / "ep"
    rc = main(["episode", "--seed", "12", "--oracle-vision", "--max-cuts", "1", "--no-video", "--wood", "compliant",
               "--out", str(out)])
    report = json.loads((out / "report.json").read_text())
    assert rc == 0 and report["ok"], report["problems"] + report["shortfalls"]
    assert report["settings"]["wood"] == "compliant" and report["summary"]["physics_instabilities"] == 0
    (cut,) = [c for c in report["cuts"] if c["attempted"]]
    assert cut["within_tolerance"]
    pc = cut["plant_contact"]
    assert set(pc) >= {"max_contact_force_n", "max_deflection_m", "target_deflection_m", "branches_touched",
                       "planned_push"}
    assert pc["planned_push"] is not None  # seed 12's first cut reaches through thin wood
    assert pc["planned_push"]["max_force_n"] <= PUSH_LIMITS.max_force_n
    agg = report["plant_contact"]
    assert agg["cuts_metered"] == 1 and agg["cuts_planned_to_push"] == 1
    assert agg["max_contact_force_n"] == pc["max_contact_force_n"]


def test_a_cut_out_of_reach_moves_the_mower_to_where_it_plans():
    from rosebot.control.planner import PlanOptions
    from rosebot.pruning import Cut
    from rosebot.sim.episodes.ground_truth_cuts import _plan_elsewhere, _standoff_now
    from rosebot.sim.robot.severing import PlantCutter
    from rosebot.sim.world.plant_mesh import plant_geometry
    from rosebot.sim.world.plant_skeleton import plant_pose
    from rosebot.sim.world.scene import build_scene

    sk = PlantSkeleton(_skeleton().branches[:2] + _skeleton().branches[3:])  # cane 1 with branch 2, cane 3
    geo = plant_geometry(sk, position=(1.02, 0.0, 0.0))  # beyond the arm's reach from the mower at the origin
    scene = build_scene([geo], wood="compliant", skeletons=[sk])
    T_wp = plant_pose(geo.position, geo.yaw)
    robot, cutter = Robot(), PlantCutter(scene, [sk])
    point = T_wp[:3, :3] @ np.array([0.0, 0.0, 0.35]) + T_wp[:3, 3]
    cut = Cut(1, point, np.array([0.0, 0.0, 1.0]), 0.008, "test", "out of reach", "world", 0.35)
    here = _standoff_now(scene, np.array(geo.position[:2]))
    assert here.distance_m == pytest.approx(1.02) and here.bearing_rad == pytest.approx(0.0)
    found, q, move = _plan_elsewhere(scene, robot, cutter, cut, HOME_Q.copy(), np.random.default_rng(0),
                                     "plant0/branch1", PlanOptions(), CutRunConfig(video=False, wood="compliant"),
                                     T_wp, [cutter], np.array(geo.position[:2]))
    assert found is not None and move is not None, "no stand-off reaches the cut"
    plan, world, _ = found
    assert move["to"]["distance_m"] < 0.75 and scene.base_pose[0] > 0.25  # the mower drove towards the bush
    assert np.allclose(q, HOME_Q) and plan.plan.duration > 0
    assert not world.check(HOME_Q)


def test_a_cut_not_planned_says_what_kind_of_obstacle_it_met():
    from rosebot.control.collision import Collision
    from rosebot.sim.episodes.blocked import BLOCKERS, blocked_by

    sk = _skeleton()  # cane 1 (8 mm) with side 2 and tip 4; cane 3 (18 mm)
    robot = ["forearm_geom", "fixed_jaw", "mower_hull"]  # the arm's geoms and its mower's
    hits = [Collision("fixed_jaw", "plant0/branch1"), Collision("forearm_geom", "plant0/branch3"),
            Collision("upper_arm_geom", "mower_hull"), Collision("fixed_jaw", "ground"),
            Collision("wrist_1_geom", "forearm_geom"), Collision("fixed_jaw", "plant0/branch1")]
    got = blocked_by(hits, sk, 4, robot)
    assert got == {"target_cane": ["plant0/branch1"], "thick_wood": ["plant0/branch3"],
                   "robot": ["forearm_geom", "mower_hull"], "scenery": ["ground"]}
    assert list(got) == [k for k in BLOCKERS if k in got]
    # cutting the thick cane: the thin cane is other wood, thin
    assert blocked_by(hits[:1], sk, 3, robot) == {"thin_wood": ["plant0/branch1"]}
    assert blocked_by([], sk, 4, robot) is None  # no cut pose converged: nothing to show
    assert blocked_by([Collision("fixed_jaw", "model/branch2")], sk, None, robot) == {"thin_wood": ["model/branch2"]}
