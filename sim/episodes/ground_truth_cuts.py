"""The ground-truth cutting run: ``rosebot cut --seed S --cuts N --out DIR``.

Grows the seeded bush, asks the pruning rule ``clean_cut_points`` for every clean cut point on its
ground-truth skeleton (no vision), and cuts N of them, tried in a seeded order (the branches furthest from the
crown first, so that no cut takes off wood another candidate is on), one after another with the
whole control stack: cut-pose IK -> collision-checked trajectory -> tracking at the control rate in MuJoCo
-> jaws closing -> severing. Every step is watched for physics instability; a run that met one, or did
fewer cuts than asked, says so in its report and ``rosebot cut`` exits with code 3.

Writes ``DIR/report.json`` (:class:`rosebot.sim.episodes.report.EpisodeReport`), ``DIR/cut_log.json``
(per-cut details: IK, tracking per segment, the candidates tried and why they failed, the rule's notes
on branches without a clean point) and ``DIR/cut.mp4`` from an outside camera. Points are in the world
frame (m). ``ik_failures`` counts candidate points whose cut pose had no valid IK solution for any
approach direction tried; ``collisions`` counts executed cuts whose tracked joint trajectory brought the
arm or cutter into contact (no margin) with the ground, the mower, itself or a branch other than the one
being cut (``rosebot.control.collision`` on the logged joint angles, every 5th control step). Planning
keeps ``collision_margin_m`` of clearance.

``wood`` (``--wood``): ``"rigid"`` (the default) or ``"compliant"`` (:mod:`rosebot.sim.world.scene`). With
compliant wood the ground truth follows the wood (``PlantCutter.skeletons``): each cut is planned to its point
where its branch is when planning starts (same arc length), judged against the branch where it was when the
jaws closed (``CutEvent.branch_points``), the obstacles are the wood where it stands; and each cut's entry in
``cut_log.json`` has ``plant_contact`` (:class:`rosebot.sim.robot.plant_contact.PlantContactMeter`: the most
contact force the arm and cutter put on the plant in N, the largest deflection of any branch and of the target
branch in m, the branches touched) and ``wood_breaks`` (wood bent past its breaking strain; each is also one of
the report's problems, so the run exits 3).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rosebot.control.accuracy import cut_error
from rosebot.control.approach import approach_directions
from rosebot.control.collision import CUTTER_JAW_GEOMS, CollisionWorld
from rosebot.control.ik import CutTarget, IKOptions, Unreachable
from rosebot.control.planner import PlanOptions, plan_cut, plan_pushing_least, plan_transit
from rosebot.control.robot import Robot
from rosebot.control.segments import Plan
from rosebot.pruning import Cut, Tool, run_rule
from rosebot.sim.episodes.report import CutOutcome, EpisodeReport, EpisodeSummary
from rosebot.sim.episodes.standoff import Standoff, alternative_standoffs
from rosebot.sim.errors import SimError, check_choice
from rosebot.sim.robot.execution import execute_plan
from rosebot.sim.robot.obstacles import (
    PUSH_LIMITS,
    PUSH_SAMPLE_S,
    TRUTH_CUT_MARGIN_M,
    plant_obstacles,
    push_keep_out,
    scene_obstacles,
)
from rosebot.sim.robot.plant_contact import PlantContactMeter
from rosebot.sim.robot.severing import PlantCutter
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT, ENVIRONMENTS
from rosebot.sim.world.plant_skeleton import DETACHED, PlantSkeleton, plant_pose
from rosebot.sim.world.scene import HOME_Q, WOOD_MODES, Scene, branch_geom_name
from rosebot.sim.world.wind import Wind, check_wind
from rosebot.sim.world.wood import bush_wood

__all__ = ["CUT_IK_OPTIONS", "CutRunConfig", "run_cuts"]

#: The cut-pose IK of each plan: 16 seeds an approach. A plan that may push wood is one search, not a rigid
#: search and then a pushing one (:func:`rosebot.control.planner.plan_pushing_least`), so each search samples
#: twice the seeds of the default; the rigid runs plan with the same.
CUT_IK_OPTIONS = IKOptions(n_seeds=16)


@dataclass(frozen=True)
class CutRunConfig:
    """Settings of a cutting run: seed, cuts, environment, video size (px) and rate (fps), margins (m).

    ``rule_params`` go to the ``clean_cut_points`` rule (see :mod:`rosebot.pruning.rules.clean_cut_points`);
    ``min_tolerance_m`` is the least lateral tolerance a branch must leave in the jaws; ``wood`` how the bush's
    wood is simulated (``WOOD_MODES``: rigid or compliant); ``max_base_moves`` how often the mower may move to
    another stand-off when a cut cannot be planned from where it stands; ``wind_mps`` the mean of a seeded gusting
    wind (m/s, :mod:`rosebot.sim.world.wind`; compliant wood only, 0: still air).
    """

    seed: int = 0
    cuts: int = 3
    env: str = DEFAULT_ENVIRONMENT
    width: int = 640
    height: int = 360
    fps: float = 25.0
    video: bool = True
    min_tolerance_m: float = 0.0015
    collision_margin_m: float = 0.005
    max_attempts_per_cut: int = 12
    rule_params: dict = field(default_factory=dict)
    wood: str = "rigid"
    wind_mps: float = 0.0
    max_base_moves: int = 3

    def __post_init__(self) -> None:
        run_seeds(self.seed)  # validates the seed
        check_choice("wood", self.wood, WOOD_MODES)
        object.__setattr__(self, "wind_mps", check_wind(self.wind_mps, "wind_mps"))
        if self.wind_mps > 0 and self.wood != "compliant":
            raise SimError("wind_mps > 0 needs wood='compliant': rigid wood does not move in a wind")
        if isinstance(self.cuts, bool) or not isinstance(self.cuts, (int, np.integer)) or self.cuts < 1:
            raise SimError(f"cuts must be an integer >= 1, got {self.cuts!r}")
        if self.env not in ENVIRONMENTS:
            raise SimError(f"env={self.env!r} is not an environment; expected one of {sorted(ENVIRONMENTS)}")
        if self.video and (int(self.width) < 16 or int(self.height) < 16 or int(self.width) % 8
                           or int(self.height) % 8 or not self.fps > 0):
            raise SimError(f"video needs width and height multiples of 8 px (>= 16) and fps > 0, got "
                           f"{self.width}x{self.height} at {self.fps} fps")
        for name in ("min_tolerance_m", "collision_margin_m"):
            if not getattr(self, name) >= 0:
                raise SimError(f"{name} must be >= 0 (m), got {getattr(self, name)}")
        if isinstance(self.max_base_moves, bool) or not isinstance(self.max_base_moves, (int, np.integer)) \
                or self.max_base_moves < 0:
            raise SimError(f"max_base_moves must be an integer >= 0, got {self.max_base_moves!r}")
        if int(self.max_attempts_per_cut) < 1:
            raise SimError(f"max_attempts_per_cut must be >= 1, got {self.max_attempts_per_cut}")

    def to_dict(self) -> dict:
        """Return the settings as a JSON-ready dict."""
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


def _world_for(robot: Robot, scene: Scene, skeletons: list[PlantSkeleton], margin: float,
               push_for: int | None = None) -> CollisionWorld:
    """Return the planner's world: scenery and wood rigid, or (``push_for``, a branch id) thin wood pushable.

    With ``push_for`` the branches thinner than ``PUSH_DIAMETER_M`` may be pushed within the planned push limits,
    but for the cane that branch is on (:func:`push_keep_out`).
    """
    obstacles = scene_obstacles(scene)
    for i, sk in enumerate(skeletons):
        p = scene.plants[i]
        push = {}
        if push_for is not None:
            push = {"wood": scene.compliant[i].material if scene.compliant else bush_wood(sk),
                    "keep": push_keep_out(sk, push_for) if i == 0 else frozenset()}
        obstacles += plant_obstacles(sk, plant_pose(p.position, p.yaw), scene.T_world_base, i, **push)
    return CollisionWorld(robot, obstacles, margin=margin, push=PUSH_LIMITS if push_for is not None else None)


def _plan(robot: Robot, c: Cut, q: np.ndarray, rng: np.random.Generator, world: CollisionWorld, obstacle: str,
          options: PlanOptions, shoulder_world: np.ndarray, T_wp: np.ndarray, T_bw: np.ndarray):
    """Return the CutPlan of ``c`` (world frame) in ``world``, trying its approaches in turn, or Unreachable."""
    point_b = T_bw[:3, :3] @ c.point + T_bw[:3, 3]
    plan = Unreachable("no approach direction clears the branch tangent")
    preferred = [c.approach] if c.approach is not None else []
    for a in approach_directions(c.point, c.normal, shoulder_world, T_wp[:3, 3], preferred):
        target = CutTarget(point_b, T_bw[:3, :3] @ c.normal, T_bw[:3, :3] @ a, c.diameter_m, c.branch_id)
        found = plan_cut(robot, target, q, rng, world, obstacle, options, CUT_IK_OPTIONS, via=(HOME_Q,))
        if not isinstance(found, Unreachable) or plan.stage == "ik":
            plan = found  # keep the most advanced failure: a planning one beats an IK one
        if not isinstance(plan, Unreachable):
            break
    return plan


def _still_there(skeleton: PlantSkeleton, c: Cut, T_world_plant: np.ndarray, clearance: float) -> bool:
    """Return True when the cut's point (world) still lies on its branch, ``clearance`` (m) below its tip."""
    if c.branch_id not in skeleton.ids:
        return False
    b = skeleton.branch(c.branch_id)
    if b.parent == DETACHED:
        return False
    p = (np.linalg.inv(T_world_plant) @ np.append(c.point, 1.0))[:3]
    s, dist = b.project(p)
    return dist < 1e-6 and s < b.length - clearance


