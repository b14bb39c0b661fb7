"""The cutting physics holds, and when it does not the run says so: instability watch, falling pieces.

The long test cuts 3 branches on one seeded bush of each season and checks that MuJoCo never warned of an
instability and that simulated time only ever moved forward by one timestep; the same check over all 22 seeds
of ``STABLE_SEEDS`` is ``assets/examples/physics_sweep.py`` (README, Results), whose functions these tests run.
"""

import importlib.util
import json

import mujoco
import numpy as np
import pytest

import rosebot.sim.episodes.ground_truth_cuts as gt
from rosebot.assets import asset_path
from rosebot.control.robot import Robot
from rosebot.control.segments import Plan, joint_motion
from rosebot.sim.cli import EXIT_INCOMPLETE, main
from rosebot.sim.robot.execution import PhysicsWatch, execute_plan
from rosebot.sim.robot.pieces import WOOD_DENSITY, piece_body
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_skeleton import CROWN, Branch, PlantSkeleton
from rosebot.sim.world.scene import HOME_Q, build_scene

_spec = importlib.util.spec_from_file_location("physics_sweep", asset_path("examples", "physics_sweep.py"))
sweep = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sweep)
#: One seed of each season out of the sweep's ``STABLE_SEEDS`` (the cheapest of each, 11-17 s of 3 cuts on 2 busy
#: cores); every ``rosebot cut`` runs in the garden environment, so seasons are what the seeds vary in kind.
SEASON_SEEDS = {"winter": 7, "spring": 9, "summer": 22, "autumn": 20}


@pytest.fixture(scope="module")
def robot():
    return Robot()


def _small_move(robot):
    return Plan((joint_motion(HOME_Q, HOME_Q + 0.05, robot.limits, "move"),))


def _poison(after_s, field, value):
    def hook(scene, t):
        if t >= after_s:
            getattr(scene.data, field)[:] = value
    return hook


def test_a_non_finite_state_stops_execution_and_says_why(robot):
    scene = build_scene()
    plan = _small_move(robot)
    report = execute_plan(scene, plan, robot, [_poison(0.05, "qvel", np.nan)])
    assert not report.completed
    assert report.instability is not None
    assert report.sim_s < plan.duration and len(report.q_log) == round(report.sim_s / robot.limits.dt)


def test_mujoco_instability_warning_is_caught(robot):
    scene = build_scene()
    plan = _small_move(robot)
    report = execute_plan(scene, plan, robot, [_poison(0.05, "qvel", 1e200)])
    assert not report.completed and "MuJoCo" in report.instability and "unstable" in report.instability
    assert sum(scene.data.warning[w].number for w in (mujoco.mjtWarning.mjWARN_BADQVEL,
                                                      mujoco.mjtWarning.mjWARN_BADQACC)) >= 1


def test_a_clean_plan_completes(robot):
    scene = build_scene()
    report = execute_plan(scene, _small_move(robot), robot)
    assert report.completed and report.instability is None


def test_watch_catches_time_going_back():
    scene = build_scene()
    watch = PhysicsWatch(scene)
    mujoco.mj_step(scene.model, scene.data)
    assert watch.check_step() is None
    scene.data.time = 0.0
    mujoco.mj_step(scene.model, scene.data)
    assert "sim time went" in watch.check_step()


def test_piece_mass_and_inertia_are_a_wooden_cylinder():
    r, L = 0.003, 0.2
    b = Branch(1, CROWN, 0, 0.0, np.linspace([0, 0, 0], [0, 0, L], 21), np.full(21, r))
    body = piece_body(PlantSkeleton((b,)))
    m = WOOD_DENSITY * np.pi * r**2 * L
    assert body.mass == pytest.approx(m, rel=1e-9)
    assert body.com == pytest.approx([0, 0, L / 2])
    moments, _ = body.principal()
    assert sorted(moments) == pytest.approx(sorted([m * r**2 / 2, m * (3 * r**2 + L**2) / 12,
                                                    m * (3 * r**2 + L**2) / 12]), rel=1e-6)


def test_a_run_that_met_an_instability_fails_loudly(tmp_path, monkeypatch, capsys):
    real = gt.execute_plan

    def unstable(scene, plan, robot, hooks=(), **kw):
        return real(scene, plan, robot, [*hooks, _poison(1.0, "qvel", 1e200)], **kw)

    monkeypatch.setattr(gt, "execute_plan", unstable)
    rc = main(["cut", "--seed", "3", "--cuts", "2", "--no-video", "--out", str(tmp_path)])
    assert rc == EXIT_INCOMPLETE
    assert "incomplete" in capsys.readouterr().err
    report = json.loads((tmp_path / "report.json").read_text())
    assert not report["ok"] and report["summary"]["physics_instabilities"] == 1
    (cut,) = report["cuts"]  # the run stopped at the unstable cut
    assert cut["failure_kind"] == "physics" and not cut["within_tolerance"] and cut["severed_branch_id"] is None
    assert report["summary"]["cuts_within_tolerance"] == 0


def test_fewer_cuts_than_asked_exit_3_and_say_what_was_done(tmp_path, capsys):
    rc = main(["cut", "--seed", "26", "--cuts", "3", "--no-video", "--out", str(tmp_path)])
    assert rc == EXIT_INCOMPLETE
    err = capsys.readouterr().err
    report = json.loads((tmp_path / "report.json").read_text())
    n = report["summary"]["cuts_attempted"]
    assert n < 3 and f"only {n} of 3 cuts" in err and report["summary"]["unplanned_cuts"] == 3 - n


@pytest.mark.slow
def test_one_bush_of_each_season_cut_three_times_stays_stable():
    executed = 0
    for season, seed in SEASON_SEEDS.items():
        assert seed in sweep.STABLE_SEEDS and generate_plant(run_seeds(seed).rng("plant")).params["season"] == season
        report, times = sweep.watched_run(seed, 3)
        assert report.summary.physics_instabilities == 0, (seed, report.problems)
        assert all(c.failure_kind != "physics" for c in report.cuts)
        dt = np.diff(times)
        assert len(times) > 1000 * report.summary.cuts_attempted, seed  # every step of every cut was watched
        assert np.all(dt > 0) and np.allclose(dt, 0.002), seed
        assert sweep.problems_of(report, times) == [], seed
        executed += report.summary.cuts_attempted
    assert executed >= 11  # of 12, as the sweep's 60 of 66


def test_the_sweep_reports_an_unstable_run_and_time_going_back(monkeypatch):
    real = gt.execute_plan

    def rewind(scene, t):
        if t >= 1.0:
            scene.data.time = 0.0

    def time_reset(scene, plan, robot, hooks=(), **kw):
        return real(scene, plan, robot, [rewind, *hooks], **kw)  # before the sweep's hook: it logs the rewound time

    monkeypatch.setattr(gt, "execute_plan", time_reset)
    report, times = sweep.watched_run(3, 2)
    assert gt.execute_plan is time_reset  # the sweep put back what it wrapped
    problems = sweep.problems_of(report, times)
    assert len(problems) == 3 and "1 physics instabilities" in problems[0] and problems[1] == "cut 0 failed for physics"
    assert problems[2].startswith("sim time stepped by -") and np.any(np.diff(times) <= 0)
