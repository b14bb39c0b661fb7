"""Compliant wood in the scene: a bush that stands still, a twig the arm pushes, a cut that splits a chain.

The hand-drawn plant of ``test_cutting``: cane 1 straight up from the crown (8 mm), branch 2 leaving it at
0.55 m (6 mm), cane 3 (18 mm: above ``RIGID_DIAMETER_M``, welded) 0.2 m to the side.
"""

import mujoco
import numpy as np
import pytest

from rosebot.control.collision import CollisionWorld
from rosebot.control.ik import CutTarget, Unreachable, solve_pose_ik
from rosebot.control.planner import plan_cut
from rosebot.control.robot import Robot
from rosebot.sim.episodes.ground_truth_cuts import CutRunConfig, run_cuts
from rosebot.sim.errors import SimError
from rosebot.sim.robot.execution import WOOD_BREAK_EVERY, PhysicsWatch, TrackingController, execute_plan
from rosebot.sim.robot.obstacles import plant_obstacles, scene_obstacles
from rosebot.sim.robot.plant_contact import PlantContactMeter
from rosebot.sim.robot.severing import PlantCutter
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.compliant_plant import WOOD_GEOM_PATTERN, wood_table
from rosebot.sim.world.plant_generator import generate_plant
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


def _deviation(a: PlantSkeleton, b: PlantSkeleton) -> float:
    """Return the largest distance (m) between the same samples of two skeletons with the same branches."""
    assert a.ids == b.ids
    return max(float(np.linalg.norm(x.points - y.points, axis=1).max()) for x, y in
               zip(a.branches, b.branches, strict=True))


@pytest.fixture(scope="module")
def robot():
    return Robot()


@pytest.fixture(scope="module")
def bush0():
    """The seed-0 bush of ``rosebot cut --seed 0`` in its scene, with compliant wood."""
    seeds = run_seeds(0)
    skeleton = generate_plant(seeds.rng("plant"))
    geometry = plant_geometry(skeleton)
    scene = build_scene([geometry], seed=seeds.rng("scene"), wood="compliant", skeletons=[skeleton])
    return skeleton, scene, geometry


def _drawn_plant(robot):
    """Return (skeleton, scene, T_wp, plan of a cut across cane 1 at CUT_HEIGHT) for the hand-drawn plant."""
    sk = _skeleton()
    geo = plant_geometry(sk, position=(0.55, 0.0, 0.0))
    scene = build_scene([geo], wood="compliant", skeletons=[sk])
    T_wp = plant_pose(geo.position, geo.yaw)
    world = CollisionWorld(robot, scene_obstacles(scene) + plant_obstacles(sk, T_wp, scene.T_world_base),
                           margin=0.005)
    T_bw = np.linalg.inv(scene.T_world_base)
    p = T_wp[:3, :3] @ [0, 0, CUT_HEIGHT] + T_wp[:3, 3]
    target = CutTarget(T_bw[:3, :3] @ p + T_bw[:3, 3], [0, 0, 1], [1, 1, 0], 0.008, 1)
    plan = plan_cut(robot, target, HOME_Q, np.random.default_rng(0), world, "plant0/branch1", via=(HOME_Q,))
    assert not isinstance(plan, Unreachable), plan
    return sk, scene, T_wp, plan


def test_a_compliant_bush_stands_still_for_two_seconds_and_its_truth_is_its_rest_shape(bush0):
    skeleton, scene, geometry = bush0
    m = scene.model
    assert scene.wood == "compliant" and len(scene.compliant) == 1
    # every branch is drawn (its mesh split among its segments, labelled as the branch) and has wood to touch
    assert sorted({int(x) for x in scene.geom_label[scene.geom_label > 0]}) == sorted(skeleton.ids)
    for bm in geometry.branches:  # every face of the branch's mesh is drawn once, on a segment body of its wood
        geoms = np.flatnonzero(scene.geom_label == bm.branch_id)
        assert sum(int(m.mesh_facenum[m.geom_dataid[g]]) for g in geoms) == len(bm.mesh.faces)
        assert all(m.body(m.geom_bodyid[g]).name.startswith(f"plant0/wood/{bm.branch_id}.") for g in geoms)
    leaves = [g for g in range(m.ngeom) if m.geom(g).name.endswith(("/leaves0", "/leaves1"))]
    assert skeleton.leaves and leaves  # leaves ride on the wood they grow on, unlabelled
    assert all(m.body(m.geom_bodyid[g]).name.startswith("plant0/wood/") for g in leaves)
    assert not scene.geom_label[leaves].any()
    wood = {int(WOOD_GEOM_PATTERN.match(m.geom(g).name).group(2)) for g in range(m.ngeom)
            if WOOD_GEOM_PATTERN.match(m.geom(g).name)}
    assert wood == set(skeleton.ids)
    cutter = PlantCutter(scene, [skeleton])
    watch = PhysicsWatch(scene)
    for _ in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, scene.data)
        assert watch.check_step() is None
    assert not watch.wood_breaks
    assert scene.data.ntree_awake < m.ntree  # the still bush sleeps (only the arm stays awake)
    now = cutter.skeletons[0]
    assert now.ids == skeleton.ids and [b.parent for b in now.branches] == [b.parent for b in skeleton.branches]
    assert _deviation(now, skeleton) < 0.003  # prestressed: it stands in its generated shape
    # the truth is read from the body poses: a sample is where its segment's capsule is
    table = wood_table(m, scene.compliant[0])
    T_pw = np.linalg.inv(scene.compliant[0].T_world_plant)
    pts = table.points(cutter.truth_data()) @ T_pw[:3, :3].T + T_pw[:3, 3]
    for b in now.branches:
        assert np.abs(pts[table.sample_branch == b.id] - b.points).max() < 1e-9