def _cut_now(skeleton: PlantSkeleton, c: Cut, T_world_plant: np.ndarray) -> Cut:
    """Return cut ``c`` (world frame) moved to where its branch is in ``skeleton`` now: same arc length, its tangent."""
    b = skeleton.branch(c.branch_id)
    p, _ = b.point_at(c.s_m)
    R, o = T_world_plant[:3, :3], T_world_plant[:3, 3]
    return replace(c, point=R @ p + o, normal=R @ b.tangent_at(c.s_m))


def _outer_first(skeleton: PlantSkeleton, candidates: list[Cut], order: np.ndarray) -> list[int]:
    """Return the seeded ``order`` of ``candidates`` with the branches furthest from the crown first (stable).

    A cut takes off everything above it, so cutting a branch before the branches growing on it would lose
    their clean cut points: the outermost go first, in the seeded order among equals.
    """
    parent = {b.id: b.parent for b in skeleton.branches}

    def depth(bid: int) -> int:
        n, seen = 0, set()
        while bid in parent and bid not in seen:
            seen.add(bid)
            bid = parent[bid]
            n += 1
        return n

    return sorted((int(k) for k in order), key=lambda k: -depth(candidates[k].branch_id))


def _plan_here(robot: Robot, scene: Scene, cutter: PlantCutter, c: Cut, q: np.ndarray, rng, obstacle: str,
               options: PlanOptions, config: CutRunConfig, T_wp: np.ndarray, world: CollisionWorld | None = None):
    """Return (plan or Unreachable, the world it holds in, its expected push or None) of cut ``c`` (world frame)
    from the mower where it stands: among rigid wood (``world`` when the caller has it built), or with compliant
    wood pushing thin wood aside only where no plan avoids it (:func:`rosebot.control.planner.plan_pushing_least`,
    whose rigid world is its own)."""
    T_bw = np.linalg.inv(scene.T_world_base)
    shoulder = (scene.T_world_base @ robot.fk(HOME_Q, "shoulder_link"))[:3, 3]  # on the pan axis

    def plan_in(w: CollisionWorld):
        return _plan(robot, c, q, rng, w, obstacle, options, shoulder, T_wp, T_bw)

    if not scene.compliant:
        world = world if world is not None else _world_for(robot, scene, cutter.skeletons, config.collision_margin_m)
        return plan_in(world), world, None
    push_world = _world_for(robot, scene, cutter.skeletons, config.collision_margin_m, c.branch_id)
    return plan_pushing_least(plan_in, push_world, PUSH_SAMPLE_S)


