"""Collision checks through Pinocchio + coal: self collisions as MuJoCo sees them, obstacles, reports."""

import numpy as np
import pytest

from rosebot.control.collision import (
    CUTTER_JAW_GEOMS,
    Box,
    Capsule,
    Collision,
    CollisionWorld,
    HalfSpace,
    branch_capsules,
)
from rosebot.control.errors import ControlError
from rosebot.control.robot import Robot
from rosebot.sim.robot.obstacles import scene_obstacles
from rosebot.sim.world.scene import ARM_PREFIX, build_scene

Q_FORWARD = np.array([0.0, -1.2, 1.6, -1.9, -1.5708, 0.0])  # cutter pointing down, ahead of the robot


@pytest.fixture(scope="module")
def robot():
    return Robot()


def test_self_collisions_match_mujoco(robot):
    scene = build_scene([])
    m, d = scene.model, scene.data
    arm = {i for i in range(m.ngeom) if m.geom(i).name.startswith(ARM_PREFIX)}
    world = CollisionWorld(robot, [])
    rng = np.random.default_rng(0)
    with_contacts = 0
    for _ in range(300):
        q = robot.random_configuration(rng)
        scene.set_arm(q)
        mj = {frozenset((m.geom(c.geom1).name[len(ARM_PREFIX):], m.geom(c.geom2).name[len(ARM_PREFIX):]))
              for c in d.contact[:d.ncon] if c.geom1 in arm and c.geom2 in arm and c.dist < 0}
        ours = {frozenset((c.link, c.obstacle)) for c in world.check(q)}
        assert ours == mj
        with_contacts += bool(mj)
    assert with_contacts > 20  # the comparison saw real self-contacts


def test_obstacles_report_link_and_name(robot):
    T = robot.fk(Q_FORWARD)
    p = T[:3, 3]
    # a vertical branch through the jaw centre runs along the cutter's axis: the housing hits it
    branch = branch_capsules("b7", np.array([p - [0, 0, 0.3], p + [0, 0, 0.3]]), np.full(2, 0.004))
    world = CollisionWorld(robot, branch)
    hits = world.check(Q_FORWARD)
    assert Collision("cutter_housing", "b7") in hits
    assert all(h.obstacle == "b7" for h in hits)
    assert str(hits[0]).endswith("hits b7")
    assert world.check(Q_FORWARD, first_only=True) == hits[:1]
    # far away: nothing
    assert CollisionWorld(robot, [Capsule("far", [3, 0, 0], [3, 0, 1], 0.01)]).check(Q_FORWARD) == []


def test_allowed_pairs_let_the_jaws_touch_the_target(robot):
    T = robot.fk(Q_FORWARD)
    p, y = T[:3, 3], T[:3, 1]
    # a branch along the jaw hinge axis through the jaw centre: between the jaws, touching with a margin
    branch = [Capsule("target", p - 0.05 * y, p + 0.05 * y, 0.0045)]
    strict = CollisionWorld(robot, branch, margin=0.005)
    assert {h.link for h in strict.check(Q_FORWARD)} <= set(CUTTER_JAW_GEOMS)
    assert strict.check(Q_FORWARD)
    assert strict.with_allowed((g, "target") for g in CUTTER_JAW_GEOMS).check(Q_FORWARD) == []
    assert CollisionWorld(robot, branch).check(Q_FORWARD) == []  # no margin: it fits the 14 mm opening


def test_ground_and_boxes(robot):
    ground = HalfSpace("ground", [0, 0, 1], -0.30)
    world = CollisionWorld(robot, [ground])
    assert world.check(Q_FORWARD) == []
    low = CollisionWorld(robot, [HalfSpace("raised", [0, 0, 1], robot.fk(Q_FORWARD)[2, 3] + 0.05)])
    assert any(h.obstacle == "raised" for h in low.check(Q_FORWARD))
    box = Box("crate", robot.fk(Q_FORWARD)[:3, 3], [0.05, 0.05, 0.05])
    assert CollisionWorld(robot, [box]).check(Q_FORWARD)


def test_scene_obstacles_are_the_colliding_statics(robot):
    scene = build_scene([])
    names = {o.name for o in scene_obstacles(scene)}
    assert {"ground", "mower_hull", "arm_mount"} <= names
    assert not any(n.startswith("env/") or n.startswith(ARM_PREFIX) for n in names)
    ground = next(o for o in scene_obstacles(scene) if o.name == "ground")
    assert np.allclose(ground.normal, [0, 0, 1]) and ground.offset == pytest.approx(-0.30)


def test_check_path_returns_first_sample_of_each_contact(robot):
    T = robot.fk(Q_FORWARD)
    wall = Box("wall", T[:3, 3] + [0.0, 0.3, 0.0], [0.3, 0.02, 0.3])
    qs = np.array([Q_FORWARD + [k * 0.05, 0, 0, 0, 0, 0] for k in range(12)])
    hits = CollisionWorld(robot, [wall]).check_path(qs)
    assert hits and all(c.obstacle == "wall" for _, c in hits)
    first = CollisionWorld(robot, [wall]).check_path(qs, first_only=True)
    assert len(first) == 1 and first[0][1].obstacle == "wall"


def test_validation(robot):
    with pytest.raises(ControlError, match="radius"):
        Capsule("c", [0, 0, 0], [0, 0, 1], 0.0)
    with pytest.raises(ControlError, match="half_size"):
        Box("b", [0, 0, 0], [0.1, -0.1, 0.1])
    with pytest.raises(ControlError, match="normal"):
        HalfSpace("h", [0, 0, 0], 0.0)
    with pytest.raises(ControlError, match="margin"):
        CollisionWorld(robot, [], margin=-1.0)
    with pytest.raises(ControlError, match="allowed link"):
        CollisionWorld(robot, [], allowed=[("wheel", "x")])
    with pytest.raises(ControlError, match="obstacles"):
        CollisionWorld(robot, ["not an obstacle"])
    with pytest.raises(ControlError, match="points"):
        branch_capsules("b", np.zeros((1, 3)), np.ones(1))


def test_branch_capsules_cover_the_polyline():
    pts = np.column_stack([np.zeros(50), np.zeros(50), np.linspace(0, 0.49, 50)])
    r = np.linspace(0.006, 0.002, 50)
    caps = branch_capsules("b", pts, r, max_segments=5)
    assert len(caps) == 5
    assert np.allclose(caps[0].p0, pts[0]) and np.allclose(caps[-1].p1, pts[-1])
    assert caps[0].radius == pytest.approx(r[0]) and all(c.radius >= 0.002 for c in caps)
    T = np.eye(4)
    T[:3, 3] = [1, 2, 3]
    assert np.allclose(branch_capsules("b", pts, r, T)[0].p0, [1, 2, 3])