def test_the_contact_report_is_zero_when_nothing_touches_the_wood(bush0):
    skeleton, scene, _ = bush0
    meter = PlantContactMeter(scene)
    for _ in range(100):
        mujoco.mj_step(scene.model, scene.data)
        meter(scene, scene.data.time)
    s = meter.summary(skeleton.ids[0])
    assert s["max_contact_force_n"] == 0.0 and s["branches_touched"] == []
    assert s["max_deflection_m"] < 1e-3 and s["target_deflection_m"] <= s["max_deflection_m"]


def test_pushing_a_twig_deflects_it_and_the_truth_follows(robot):
    sk, scene, T_wp, plan = _drawn_plant(robot)
    scene.set_arm(plan.q_cut)  # the jaws round cane 1, clear of it
    for _ in range(500):
        mujoco.mj_step(scene.model, scene.data)
    assert scene.data.ntree_awake == 1  # the cane has fallen asleep: the arm's touch must wake it
    cutter, meter, watch = PlantCutter(scene, [sk]), PlantContactMeter(scene), PhysicsWatch(scene)
    T_cut = robot.fk(plan.q_cut)
    qs, q = [plan.q_cut], plan.q_cut
    for off in np.linspace(0.0, 0.03, 16)[1:]:  # then 3 cm across the opening: the fixed jaw pushes the cane
        T = T_cut.copy()
        T[:3, 3] -= off * T_cut[:3, 0]  # the fixed jaw is on +x (the moving blade, on -x, cuts: it passes through)
        q = solve_pose_ik(robot, T, q).q
        qs.append(q)
    qs = np.array(qs)
    ctl = TrackingController(scene)
    jaw = float(scene.data.qpos[scene.jaw_qpos_adr])
    for k in range(1000):
        u = min(k / 600, 1.0) * (len(qs) - 1)
        q_ref = np.array([np.interp(u, np.arange(len(qs)), qs[:, j]) for j in range(6)])
        mujoco.mj_step1(scene.model, scene.data)
        ctl.apply(q_ref, np.zeros(6), np.zeros(6), jaw)
        mujoco.mj_step2(scene.model, scene.data)
        assert watch.check_step() is None
        meter(scene, scene.data.time)
        cutter(scene, scene.data.time)
    s = meter.summary(1)
    assert s["branches_touched"] == [1]
    assert 0.05 < s["max_contact_force_n"] < 20.0  # a cane of 28 N/m at 0.35 m, pushed 2-3 cm
    assert s["target_deflection_m"] > 0.01 and s["max_deflection_m"] >= s["target_deflection_m"]
    moved = cutter.skeletons[0].branch(1).point_at(CUT_HEIGHT)[0] - sk.branch(1).point_at(CUT_HEIGHT)[0]
    push = -(scene.T_world_base[:3, :3] @ T_cut[:3, 0])[:2]  # plant frame = world axes here
    assert moved[:2] @ push > 0.015 and abs(moved[2]) < 0.005  # the truth moved with the push, sideways
    jaw_centre = scene.site_pose(ARM_PREFIX + "cut_point")[:3, 3] - T_wp[:3, 3]
    s_near, dist = cutter.skeletons[0].branch(1).project(jaw_centre)
    assert dist < 0.02  # the cane is still at the jaws, where the arm holds it
    assert not watch.wood_breaks  # 2-3 cm on a 0.35 m cane bends it far below breaking