def _plan_elsewhere(scene: Scene, robot: Robot, cutter: PlantCutter, c: Cut, q: np.ndarray, rng, obstacle: str,
                    options: PlanOptions, config: CutRunConfig, T_wp: np.ndarray, hooks: list,
                    plant_xy: np.ndarray):
    """Return ((plan, world, planned push) or None, the arm's joint angles, the base move made or None) for cut
    ``c`` (world frame) from another stand-off, the nearest first.

    The arm folds home (a collision-free move; else nothing moves). Each stand-off where the folded arm is clear
    of the plant is judged by planning the cut there (pushing thin compliant wood only where it must), the arm
    folded and no time passing, as the robot would judge it from its plant model before driving; the mower parks
    at the first where the cut plans, and stays where it was when none does.
    """
    world = _world_for(robot, scene, cutter.skeletons, config.collision_margin_m)
    if np.max(np.abs(q - HOME_Q)) > 1e-6:
        transit = plan_transit(robot, q, HOME_Q, world, via=(), options=options, name="fold_home")
        if isinstance(transit, Unreachable):
            return None, q, None
        report = execute_plan(scene, Plan(tuple(transit)), robot, hooks)
        if report.instability is not None:
            raise SimError(f"physics went unstable folding the arm: {report.instability}")
        q = report.q_final
    here = _standoff_now(scene, plant_xy)
    before = scene.base_pose
    for standoff in alternative_standoffs(here, tuple(plant_xy), tuple(c.point[:2])):
        scene.move_base(standoff.x, standoff.y, standoff.yaw)
        world = _world_for(robot, scene, cutter.skeletons, config.collision_margin_m)
        if world.check(HOME_Q, first_only=True):  # the folded arm would touch the plant there: do not park
            continue
        found = _plan_here(robot, scene, cutter, c, q, rng, obstacle, options, config, T_wp, world)
        if not isinstance(found[0], Unreachable):
            move = {"from": here.to_dict(), "to": standoff.to_dict(),
                    "why": f"branch {c.branch_id} could not be cut from where the mower stood",
                    "sim_time_s": float(scene.data.time)}
            return found, q, move
    scene.move_base(*before)
    return None, q, None


def _standoff_now(scene: Scene, plant_xy: np.ndarray) -> Standoff:
    """Return the mower's stand-off now: its distance (m) and bearing (rad) from the bush, its base pose (world)."""
    x, y, yaw = scene.base_pose
    v = np.array([x, y]) - plant_xy
    return Standoff(float(np.linalg.norm(v)), float(np.arctan2(-v[1], -v[0])), x, y, yaw)


def run_cuts(config: CutRunConfig, out: Path | None = None, log=print, observers=()) -> EpisodeReport:
    """Return the EpisodeReport of a ground-truth cutting run (see the module docstring); write it under ``out``.

    ``observers`` (:class:`rosebot.sim.episodes.observers.EpisodeObserver`, e.g. the 3D replay) are told the
    ground truth before and after each cut, each executed cut and its outcome; a callable one is also a step hook.
    """
    from rosebot.sim.episodes.video import VideoRecorder
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_mesh import plant_geometry
    from rosebot.sim.world.scene import build_scene

    t_start = time.perf_counter()
    seeds = run_seeds(config.seed)
    skeleton = generate_plant(seeds.rng("plant"))
    geometry = plant_geometry(skeleton)
    compliant = config.wood == "compliant"
    scene = build_scene([geometry], env=config.env, seed=seeds.rng("scene"), wood=config.wood,
                        skeletons=[skeleton] if compliant else None, air=config.wind_mps > 0)
    wind = Wind(config.wind_mps, seeds.rng("wind")) if config.wind_mps > 0 else None
    robot = Robot()
    cutter = PlantCutter(scene, [skeleton])
    meter = PlantContactMeter(scene) if compliant else None
    T_wp = plant_pose(geometry.position, geometry.yaw)
    tool = Tool(robot.cutter.jaw_opening_m, config.min_tolerance_m)
    rule = run_rule("clean_cut_points", skeleton, tool, **config.rule_params)
    candidates = [c.transformed(T_wp, "world") for c in rule.cuts]
    order = _outer_first(skeleton, candidates, seeds.rng("cut_order").permutation(len(candidates)))
    rng = seeds.rng("planning")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    recorder = None
    if config.video and out is not None:
        recorder = VideoRecorder(out / "cut.mp4", scene, config.width, config.height, config.fps)
    hooks = ([wind] if wind else []) + [cutter] + ([meter] if meter else []) + ([recorder] if recorder else []) + [
        o for o in observers if callable(o)]

    def notify(event: str, *args, **kwargs) -> None:
        for o in observers:
            getattr(o, event)(*args, **kwargs)

    options = PlanOptions(cut_margin_m=TRUTH_CUT_MARGIN_M)
    end_clearance = float(config.rule_params.get("end_clearance_m", 0.03))
    q = HOME_Q.copy()
    sim_s = 0.0
    outcomes: list[CutOutcome] = []
    details: list[dict] = []
    problems: list[str] = []
    ik_failures = plan_failures = attempts = 0
    used_branches: set[int] = set()
    base_moves: list[dict] = []
    plant_xy = np.asarray(geometry.position[:2], dtype=float)
    log(f"rosebot cut: seed {config.seed}, {len(skeleton.branches)} branches, {len(candidates)} clean cut points "
        f"({len(rule.notes)} branches without one)")
    try:
        notify("model", None, float(scene.data.time), cutter.skeletons[0], T_wp, 0)
        for k in order:
            if len(outcomes) >= config.cuts or attempts >= config.max_attempts_per_cut * config.cuts:
                break
            c = candidates[k]
            if c.branch_id in used_branches or not _still_there(cutter.rest_skeletons[0], c, T_wp, end_clearance):
                continue
            if compliant:  # where the wood is now (the rule's points are those of the bush at rest)
                c = _cut_now(cutter.skeletons[0], c, T_wp)
            attempts += 1
            obstacle = branch_geom_name(0, c.branch_id)
            plan, world, planned_push = _plan_here(robot, scene, cutter, c, q, rng, obstacle, options, config, T_wp)
            if isinstance(plan, Unreachable) and len(base_moves) < config.max_base_moves:
                found, q, move = _plan_elsewhere(scene, robot, cutter, c, q, rng, obstacle, options, config, T_wp,
                                                 hooks, plant_xy)
                if move is not None:
                    base_moves.append(move)
                    log(f"  base moved to {move['to']['distance_m']:.2f} m, bearing "
                        f"{np.rad2deg(move['to']['bearing_rad']):+.0f} deg ({move['why']})")
                    plan, world, planned_push = found
            if isinstance(plan, Unreachable):
                if plan.stage == "ik":
                    ik_failures += 1
                else:
                    plan_failures += 1
                details.append({"branch_id": c.branch_id, "s_m": c.s_m, "planned": False, "stage": plan.stage,
                                "reason": plan.reason})
                continue
            notify("phase", "approach", float(scene.data.time), len(outcomes) + 1, c,
                   note=f"clean cut point on branch {c.branch_id}")
            notify("executing", plan.plan, float(scene.data.time), False)
            if meter is not None:
                meter.reset()
            outcome, detail = _execute_cut(scene, robot, cutter, plan, c, T_wp, world, obstacle, hooks)
            detail["wood"] = config.wood
            detail["planned_push"] = planned_push
            detail["plant_contact"] = ({**meter.summary(c.branch_id), "planned_push": planned_push}
                                       if meter is not None else None)
            outcome = replace(outcome, plant_contact=detail["plant_contact"])
            report_sim_s = detail.pop("_sim_s")
            sim_s += report_sim_s
            q = detail.pop("_q_final")
            used_branches.add(c.branch_id)
            outcomes.append(outcome)
            details.append(detail)
            notify("outcome", len(outcomes), outcome, float(scene.data.time))
            notify("model", None, float(scene.data.time), cutter.skeletons[0], T_wp, len(outcomes))
            for wb in detail["wood_breaks"]:
                problems.append(f"cut {len(outcomes)} (branch {c.branch_id}): wood bent past breaking at "
                                f"{wb['cable']} node {wb['node']} (strain {wb['strain']:.4f} > {wb['limit']:.4f}); "
                                "the model's wood does not break, it bent on")
            if outcome.failure_kind == "physics":
                problems.append(f"cut {len(outcomes)} (branch {c.branch_id}): {outcome.failure}")
                log(f"  cut {len(outcomes)}: branch {c.branch_id} FAILED: {outcome.failure}")
                break  # MuJoCo reset its state: nothing after this step is trusted
            measured = (f"lateral {outcome.lateral_error_m * 1e3:.3f} mm along {outcome.along_error_m * 1e3:.3f} mm"
                        if outcome.lateral_error_m is not None else outcome.failure)
            pc = detail["plant_contact"]
            wood = (f" force {pc['max_contact_force_n']:.2f} N deflection {pc['max_deflection_m'] * 1e3:.2f} mm "
                    f"(target {pc['target_deflection_m'] * 1e3:.2f} mm) touched {pc['branches_touched']}"
                    if pc is not None else "")
            log(f"  cut {len(outcomes)}: branch {c.branch_id} {measured} {'ok' if outcome.within_tolerance else 'OUT'} "
                f"severed={outcome.severed_branch_id} track max {outcome.tracking_max_error_m * 1e3:.3f} mm{wood}")
    finally:
        if recorder:
            recorder.close()
        notify("phase", "done", float(scene.data.time))
        for o in observers:
            o.close()
    n = sum(o.attempted for o in outcomes)
    if n < config.cuts and not problems:
        problems.append(f"only {n} of {config.cuts} cuts could be planned ({ik_failures} IK and {plan_failures} "
                        f"planning failures in {attempts} tries of {len(candidates)} clean cut points)")
    summary = EpisodeSummary.of(outcomes, ik_failures, time.perf_counter() - t_start, sim_s)
    summary = EpisodeSummary(**{**summary.__dict__, "cuts_planned": int(config.cuts),
                                "unplanned_cuts": int(config.cuts) - n})
    report = EpisodeReport(kind="ground_truth_cuts", seed=config.seed, env=config.env, summary=summary,
                           cuts=tuple(outcomes), settings=config.to_dict(), problems=tuple(problems),
                           rule_notes=rule.notes)
    if out is not None:
        (out / "report.json").write_text(json.dumps(report.to_dict(), indent=2))
        (out / "cut_log.json").write_text(json.dumps({
            "seed": config.seed, "frame": "world (m)", "candidates": len(candidates),
            "plan_failures": plan_failures, "rule": rule.rule,
            "cuts": details, "ground_truth_cuts": cutter.skeletons[0].params.get("cuts", []),
            "frozen_pieces": list(cutter.frozen), "video_frames": recorder.frames if recorder else 0,
            "wind": wind.to_dict() if wind else None, "base_moves": base_moves}, indent=2))
    for p in problems:
        log(f"rosebot cut: {p}")
    return report