def test_a_cut_on_compliant_wood_severs_the_branch_the_piece_falls_the_rest_keeps_its_shape(robot):
    sk, scene, T_wp, plan = _drawn_plant(robot)
    cutter, meter = PlantCutter(scene, [sk]), PlantContactMeter(scene)
    nbody = scene.model.nbody
    report = execute_plan(scene, plan.plan, robot, [cutter, meter], settle_s=3.5)
    assert report.completed, report.instability
    assert not report.wood_breaks
    severed = [e for e in cutter.events if e.outcome == "severed"]
    assert len(severed) == 1 and severed[0].branch_id == 1 and set(severed[0].detached_ids) == {1, 2}
    assert severed[0].lateral_m < 0.002 and severed[0].branch_points is not None
    rest, now = cutter.rest_skeletons[0], cutter.skeletons[0]
    assert rest.ids == [1, 3] and rest.branch(1).length == pytest.approx(CUT_HEIGHT, abs=0.002)
    assert _deviation(now, rest) < 0.003  # the standing part stands as it stood
    assert cutter.frozen == ["plant0/cut0"]  # the piece fell and came to rest
    piece = scene.model.body("plant0/cut0").id
    assert scene.data.xpos[piece][2] < 0.15
    assert scene.model.nbody < nbody  # the chain above the cut and branch 2 left the plant's wood
    assert sorted({int(x) for x in scene.geom_label[scene.geom_label > 0]}) == [1, 3]
    assert rest.params["cuts"][0]["branch_id"] == 1 and "point_rest" in rest.params["cuts"][0]
    # the standing wood is prestressed again and sound: one more second changes nothing
    watch = PhysicsWatch(scene)
    for _ in range(500):
        mujoco.mj_step(scene.model, scene.data)
        assert watch.check_step() is None
    assert _deviation(cutter.skeletons[0], rest) < 0.003


def test_wood_bent_past_breaking_is_reported_not_silent():
    sk = _skeleton()
    scene = build_scene([plant_geometry(sk, position=(0.55, 0.0, 0.0))], wood="compliant", skeletons=[sk])
    watch = PhysicsWatch(scene)
    cable = scene.compliant[0].cables[2]
    j = scene.model.joint(cable.joints[1][0])
    for _ in range(WOOD_BREAK_EVERY):  # held bent: 1 rad over a 4 cm node of 6 mm wood is 7 % strain; it takes 2-4 %
        scene.data.qpos[j.qposadr[0]] = 1.0
        scene.data.qvel[:] = 0.0
        mujoco.mj_step(scene.model, scene.data)
        assert watch.check_step() is None
    found = watch.wood_breaks
    assert all(b.strain > b.limit for b in found)
    assert any(b.cable == cable.name and b.node == 1 for b in found)  # named where it was bent


def test_bad_wood_options_are_refused_in_one_line():
    sk = _skeleton()
    geo = plant_geometry(sk)
    for kwargs, name in (({"wood": "soft"}, "wood"), ({"wood": "compliant"}, "skeletons"),
                         ({"wood": "compliant", "skeletons": [generate_plant(np.random.default_rng(1))]}, "skeletons"),
                         ({"skeletons": [sk]}, "skeletons")):
        with pytest.raises(SimError) as e:
            build_scene([geo], **kwargs)
        assert name in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(SimError, match="compliant"):
        PlantContactMeter(build_scene([geo]))
    with pytest.raises(SimError, match="wood"):
        CutRunConfig(wood="soft")


@pytest.mark.slow
def test_rigid_and_compliant_wood_give_the_same_cut_on_a_seed():
    reports = {w: run_cuts(CutRunConfig(seed=2, cuts=1, video=False, wood=w), log=lambda *_: None)
               for w in ("rigid", "compliant")}
    rigid, compliant = reports["rigid"], reports["compliant"]
    assert CutRunConfig().wood == "rigid"  # rigid is the default
    assert rigid.ok and compliant.ok, (rigid.problems, compliant.problems)
    assert rigid.summary.physics_instabilities == compliant.summary.physics_instabilities == 0
    (a,), (b,) = rigid.cuts, compliant.cuts
    assert a.cut.branch_id == b.cut.branch_id and a.severed_branch_id == b.severed_branch_id == a.cut.branch_id
    assert a.within_tolerance and b.within_tolerance
    assert abs(a.lateral_error_m - b.lateral_error_m) < 5e-4