def _execute_cut(scene: Scene, robot: Robot, cutter: PlantCutter, plan, c: Cut, T_wp: np.ndarray,
                 world: CollisionWorld, obstacle: str, hooks: list) -> tuple[CutOutcome, dict]:
    """Return (outcome, log details) of executing one planned cut in the scene."""
    compliant = bool(scene.compliant)
    branch_before = cutter.skeletons[0].branch(c.branch_id)
    n_events = len(cutter.events)
    report = execute_plan(scene, plan.plan, robot, hooks)
    events = cutter.events[n_events:]
    closing = events[0] if events else None
    # Wood the plan may push is measured by the contact meter, not counted as a collision of the planned geometry.
    pushable = set(world.pushable)
    contact = CollisionWorld(robot, [o for o in world.obstacles if o.name not in pushable], margin=0.0,
                             allowed=[(g, obstacle) for g in CUTTER_JAW_GEOMS])
    hits = contact.check_path(report.q_log[::5]) if len(report.q_log) else []
    common = dict(cut=c, attempted=True, tracking_max_error_m=report.max_position_error_m,
                  collisions=tuple(str(h) for _, h in hits))
    if report.instability is not None:
        outcome = CutOutcome(**common, failure_kind="physics", failure=report.instability)
    elif closing is None:
        outcome = CutOutcome(**common, failure_kind="no_closing", failure="the jaws never reached their closed angle")
    else:
        target_plant = (np.linalg.inv(T_wp) @ np.append(c.point, 1.0))[:3]
        centre_plant = (np.linalg.inv(T_wp) @ np.append(closing.jaw_centre, 1.0))[:3]
        points, radii = branch_before.points, branch_before.radii
        if compliant and closing.branch_id == c.branch_id and closing.branch_points is not None:
            # judged on the branch where it was when the jaws closed, the target at its arc length there
            points, radii = closing.branch_points, closing.branch_radii
            target_plant = replace(branch_before, points=points, radii=radii).point_at(c.s_m)[0]
        elif compliant:  # the jaws closed on another branch (or none): the target branch where it is now
            now = cutter.skeletons[0]
            if c.branch_id in now.ids:
                b = now.branch(c.branch_id)
                points, radii, target_plant = b.points, b.radii, b.point_at(c.s_m)[0]
        err = cut_error(centre_plant, points, radii, target_plant, robot.cutter.jaw_opening_m)
        severed = closing.severed_branch_id
        outcome = CutOutcome(**common, lateral_error_m=err.lateral_m, along_error_m=err.along_m,
                             within_tolerance=bool(err.within_tolerance and severed == c.branch_id),
                             severed_branch_id=severed, jaw_centre_m=closing.jaw_centre,
                             sim_time_s=closing.time_s)
    detail = {
        "branch_id": c.branch_id, "s_m": c.s_m, "planned": True, "diameter_m": c.diameter_m,
        "ik": {"q": plan.q_cut.tolist(), "roll_rad": plan.ik.roll_rad, "tangent_sign": plan.ik.tangent_sign,
               "position_error_m": plan.ik.position_error_m, "rotation_error_rad": plan.ik.rotation_error_rad},
        "rejected_candidates": list(plan.rejected),
        "events": [{"time_s": e.time_s, "outcome": e.outcome, "branch_id": e.branch_id, "lateral_m": e.lateral_m,
                    "detached_ids": list(e.detached_ids)} for e in events],
        "tracking": [s.to_dict() for s in report.segments],
        "instability": report.instability,
        "wood_breaks": [b.to_dict() for b in report.wood_breaks],
        "collisions": [str(h) for _, h in hits],
        "_sim_s": report.sim_s, "_q_final": report.q_final,
    }
    return outcome, detail
