"""The closed-loop pruning episode: look, reconstruct, choose, cut, look again (``rosebot episode``).

1. **A new bush.** The run's seed grows the bush, picks its garden (the four environments in turn, seed mod
   4, unless ``env`` is given) and parks the mower at a seeded stand-off (:mod:`.standoff`).
2. **Survey.** The arm takes the wrist camera to ``survey_views`` viewpoints around the bush (view IK on the
   left camera's own frame, collision-checked moves), renders the stereo pair, runs the vision pipeline
   (Algorithm 2 with the shipped FCSN) and moves each view's reconstruction into the world frame with the
   camera pose from forward kinematics of the measured joint angles; the views are fused into one plant
   model (:func:`rosebot.vision.multiview.fuse_reconstructions`). With ``oracle_vision`` the ground-truth
   skeleton is the plant model and no image is taken: control and rules are then judged alone.
3. **Choose.** The rule set (a TOML file; the shipped default otherwise) runs on the plant model and
   returns ordered cuts. The same rules on the ground truth give the decisions they are judged against.
4. **Cut, one at a time.** The cut is planned (cut-pose IK over several approach directions, a
   collision-free Ruckig sequence avoiding the plant model); when no plan is found from where the base stands,
   the base moves to another stand-off (at most ``max_base_moves`` times) and plans again. With vision the
   arm first stops at the plan's view pose, 0.27 m from the cut point, and takes the close look
   (:mod:`.close_look`): it finds the branch within the survey's own uncertainty of the chosen point (looking
   again from beside when a leaf hides it), turns the stereo baseline across the branch, sweeps the camera a
   few centimetres round it and looks last from the cutting range, and fits the branch axis to all those views
   (the loop the 1.4 cm jaws need). A cut whose branch is not found is lost from view; one found less surely
   than its tolerance is given up. Then, straight in from the last view, the approach, the cut and the
   retreat, tracked at 500 Hz and watched for physics instability; the jaws sever what they catch.
5. **Look again.** The piece above the cut is removed from the plant model, the view from the retreat is
   fused in, and the rules run again on what remains. The episode ends when the rules want no more cuts,
   ``max_cuts`` cuts were tried or ``max_sim_s`` of simulated time is spent.

**The sim-time budget** holds during execution too: a plan (survey move, close look, cut) that would end
past ``max_sim_s`` is not started. A survey stops at the views it has; a cut is reported as not attempted
(``failure_kind`` ``sim_budget``, saying how long its plan was and how much time was left) and the episode
ends, so ``summary.sim_s`` never exceeds the budget.

**An interrupted episode leaves no report.** Should the run stop before it finished (Ctrl-C, or any error),
``run_episode`` closes the video, the observers and the renderers but writes no ``report.json``,
``plant.png`` or ``episode_log.json``, and re-raises; a report left by an earlier run in the same folder is
removed when an episode starts there. A folder with a ``report.json`` is therefore a finished episode, and
``rosebot evaluate`` runs an interrupted seed again when it resumes.

Every outcome is judged against the ground truth with control's one definition of a cut's error; the
report (:class:`rosebot.sim.episodes.report.EpisodeReport`) is in the world frame, metres and seconds.
"""

from __future__ import annotations

import contextlib
import functools
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rosebot.control.accuracy import cut_error, cut_tolerance
from rosebot.control.approach import rank_approaches
from rosebot.control.collision import CUTTER_JAW_GEOMS, CollisionWorld, transform_obstacle
from rosebot.control.frames import LEFT_CAMERA_SITE
from rosebot.control.ik import CutTarget, IKOptions, Unreachable, cut_ik_solutions
from rosebot.control.planner import CutPlan, PlanOptions, cut_pose_world, plan_cut, plan_pushing_least, plan_transit
from rosebot.control.robot import Robot
from rosebot.control.segments import Plan
from rosebot.control.view_ik import solve_view_ik
from rosebot.pruning import Cut, Tool
from rosebot.sim.episodes.blocked import blocked_by
from rosebot.sim.episodes.cut_errors import error_split
from rosebot.sim.episodes.model_quality import PLANT_MODELS
from rosebot.sim.episodes.observers import EpisodeObserver, Narration
from rosebot.sim.episodes.plant_models import Aim, aim_at, model_obstacles, rule_agreement
from rosebot.sim.episodes.report import CutOutcome, EpisodeReport, EpisodeSummary
from rosebot.sim.episodes.standoff import Standoff, alternative_standoffs, seeded_standoff
from rosebot.sim.errors import SimError
from rosebot.sim.files import write_json
from rosebot.sim.robot.execution import ExecutionReport, execute_plan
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
from rosebot.sim.world.environments import ENVIRONMENTS
from rosebot.sim.world.plant_skeleton import plant_pose
from rosebot.sim.world.scene import HOME_Q, WOOD_MODES, Scene, branch_geom_name
from rosebot.sim.world.wind import Wind, check_wind

__all__ = ["EPISODE_ENVIRONMENTS", "PLANT_MODELS", "Episode", "EpisodeConfig", "episode_scene", "run_episode",
           "summary_table"]

#: The gardens episodes cycle through (seed mod 4) when no environment is named.
EPISODE_ENVIRONMENTS = ("garden", "brick_wall", "fence", "rose_bed")
#: Survey viewpoints: the eye ``SURVEY_EYE_REACH_M`` out from the arm's base towards the bush, turned by these
#: angles (rad), at ``SURVEY_EYE_HEIGHT_M``, looking at the bush's axis at ``SURVEY_TARGET_HEIGHT_M`` (m). The
#: survey takes the first ``survey_views`` of them that the arm reaches without collision, in this order.
#: At f = 600 px (62 x 44 deg) the eye stands higher and nearer the base than it did at f = 300 px (0.32 m out,
#: 0.75 m up, looking at 0.30 m): over seeds 0-7 the centreline share in view of the 3 views (the episode log's
#: ``survey_coverage``, frustum only) went from 87 % (min 61 %) to 93 % (min 74 %); 5 views gave 92-95 %.
SURVEY_BEARINGS_RAD = (0.0, np.deg2rad(35.0), -np.deg2rad(35.0), np.deg2rad(55.0), -np.deg2rad(55.0))
SURVEY_EYE_REACH_M = 0.28
SURVEY_EYE_HEIGHT_M = 0.85
SURVEY_TARGET_HEIGHT_M = 0.32
#: The space of the bush being pruned (a vertical cylinder about its position): radius and top (m).
BUSH_RADIUS_M = 0.45
BUSH_TOP_M = 1.3
#: The close look searches for the branch within three standard deviations of the survey's stereo depth at the
#: distance it saw it from (:meth:`_Episode.survey_radius`), with a disparity error of this many pixels, within
#: these bounds (m).
SURVEY_DISPARITY_SIGMA_PX = 0.5
CLOSE_LOOK_MIN_RADIUS_M = 0.01
CLOSE_LOOK_MAX_RADIUS_M = 0.04
#: The pre-cut view moves the cut point more than this (m): the cut is planned again from there (once).
PRECUT_CORRECTION_M = 0.001
#: Approach directions tried per cut (the clearest first), at least this far apart (rad); IK seeds per direction.
MAX_APPROACHES = 6
APPROACH_SEPARATION_RAD = np.deg2rad(20.0)
IK_OPTIONS = IKOptions(n_seeds=12)
#: The quicker reach test of cut variants and other stand-offs: this many approaches, these IK seeds.
REACH_APPROACHES = 3
REACH_IK_OPTIONS = IKOptions(n_seeds=6)
#: A cut out of reach is tried again moved along its branch within its window, this far at a time (m), at most
#: this many moves, nearest first: 5 mm out of a narrow crotch may be where the open jaws clear the parent.
VARIANT_STEP_M = 0.005
MAX_VARIANTS = 8
#: The planner avoids the plant model's branches at least this long (m); shorter fused fragments are mostly
#: vision's false positives, and a path through one that is real shows up as a collision in the report.
MIN_OBSTACLE_LENGTH_M = 0.05
#: The format of ``episode_log.json`` (its schema is in the README).
EPISODE_LOG_FORMAT = "rosebot.episode_log/2"
#: A new cut repeats one tried before when this near it (m): it is not tried again.
REPEAT_DISTANCE_M = 0.02


@dataclass(frozen=True)
class EpisodeConfig:
    """Settings of one episode: seed, rule-set file, garden, vision or oracle, budgets, video (px, fps)."""

    seed: int = 0
    rules: str | None = None
    env: str | None = None
    #: The bush's season: a ``plant_generator.SEASONS`` name or a foliage fraction in [0, 1]; None: the generator
    #: draws one from the seed (the report's ``season`` says which).
    season: str | float | None = None
    oracle_vision: bool = False
    max_cuts: int = 8
    max_sim_s: float = 400.0
    survey_views: int = 3
    max_base_moves: int = 3
    video: bool = True
    #: Size (px) of each of the video's two views (outside and wrist; the frame adds a banner and a strip).
    video_width: int = 720
    video_height: int = 480
    fps: float = 10.0
    min_tolerance_m: float = 0.0015
    collision_margin_m: float = 0.005
    #: The segmenter's arithmetic (:data:`rosebot.vision.segmentation.PRECISIONS`). ``fp32`` (the default) gives
    #: the same episode on every CPU; ``auto`` runs bf16 where the CPU has it natively (AVX512-BF16 or AMX:
    #: faster there, with slightly different masks, so the same seed can give another episode).
    precision: str = "fp32"
    #: How the survey's views become the plant model (:data:`PLANT_MODELS`); ``per-view`` is the default.
    plant_model: str = "per-view"
    #: How the bush's wood is simulated (``WOOD_MODES``): rigid static meshes, or compliant elastic chains the
    #: arm may push aside where thin (:mod:`rosebot.sim.world.scene`, :mod:`rosebot.control.compliance`).
    wood: str = "rigid"
    #: Mean of a seeded gusting wind (m/s, :mod:`rosebot.sim.world.wind`); compliant wood only, 0: still air.
    wind_mps: float = 0.0
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        from rosebot.vision.segmentation import PRECISIONS

        run_seeds(self.seed)
        if self.wood not in WOOD_MODES:
            raise SimError(f"wood={self.wood!r} is not a wood mode; expected one of {WOOD_MODES}")
        object.__setattr__(self, "wind_mps", check_wind(self.wind_mps, "wind_mps"))
        if self.wind_mps > 0 and self.wood != "compliant":
            raise SimError("wind_mps > 0 needs wood='compliant': rigid wood does not move in a wind")
        if self.plant_model not in PLANT_MODELS:
            raise SimError(f"plant_model={self.plant_model!r} is not a plant model; expected one of {PLANT_MODELS}")
        if self.precision not in PRECISIONS:
            raise SimError(f"precision={self.precision!r} is not a segmenter precision; expected one of {PRECISIONS}")
        if self.env is not None and self.env not in ENVIRONMENTS:
            raise SimError(f"env={self.env!r} is not an environment; expected one of {sorted(ENVIRONMENTS)}")
        if self.season is not None:
            from rosebot.sim.world.plant_generator import season_foliage

            season_foliage(self.season)  # one line naming the season, before anything is built
            if not isinstance(self.season, str):
                object.__setattr__(self, "season", float(self.season))  # a fraction, as JSON keeps it
        for name in ("max_cuts", "survey_views"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SimError(f"{name} must be an integer >= 1, got {v!r}")
        if not 1 <= self.survey_views <= len(SURVEY_BEARINGS_RAD):
            raise SimError(f"survey_views must be 1..{len(SURVEY_BEARINGS_RAD)}, got {self.survey_views}")
        if isinstance(self.max_base_moves, bool) or not isinstance(self.max_base_moves, (int, np.integer)) \
                or self.max_base_moves < 0:
            raise SimError(f"max_base_moves must be an integer >= 0, got {self.max_base_moves!r}")
        if not (np.isfinite(self.max_sim_s) and self.max_sim_s > 0):
            raise SimError(f"max_sim_s must be > 0 (s), got {self.max_sim_s!r}")
        if self.video and (self.video_width < 16 or self.video_height < 16 or self.video_width % 8
                           or self.video_height % 8 or not self.fps > 0):
            raise SimError(f"video needs width and height multiples of 8 px (>= 16) and fps > 0, got "
                           f"{self.video_width}x{self.video_height} at {self.fps} fps")
        if self.rules is not None and not Path(self.rules).is_file():
            raise SimError(f"rules={self.rules!r} is not a file; give a rule-set TOML file (see assets/rules/)")

    @property
    def environment(self) -> str:
        """Return the garden of this episode: ``env``, or the seed's turn among EPISODE_ENVIRONMENTS."""
        return self.env or EPISODE_ENVIRONMENTS[int(self.seed) % len(EPISODE_ENVIRONMENTS)]

    def to_dict(self) -> dict:
        """Return the settings as a JSON-ready dict."""
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


def episode_scene(config: EpisodeConfig):
    """Return (skeleton, geometry, standoff, scene) at the start of ``config``'s episode.

    The bush grown from the seed in ``config.season`` (plant frame), its placed geometry, the mower's seeded
    stand-off and the compiled Scene (world frame, m): the garden, the bush and the arm at home pose on the mower.
    """
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_mesh import plant_geometry
    from rosebot.sim.world.scene import build_scene

    seeds = run_seeds(config.seed)
    skeleton = generate_plant(seeds.rng("plant"), season=config.season)
    geometry = plant_geometry(skeleton)
    standoff = seeded_standoff(seeds.rng("standoff"), (float(geometry.position[0]), float(geometry.position[1])))
    compliant = config.wood == "compliant"
    scene: Scene = build_scene([geometry], env=config.environment, seed=seeds.rng("scene"),
                               base_pose=(standoff.x, standoff.y, standoff.yaw), wood=config.wood,
                               skeletons=[skeleton] if compliant else None, air=config.wind_mps > 0)
    return skeleton, geometry, standoff, scene


class _Episode:
    """The state of one running episode (robot, scene, plant model); see the module docstring."""

    def __init__(self, config: EpisodeConfig, out: Path | None, log, observers=()) -> None:
        from rosebot.pruning import default_rule_set, load_rule_set
        from rosebot.sim.episodes.trajectory import TrajectoryRecorder

        self.config, self.out, self.log = config, out, log
        self.t_start = time.perf_counter()
        self.seeds = run_seeds(config.seed)
        self.rule_set = load_rule_set(config.rules) if config.rules else default_rule_set()
        skeleton, self.geometry, self.standoff, self.scene = episode_scene(config)
        self.T_wp = plant_pose(self.geometry.position, self.geometry.yaw)
        self.plant_xy = (float(self.geometry.position[0]), float(self.geometry.position[1]))
        #: The arm's joint angles, jaw and base pose over sim time, for ``trajectory.npz`` (``rosebot view``).
        self.trajectory = TrajectoryRecorder(self.scene, config.seed, config.environment)
        self.robot = Robot()
        self.cutter = PlantCutter(self.scene, [skeleton])
        #: With compliant wood, the meter of what each cut does to the plant (force, deflection, touched).
        self.meter = PlantContactMeter(self.scene) if self.scene.compliant else None
        #: The wind, a step hook (None in still air).
        self.wind = Wind(config.wind_mps, self.seeds.rng("wind")) if config.wind_mps > 0 else None
        #: The push the last plan expected (``rosebot.control.planner.expected_push``), None when it pushes nothing.
        self.planned_push: dict | None = None
        self.initial_skeleton = skeleton
        self.tool = Tool(self.robot.cutter.jaw_opening_m, config.min_tolerance_m)
        self.rng = self.seeds.rng("planning")
        self.q = HOME_Q.copy()
        self.recorder = None
        #: Who records the episode as it happens (:mod:`rosebot.sim.episodes.observers`); the video's narration first.
        self.narration = Narration()
        self.observers: list[EpisodeObserver] = [self.narration, *observers]
        if config.video and out is not None:
            from rosebot.sim.episodes.video import VideoRecorder

            title = (f"seed {config.seed} | {config.environment} | "
                     f"{'oracle vision' if config.oracle_vision else 'vision'} | rules {self.rule_set.name}")
            # The explained video (an observer too: the outcomes and each round's plant model are stills).
            self.recorder = VideoRecorder(out / "episode.mp4", self.scene, config.video_width, config.video_height,
                                          config.fps, shadows=False, narration=self.narration, cutter=self.cutter,
                                          title=title)
            self.observers.append(self.recorder)
        self._wrist = None
        self._wrist_version = -1
        self._wrist_size: tuple = (None, None)
        self._segmenter = None
        self.model = None  # the fused reconstruction (world frame); None with the oracle
        #: Plan on the ground truth although vision localises (``rosebot localise``: no survey, so no plant model).
        self.plan_on_truth = False
        #: The close look's settings (:mod:`rosebot.sim.episodes.close_look`) and every look taken.
        from rosebot.sim.episodes.close_look import CloseLookConfig

        self.close_look_config = CloseLookConfig(oracle_mask=bool(config.extra.get("oracle_mask", False)))
        self.close_looks: list = []
        self.views: list[dict] = []
        self.base_moves: list[dict] = []
        self.events: list[str] = []
        self.ik_failures = 0
        #: Why a plan was not started for lack of sim time (``max_sim_s``); None while the budget lasts.
        self.over_budget: str | None = None
        #: The report's number (1-based) of the cut being tried now (0 before the first).
        self.cut_index = 0
        #: Share of the ground-truth centreline inside the image of at least one survey view (None: no survey).
        self.survey_coverage: float | None = None

    # -- the robot's moves ------------------------------------------------------------------------------

    @property
    def hooks(self) -> list:
        """Return the step hooks of every execution: severing, the video, the trajectory for replay, and every
        observer that is also a step hook (a callable one: the 3D replay's arm, :mod:`.replay`)."""
        return ([self.wind] if self.wind else []) + [self.cutter] + ([self.meter] if self.meter else []) + (
            [self.recorder] if self.recorder else []) + [self.trajectory] + [
            o for o in self.observers if callable(o) and o is not self.recorder]

    def notify(self, event: str, *args, **kwargs) -> None:
        """Return None; pass ``event`` (an EpisodeObserver method's name) with its arguments to every observer."""
        for o in self.observers:
            getattr(o, event)(*args, **kwargs)

    @property
    def sim_time(self) -> float:
        """Return the scene's simulated time now (s)."""
        return float(self.scene.data.time)

    def execute(self, plan: Plan, looking: bool = False) -> ExecutionReport:
        """Return the ExecutionReport of tracking ``plan`` from the current joint angles; the arm stays there.

        Raises _OverBudget (nothing moves) when the plan would end past ``max_sim_s``.
        """
        dt = float(self.scene.model.opt.timestep)
        needed = float(np.ceil(plan.duration / dt - 1e-9)) * dt  # the steps execute_plan takes
        left = self.config.max_sim_s - self.sim_time
        if needed > left:
            self.over_budget = (f"its {needed:.1f} s plan would end past the sim-time budget: {max(left, 0.0):.1f} s "
                                f"of max_sim_s={self.config.max_sim_s:g} s left")
            raise _OverBudget(self.over_budget)
        self.notify("executing", plan, self.sim_time, looking)
        report = execute_plan(self.scene, plan, self.robot, self.hooks)
        self.q = report.q_final
        return report

    @property
    def options(self) -> PlanOptions:
        """Return the plan settings now: a plan on the ground truth keeps ``TRUTH_CUT_MARGIN_M`` of clearance at
        the cut (its capsules are exact but for their chords), one on the plant model the world's margin."""
        on_truth = self.config.oracle_vision or self.plan_on_truth
        return PlanOptions(cut_margin_m=TRUTH_CUT_MARGIN_M if on_truth else None)

    def world(self, margin: float | None = None, with_truth: bool = False,
              push_for: int | None = None) -> CollisionWorld:
        """Return the planner's world: the scenery and the plant model's branches (the truth with the oracle).

        With ``push_for`` (the id, in the model planned on, of the branch being cut) and compliant wood, thin
        wood not on that branch's cane (``push_keep_out``) may be pushed within
        ``PUSH_LIMITS``; otherwise all wood is rigid.
        """
        obstacles = scene_obstacles(self.scene)
        T_wb = self.scene.T_world_base
        push = push_for if self.scene.compliant else None
        if self.config.oracle_vision or with_truth or self.plan_on_truth:
            wood = {} if push is None else {"wood": self.scene.compliant[0].material,
                                            "keep": push_keep_out(self.cutter.skeletons[0], push)}
            obstacles += plant_obstacles(self.cutter.skeletons[0], self.T_wp, T_wb, 0, **wood)
        elif self.model is not None:  # what vision saw, but not its shortest fragments: those are mostly noise
            obstacles += model_obstacles(self.model, np.eye(4), T_wb, min_length_m=MIN_OBSTACLE_LENGTH_M,
                                         push_for=push)
        return CollisionWorld(self.robot, obstacles,
                              margin=self.config.collision_margin_m if margin is None else margin,
                              push=PUSH_LIMITS if push is not None else None)

    def to_base(self, p: np.ndarray) -> np.ndarray:
        """Return world point ``p`` in the robot base frame (m)."""
        T = np.linalg.inv(self.scene.T_world_base)
        return T[:3, :3] @ np.asarray(p, dtype=float) + T[:3, 3]

    def move_to(self, q_goal: np.ndarray, name: str, looking: bool = False) -> ExecutionReport | Unreachable:
        """Return the execution of a collision-free move to ``q_goal`` (rad), or Unreachable (nothing moves);
        ``looking`` tells the observers it is a move of the close look."""
        transit = plan_transit(self.robot, self.q, q_goal, self.world(), via=(HOME_Q,), options=self.options,
                               name=name)
        if isinstance(transit, Unreachable):
            return transit
        return self.execute(Plan(tuple(transit)), looking=looking)

    def move_base(self, standoff: Standoff, why: str) -> bool:
        """Return True after folding the arm home and moving the base to ``standoff``; False if it cannot fold."""
        if np.max(np.abs(self.q - HOME_Q)) > 1e-6:
            back = self.move_to(HOME_Q, "fold_home")
            if isinstance(back, Unreachable):
                return False
            if not back.completed:
                raise _Unstable(back.instability)
        self.scene.move_base(standoff.x, standoff.y, standoff.yaw)
        self.base_moves.append({"from": self.standoff.to_dict(), "to": standoff.to_dict(), "why": why,
                                "sim_time_s": float(self.scene.data.time)})
        self.log(f"  base moved to {standoff.distance_m:.2f} m, bearing {np.rad2deg(standoff.bearing_rad):+.0f} deg "
                 f"({why})")
        self.standoff = standoff
        return True

    # -- looking ------------------------------------------------------------------------------------------

    def stereo(self, width: int | None = None, height: int | None = None):
        """Return the StereoFrame the wrist pair sees now (RGB only; ``width`` x ``height`` px, default 720x480)."""
        from rosebot.sim.render.renderer import Renderer

        size = (width, height)
        if self._wrist is None or self._wrist_version != self.scene.version or self._wrist_size != size:
            if self._wrist is not None:
                self._wrist.close()
            self._wrist = Renderer(self.scene, width=width, height=height)
            self._wrist_version, self._wrist_size = self.scene.version, size
        return self._wrist.stereo(depth=False, segmentation=False)

    def segmenter(self):
        """Return the episode's segmenter (the shipped weights at ``config.precision``), loaded on first use."""
        from rosebot.vision.segmentation import default_segmenter

        if self._segmenter is None:
            self._segmenter = default_segmenter(self.config.precision)
        return self._segmenter

    def look(self, purpose: str, in_view: np.ndarray | None = None, fusion_views: list | None = None):
        """Return the world-frame Reconstruction of the stereo pair the wrist camera sees now (vision mode).

        ``in_view`` (bool, one per centreline sample of the true plant) gains the samples this view has in its image;
        ``fusion_views`` gains this view's :class:`rosebot.vision.voxel_fusion.FusionView` (mask, stereo depth and
        the camera's world pose) for the volumetric plant model.
        """
        from rosebot.vision.multiview import crop_to_cylinder
        from rosebot.vision.pipeline import run_pipeline
        from rosebot.vision.segmentation import default_segmenter

        if self._segmenter is None:
            self._segmenter = default_segmenter(self.config.precision)
        frame = self.stereo()
        result = run_pipeline(frame.left, frame.right, frame.camera, model=self._segmenter)
        # The camera pose a real robot knows: forward kinematics of its measured joint angles.
        T_world_cam = self.scene.T_world_base @ self.robot.fk(self.q, LEFT_CAMERA_SITE)
        rec = result.reconstruction.transformed(T_world_cam, "world")
        # The robot knows which bush it prunes: what vision finds outside its space is background.
        rec = crop_to_cylinder(rec, self.plant_xy, BUSH_RADIUS_M, (0.0, BUSH_TOP_M))
        if fusion_views is not None:
            from rosebot.vision.voxel_fusion import view_from_pipeline

            fusion_views.append(view_from_pipeline(result, frame.left, frame.camera, T_world_cam))
        self.notify("view", purpose, self.sim_time, frame, result, T_world_cam, rec)
        seen = centreline_in_view(self.cutter.skeletons[0], self.T_wp, frame.T_world_cam, frame.camera)
        if in_view is not None:
            in_view |= seen
        self.views.append({"purpose": purpose, "sim_time_s": float(self.scene.data.time),
                           "T_world_cam": T_world_cam.tolist(), "branches": len(rec.branches),
                           "truth_in_view": float(seen.mean()) if seen.size else 0.0,
                           "points": rec.n_points, "timings_ms": result.timings_ms,
                           "fk_vs_render_m": float(np.linalg.norm(T_world_cam[:3, 3] - frame.T_world_cam[:3, 3]))})
        return rec

    def survey(self) -> None:
        """Return None; look at the bush from the survey viewpoints and fuse what is seen into the plant model.

        ``config.plant_model`` says how: each view's reconstruction fused (``per-view``), or every view's mask and
        depth fused in a voxel grid inside the bush's cylinder, then skeletonised in 3D (``volumetric``). Keeps
        what judging the plant model needs (:mod:`rosebot.sim.episodes.model_quality`): the model, the truth's
        centreline samples in view, the scene's geom poses now and the survey's wall time.
        """
        from rosebot.vision.multiview import fuse_reconstructions

        t_survey = time.perf_counter()
        fusion_views: list | None = [] if self.config.plant_model == "volumetric" else None
        seen = []
        in_view = np.zeros(sum(len(b.points) for b in self.cutter.skeletons[0].branches), bool)
        base = np.array([self.standoff.x, self.standoff.y])
        u = np.asarray(self.plant_xy) - base
        u /= np.linalg.norm(u)
        for k, a in enumerate(SURVEY_BEARINGS_RAD):  # the next bearings stand in for views it cannot take
            if len(seen) == self.config.survey_views:
                break
            d = np.array([np.cos(a) * u[0] - np.sin(a) * u[1], np.sin(a) * u[0] + np.cos(a) * u[1]])
            eye = np.array([*(base + SURVEY_EYE_REACH_M * d), SURVEY_EYE_HEIGHT_M])
            target = np.array([*self.plant_xy, SURVEY_TARGET_HEIGHT_M])
            sol = solve_view_ik(self.robot, self.to_base(eye), self.to_base(target), self.q, self.rng)
            if isinstance(sol, Unreachable):
                self.events.append(f"survey view {k} unreachable: {sol.reason}")
                continue
            self.notify("phase", "survey", self.sim_time, note=f"survey view {len(seen) + 1}")
            try:
                moved = self.move_to(sol.q, f"survey_{k}")
            except _OverBudget as e:
                self.events.append(f"survey view {k} not taken: {e}")
                break
            if isinstance(moved, Unreachable):
                self.events.append(f"survey view {k}: no collision-free move: {moved.reason}")
                continue
            if not moved.completed:
                raise _Unstable(moved.instability)
            seen.append(self.look(f"survey {k}", in_view, fusion_views))
        t_fuse = time.perf_counter()
        if fusion_views:
            from rosebot.vision.skeleton3d import volumetric_model
            from rosebot.vision.voxel_fusion import Cylinder

            self.model = volumetric_model(fusion_views, Cylinder(self.plant_xy, BUSH_RADIUS_M, 0.0, BUSH_TOP_M))
        else:
            self.model = fuse_reconstructions(seen, frame="world")
        #: What the plant model is judged on at the end (the survey's model against the initial ground truth).
        self.survey_model = self.model
        self.survey_in_view = in_view
        self.survey_geoms = (self.scene.model, self.scene.data.geom_xpos.copy(), self.scene.data.geom_xmat.copy())
        self.survey_wall_s = {"survey": time.perf_counter() - t_survey, "fusion": time.perf_counter() - t_fuse}
        self.survey_coverage = float(in_view.mean()) if in_view.size else 0.0
        self.log(f"  survey: {len(seen)} views ({100 * self.survey_coverage:.0f} % of the bush's centreline in view), "
                 f"{self.config.plant_model} plant model of {len(self.model.branches)} branches "
                 f"({self.survey_wall_s['survey']:.1f} s wall, {self.survey_wall_s['fusion']:.1f} s of it fusing)")

    # -- choosing -------------------------------------------------------------------------------------------

    def decide(self):
        """Return the rule set's result on the current plant model (cuts in the world frame)."""
        from rosebot.pruning import run_rule_set

        if self.config.oracle_vision:
            result = run_rule_set(self.rule_set, self.cutter.skeletons[0], self.tool)
            return result, [c.transformed(self.T_wp, "world") for c in result.cuts]
        result = run_rule_set(self.rule_set, self.model, self.tool)
        return result, list(result.cuts)

    # -- cutting --------------------------------------------------------------------------------------------

    def plan(self, cut: Cut, options: PlanOptions | None = None,
             approaches: list[np.ndarray] | None = None) -> CutPlan | Unreachable:
        """Return the CutPlan of ``cut`` (world) from the current joint angles, trying its approaches in turn.

        Approaches are ranked by how clear the tool's corridor along them is of the plant model's branches
        (:func:`rosebot.control.approach.rank_approaches`); the rule's preferred one is tried first among equals.
        ``approaches`` (robot base frame) are tried instead, when given. With compliant wood the plan pushes thin
        wood aside only where no plan avoids it (:func:`rosebot.control.planner.plan_pushing_least`: the search
        runs with the wood pushable first, and again with it rigid only when that plan pushes);
        ``planned_push`` says how much it expects.
        """
        self.planned_push = None
        if not self.scene.compliant:
            return self._plan_in(self.world(), cut, options, approaches)
        plan, _, self.planned_push = plan_pushing_least(lambda w: self._plan_in(w, cut, options, approaches),
                                                        self.world(push_for=cut.branch_id), PUSH_SAMPLE_S)
        return plan

    def _plan_in(self, world: CollisionWorld, cut: Cut, options: PlanOptions | None,
                 approaches: list[np.ndarray] | None) -> CutPlan | Unreachable:
        """Return the CutPlan of ``cut`` (world frame) among ``world``'s obstacles, or Unreachable (see ``plan``)."""
        T_bw = np.linalg.inv(self.scene.T_world_base)
        R = T_bw[:3, :3]
        allowed = self.allowed_geom(cut)
        point_b = R @ cut.point + T_bw[:3, 3]
        preferred = [R @ cut.approach] if cut.approach is not None else []
        shoulder_b = self.robot.fk(HOME_Q, "shoulder_link")[:3, 3]
        ranked = rank_approaches(point_b, R @ cut.normal, world.obstacles, shoulder_b, ignore=[allowed],
                                 preferred=preferred)
        directions: list[np.ndarray] = list(approaches or [])
        for d, _ in ([] if approaches else ranked):
            if all(np.dot(d, e) < np.cos(APPROACH_SEPARATION_RAD) for e in directions):
                directions.append(d)
            if len(directions) >= MAX_APPROACHES:
                break
        best: CutPlan | Unreachable = Unreachable("no approach direction clears the branch tangent")
        for a in directions:
            target = CutTarget(point_b, R @ cut.normal, a, min(cut.diameter_m, self.tool.jaw_opening_m),
                               cut.branch_id)
            found = plan_cut(self.robot, target, self.q, self.rng, world, allowed, options or self.options,
                             IK_OPTIONS, via=(HOME_Q,))
            if not isinstance(found, Unreachable) or (isinstance(best, Unreachable) and best.stage == "ik"):
                best = found
            if not isinstance(best, Unreachable):
                break
        return best

    def blocked(self, cut: Cut, failure: Unreachable) -> dict | None:
        """Return what the failed plan of ``cut`` ran into, by kind (see :mod:`rosebot.sim.episodes.blocked`)."""
        plant = self.cutter.skeletons[0] if self.config.oracle_vision or self.plan_on_truth else self.model
        robot = {o.name for o in self.robot.collision_model.geometryObjects} | self.mower_geoms
        return blocked_by(failure.collisions, plant, cut.branch_id, robot)

    def allowed_geom(self, cut: Cut) -> str:
        """Return the planner's obstacle name of the branch ``cut`` is on: the jaws may touch it."""
        if self.config.oracle_vision or self.plan_on_truth:
            return branch_geom_name(0, cut.branch_id)
        return f"model/branch{cut.branch_id}"

    def _base_pose(self, standoff: Standoff) -> np.ndarray:
        """Return the robot base frame's world pose (4x4, m) were the mower parked at ``standoff``."""
        def pose(x: float, y: float, yaw: float) -> np.ndarray:
            T = np.eye(4)
            T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
            T[:3, 3] = [x, y, 0.0]
            return T

        here = pose(*self.scene.base_pose)
        return pose(standoff.x, standoff.y, standoff.yaw) @ np.linalg.inv(here) @ self.scene.T_world_base

    @functools.cached_property
    def mower_geoms(self) -> frozenset[str]:
        """Return the names of the mower's geoms: they move with the robot base."""
        m = self.scene.model
        return frozenset(m.geom(i).name for i in range(m.ngeom) if m.body(m.geom_bodyid[i]).name == "mower")

    def world_at(self, T_world_base: np.ndarray, push_for: int | None = None) -> CollisionWorld:
        """Return the planner's world as it would be with the robot base at ``T_world_base`` (no recompile)."""
        T_wb = self.scene.T_world_base
        on_base = self.mower_geoms
        moved = np.linalg.inv(T_world_base) @ T_wb  # today's base frame -> the other one
        world = self.world(push_for=push_for)
        obstacles = [o if o.name in on_base else transform_obstacle(o, moved) for o in world.obstacles]
        return CollisionWorld(self.robot, obstacles, margin=self.config.collision_margin_m, push=world.push)

    def reachable(self, cut: Cut, world: CollisionWorld, T_world_base: np.ndarray) -> bool:
        """Return True when some clear approach to ``cut`` (world) has a collision-free cut pose from that base."""
        T_bw = np.linalg.inv(T_world_base)
        R = T_bw[:3, :3]
        allowed = self.allowed_geom(cut)
        check = cut_pose_world(world, allowed, self.options).check
        point_b, tangent_b = R @ cut.point + T_bw[:3, 3], R @ cut.normal
        ranked = rank_approaches(point_b, tangent_b, world.obstacles, self.robot.fk(HOME_Q, "shoulder_link")[:3, 3],
                                 ignore=[allowed], preferred=[R @ cut.approach] if cut.approach is not None else [])
        tried: list[np.ndarray] = []
        for d, _ in ranked:
            if any(np.dot(d, e) > np.cos(APPROACH_SEPARATION_RAD) for e in tried):
                continue
            tried.append(d)
            target = CutTarget(point_b, tangent_b, d, min(cut.diameter_m, self.tool.jaw_opening_m), cut.branch_id)
            if not isinstance(cut_ik_solutions(self.robot, target, HOME_Q, self.rng, REACH_IK_OPTIONS, check),
                              Unreachable):
                return True
            if len(tried) >= REACH_APPROACHES:
                return False
        return False

    def variants(self, cut: Cut) -> list[Cut]:
        """Return ``cut`` moved along its branch within its window, ``VARIANT_STEP_M`` at a time, nearest first, at
        most ``MAX_VARIANTS`` of them (world frame)."""
        lo, hi = cut.window_m
        step = VARIANT_STEP_M
        shifts = sorted([float(d) for d in np.arange(step, hi + 1e-9, step)]
                        + [-float(d) for d in np.arange(step, -lo + 1e-9, step)], key=abs)[:MAX_VARIANTS]
        if not shifts:
            return []
        if self.config.oracle_vision:
            b = self.cutter.skeletons[0].branch(cut.branch_id)
            pts = np.asarray(b.points) @ self.T_wp[:3, :3].T + self.T_wp[:3, 3]
            radii = np.asarray(b.radii)
        else:
            b = next((x for x in self.model.branches if x.id == cut.branch_id), None)
            if b is None:
                return []
            pts, radii = np.asarray(b.points, float), np.asarray(b.radii, float)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        out = []
        for ds in shifts:
            s = cut.s_m + ds
            if not 0.0 < s < arc[-1] - 0.005:
                continue
            p = np.array([np.interp(s, arc, pts[:, k]) for k in range(3)])
            r = float(np.interp(s, arc, np.nan_to_num(radii, nan=0.002)))
            i = int(np.clip(np.searchsorted(arc, s) - 1, 0, len(pts) - 2))
            t = pts[i + 1] - pts[i]
            if 2 * r > self.tool.max_diameter_m or np.linalg.norm(t) < 1e-9:
                continue
            out.append(Cut(cut.branch_id, p, t / np.linalg.norm(t), 2 * r, cut.rule,
                           f"{cut.reason} (moved {100 * ds:+.1f} cm along the branch, where the jaws reach)",
                           cut.frame, s, cut.approach, (cut.window_m[0] - ds, cut.window_m[1] - ds)))
        return out

    def plan_with_base_moves(self, cut: Cut) -> tuple[CutPlan | Unreachable, Cut]:
        """Return (plan, the cut planned): the cut itself, else moved within its window, else from another stand-off.

        Other stand-offs are judged before the base moves (cut-pose IK against the obstacles as they would be
        from there); the base moves only to one where the folded arm it arrives with is clear of the plant and
        from which the cut, or a variant, is reachable.
        """
        plan = self.plan(cut)
        if not isinstance(plan, Unreachable):
            return plan, cut
        options = [cut, *self.variants(cut)]
        here = self.world(push_for=cut.branch_id)  # reach tests allow what the plan's second tier allows
        for v in options[1:]:
            if self.reachable(v, here, self.scene.T_world_base):
                found = self.plan(v)
                if not isinstance(found, Unreachable):
                    return found, v
        if len(self.base_moves) >= self.config.max_base_moves:
            return plan, cut
        for standoff in alternative_standoffs(self.standoff, self.plant_xy, tuple(cut.point[:2])):
            T_wb = self._base_pose(standoff)
            world = self.world_at(T_wb, push_for=cut.branch_id)
            if world.check(HOME_Q, first_only=True):  # the arm arrives folded: it must be clear of the plant there
                continue
            v = next((v for v in options if self.reachable(v, world, T_wb)), None)
            if v is None:
                continue
            if not self.move_base(standoff, f"branch {cut.branch_id}: {plan.reason[:120]}"):
                break
            found = self.plan(v)
            if not isinstance(found, Unreachable):
                return found, v
            if len(self.base_moves) >= self.config.max_base_moves:
                break
        return plan, cut

    def survey_radius(self, point: np.ndarray) -> float:
        """Return the search radius (m) of a survey estimate at ``point`` (world): three standard deviations of
        stereo depth from the nearest survey view (one pixel of disparity is Z^2 / (f B)), within 1-4 cm."""
        eyes = [np.asarray(v["T_world_cam"])[:3, 3] for v in self.views if v["purpose"].startswith("survey")]
        if not eyes:
            return CLOSE_LOOK_MAX_RADIUS_M
        z = min(float(np.linalg.norm(point - e)) for e in eyes)
        f, b = self.stereo_geometry
        return float(np.clip(3.0 * SURVEY_DISPARITY_SIGMA_PX * z * z / (f * b), CLOSE_LOOK_MIN_RADIUS_M,
                             CLOSE_LOOK_MAX_RADIUS_M))

    @property
    def stereo_geometry(self) -> tuple[float, float]:
        """Return the wrist pair's (focal length px, baseline m), from the scene's camera model."""
        from rosebot.sim.render.renderer import camera_model

        cam = camera_model(self.scene.model)
        return float(cam.fx), float(cam.baseline)

    @staticmethod
    def localised_cut(cut: Cut, result) -> Cut:
        """Return ``cut`` (world frame) moved to the close look's LocalisedSegment ``result`` (point, tangent, size)."""
        t = result.tangent if np.dot(result.tangent, cut.normal) > 0 else -result.tangent
        d = result.diameter_m
        diameter = float(d) if d is not None and np.isfinite(d) and d > 0 else cut.diameter_m
        return Cut(cut.branch_id, result.point, t, diameter, cut.rule, cut.reason, cut.frame, cut.s_m, cut.approach)

    def plan_straight_in(self, cut: Cut, approach_base: np.ndarray | None) -> CutPlan | Unreachable:
        """Return the CutPlan of ``cut`` (world) from the arm's pose now, with no staging pose: the approach
        ``approach_base`` (robot base frame) first, else the others."""
        straight_in = replace(self.options, staging_distances_m=())
        plan = Unreachable("no approach") if approach_base is None else self.plan(cut, straight_in,
                                                                                  approaches=[approach_base])
        return self.plan(cut, straight_in) if isinstance(plan, Unreachable) else plan

    def refine(self, cut: Cut, approach_base: np.ndarray | None = None) -> tuple[Cut | None, str, dict, object]:
        """Return (the cut refined by the close look (world frame), or None; why not; the look's record; the rest
        of the cut planned from the pre-cut pose where the look ended, or None).

        None with ``lost_from_view`` when the branch was not found, ``given_up`` when it was found less surely
        than the tolerance its diameter leaves (a real robot does not cut blind).
        """
        from rosebot.control.accuracy import cut_tolerance
        from rosebot.sim.episodes.close_look import CloseLookPhysics, close_look
        from rosebot.vision.close_look import BranchEstimate, give_up_reason

        radius = self.survey_radius(cut.point)
        estimate = BranchEstimate(cut.point, cut.normal, cut.diameter_m, radius)
        try:
            look = close_look(self, estimate, self.close_look_config,
                              precut=lambda res: self.plan_straight_in(self.localised_cut(cut, res), approach_base))
        except CloseLookPhysics as e:
            raise _Unstable(str(e)) from None
        self.close_looks.append(look)
        record = look.to_dict()
        res = look.result
        if not res.found:
            self.notify("localised", self.cut_index, None, None, self.sim_time)
            return None, "lost_from_view", record, None
        refined = self.localised_cut(cut, res)
        seen = res.point + np.outer(np.linspace(-0.01, 0.01, 5), refined.normal)
        tolerance = cut_tolerance(min(refined.diameter_m, self.tool.max_diameter_m), self.robot.cutter.jaw_opening_m)
        self.notify("localised", self.cut_index, refined, seen, self.sim_time)
        why = give_up_reason(res, tolerance, look.precut_view)
        if why is not None:
            record["given_up"] = f"{why} (a {1000 * refined.diameter_m:.1f} mm branch)"
            return None, "given_up", record, None
        return refined, "", record, look.plan

    def attempt(self, cut: Cut) -> CutOutcome:
        """Return the outcome of trying ``cut`` (world frame): plan, (close look), cut, and its measured error."""
        plan, cut = self.plan_with_base_moves(cut)
        chosen_aim = aim_at(self.cutter.skeletons[0], self.T_wp, cut.point)
        if isinstance(plan, Unreachable):
            kind = "ik" if plan.stage == "ik" else "planning"
            self.ik_failures += kind == "ik"
            return CutOutcome(cut, False, aimed_branch_id=chosen_aim.branch_id, failure_kind=kind,
                              failure=plan.reason, aim_distance_m=chosen_aim.distance_m,
                              blocked_by=self.blocked(cut, plan))
        executed: list[ExecutionReport] = []
        look = None
        precut = None
        if self.config.oracle_vision and self.scene.compliant and "to_precut" in [g.name for g in plan.plan.segments]:
            cut, plan, precut = self.precut_check(cut, plan)
            if isinstance(plan, Unreachable):
                kind = "ik" if plan.stage == "ik" else "planning"
                self.ik_failures += kind == "ik"
                return CutOutcome(cut, False, aimed_branch_id=chosen_aim.branch_id, failure_kind=kind,
                                  failure=f"after the pre-cut check: {plan.reason}",
                                  aim_distance_m=chosen_aim.distance_m, blocked_by=self.blocked(cut, plan))
        if not self.config.oracle_vision:
            names = [s.name for s in plan.plan.segments]
            k = names.index("to_view") + 1
            inward = self.execute(Plan(plan.plan.segments[:k]), looking=True)
            executed.append(inward)
            if not inward.completed:
                raise _Unstable(inward.instability)
            refined, why, look, rest = self.refine(cut, plan.target.approach)
            aim = aim_at(self.cutter.skeletons[0], self.T_wp, (refined or cut).point)
            if refined is None:
                failure = (look.get("given_up") or look["result"]["reason"]) if why == "given_up" else (
                    f"the close look did not find it: {look['result']['reason']}")
                return CutOutcome(cut, False, aimed_branch_id=chosen_aim.branch_id, failure_kind=why,
                                  failure=failure, aim_distance_m=chosen_aim.distance_m, close_look=look)
            moved = None if rest is None else float(np.linalg.norm(
                self.to_base(refined.point) - rest.target.point))
            look["precut_correction_m"] = moved
            if rest is not None and moved <= PRECUT_CORRECTION_M:
                plan = rest  # the last view, at the pre-cut pose, agrees with the plan: in from here
            else:
                # Correct once: plan again to where the last look put the branch, from where the arm is now (the
                # pre-cut pose), with the approach that brought the jaws here, else the others.
                plan = self.plan_straight_in(refined, plan.target.approach)
                look["precut_corrected"] = rest is not None
            cut = refined
            if isinstance(plan, Unreachable):
                kind = "ik" if plan.stage == "ik" else "planning"
                self.ik_failures += kind == "ik"
                return CutOutcome(cut, False, aimed_branch_id=aim.branch_id, failure_kind=kind,
                                  failure=f"after the close look: {plan.reason}", aim_distance_m=chosen_aim.distance_m,
                                  close_look=look)
        aim = aim_at(self.cutter.skeletons[0], self.T_wp, cut.point)
        outcome = self._cut(cut, plan, aim)
        if precut is not None and outcome.plant_contact is not None:
            outcome = replace(outcome, plant_contact={**outcome.plant_contact, "precut_check": precut})
        return replace(outcome, aim_distance_m=chosen_aim.distance_m, close_look=look)

    def precut_check(self, cut: Cut, plan: CutPlan) -> tuple[Cut, CutPlan | Unreachable, dict]:
        """Return (the cut, the plan of the rest, the check's record) after moving to the pre-cut pose and looking
        where the oracle's branch is now (compliant wood: the arm may have moved it on the way).

        When the cut point moved more than ``PRECUT_CORRECTION_M`` (its arc length on the branch as it stands),
        the cut is planned again straight in from here, once; otherwise the rest of ``plan`` goes on.
        """
        names = [g.name for g in plan.plan.segments]
        k = names.index("to_precut") + 1
        inward = self.execute(Plan(plan.plan.segments[:k]))
        if not inward.completed:
            raise _Unstable(inward.instability)
        b = self.cutter.skeletons[0].branch(cut.branch_id) if cut.branch_id in self.cutter.skeletons[0].ids else None
        if b is None or cut.s_m is None:
            return cut, replace(plan, plan=Plan(plan.plan.segments[k:])), {"moved_m": None, "corrected": False}
        R, o = self.T_wp[:3, :3], self.T_wp[:3, 3]
        now = replace(cut, point=R @ b.point_at(cut.s_m)[0] + o, normal=R @ b.tangent_at(cut.s_m))
        moved = float(np.linalg.norm(now.point - cut.point))
        if moved <= PRECUT_CORRECTION_M:
            return cut, replace(plan, plan=Plan(plan.plan.segments[k:])), {"moved_m": moved, "corrected": False}
        return now, self.plan_straight_in(now, plan.target.approach), {"moved_m": moved, "corrected": True}

    def _cut(self, cut: Cut, plan: CutPlan, aim: Aim) -> CutOutcome:
        """Return the outcome of executing ``plan`` for ``cut``, judged against the aimed ground-truth branch."""
        skeleton = self.cutter.skeletons[0]
        aimed = skeleton.branch(aim.branch_id) if aim.branch_id is not None else None
        n_events = len(self.cutter.events)
        # With compliant wood, touching thin wood is measured by the contact meter, not counted as a collision.
        truth = self.world(margin=0.0, with_truth=True, push_for=aim.branch_id if aimed is not None else None)
        pushable = set(truth.pushable)
        planned_push = self.planned_push
        target_world = cut.point
        if self.meter is not None:
            self.meter.reset()
        report = self.execute(plan.plan)
        events = self.cutter.events[n_events:]
        closing = events[0] if events else None
        allowed = [(g, branch_geom_name(0, aim.branch_id)) for g in CUTTER_JAW_GEOMS] if aimed is not None else []
        contact = CollisionWorld(self.robot, [o for o in truth.obstacles if o.name not in pushable], margin=0.0,
                                 allowed=allowed)
        hits = contact.check_path(report.q_log[::5]) if len(report.q_log) else []
        common = dict(cut=cut, attempted=True, aimed_branch_id=aim.branch_id,
                      tracking_max_error_m=report.max_position_error_m, collisions=tuple(str(h) for _, h in hits),
                      plant_contact=None if self.meter is None else {
                          **self.meter.summary(aim.branch_id), "planned_push": planned_push})
        if self.scene.compliant and aimed is not None and closing is not None \
                and closing.branch_id == aim.branch_id and closing.branch_points is not None:
            # judged on the branch where it was when the jaws closed, the target at its arc length there
            aimed = replace(aimed, points=closing.branch_points, radii=closing.branch_radii)
            if self.config.oracle_vision:  # the oracle's cut is on the truth: its arc length on the moved branch
                target_world = self.T_wp[:3, :3] @ aimed.point_at(cut.s_m)[0] + self.T_wp[:3, 3]
        if not report.completed:
            return CutOutcome(**common, failure_kind="physics", failure=report.instability)
        if closing is None:
            return CutOutcome(**common, failure_kind="no_closing", failure="the jaws never reached their closed angle")
        severed = closing.severed_branch_id
        if aimed is None:
            return CutOutcome(**common, severed_branch_id=severed, jaw_centre_m=closing.jaw_centre,
                              sim_time_s=closing.time_s)
        T_pw = np.linalg.inv(self.T_wp)
        centre = T_pw[:3, :3] @ closing.jaw_centre + T_pw[:3, 3]
        target = T_pw[:3, :3] @ target_world + T_pw[:3, 3]
        err = cut_error(centre, aimed.points, aimed.radii, target, self.robot.cutter.jaw_opening_m)
        split = error_split(aimed.points, aimed.radii, self.T_wp, closing.jaw_centre, target_world,
                            self.scene.T_world_base[:3, :3] @ plan.target.approach, self.robot.cutter.jaw_opening_m)
        common.update(across_jaws_error_m=split["across_jaws_m"], approach_error_m=split["along_approach_m"],
                      branch_diameter_m=err.diameter_m)
        return CutOutcome(**common, lateral_error_m=err.lateral_m, along_error_m=err.along_m,
                          within_tolerance=bool(err.within_tolerance and severed == aim.branch_id),
                          severed_branch_id=severed, jaw_centre_m=closing.jaw_centre, sim_time_s=closing.time_s)

    def look_again(self, outcome: CutOutcome) -> None:
        """Return None; update the plant model after a cut: the piece above it goes, and the new view is fused in."""
        from rosebot.vision.multiview import cut_model, fuse_reconstructions

        if self.config.oracle_vision or self.model is None:
            return  # the oracle's plant model is the ground truth, which the severing already updated
        cut = outcome.cut
        if outcome.severed_branch_id is not None and cut.branch_id in {b.id for b in self.model.branches}:
            self.model = cut_model(self.model, cut.branch_id, cut.point)
        rec = self.look(f"after the cut on branch {cut.branch_id}")
        self.model = fuse_reconstructions([rec], frame="world", model=self.model)

    def close(self) -> None:
        """Return None; tell the observers the episode is over, finish the video and free the renderers."""
        self.notify("phase", "done", self.sim_time)
        for o in self.observers:
            o.close()
        if self.recorder is not None:
            self.recorder.close()
        if self._wrist is not None:
            self._wrist.close()


def centreline_in_view(skeleton, T_world_plant: np.ndarray, T_world_cam: np.ndarray, camera) -> np.ndarray:
    """Return the bool mask of ``skeleton``'s centreline samples (all branches in order) inside the camera's image.

    Inside: in front of the camera (z > 5 cm) and projecting into the ``camera``'s image; occlusion is ignored.
    ``T_world_plant`` and ``T_world_cam`` (left optical frame) are 4x4 world poses (m).
    """
    pts = [np.asarray(b.points, dtype=float) for b in skeleton.branches]
    if not pts:
        return np.zeros(0, bool)
    p = np.concatenate(pts) @ T_world_plant[:3, :3].T + T_world_plant[:3, 3]
    pc = (p - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
    front = pc[:, 2] > 0.05
    uv = camera.project(np.where(front[:, None], pc, 1.0))
    return front & (uv[:, 0] >= -0.5) & (uv[:, 0] < camera.width - 0.5) & (uv[:, 1] >= -0.5) & (
        uv[:, 1] < camera.height - 0.5)


class _Unstable(Exception):
    """Raised inside an episode when the physics went unstable outside a cut (a survey or a look)."""


class _OverBudget(Exception):
    """Raised inside an episode, before a plan starts, when it would run past ``max_sim_s``."""


def _repeats(cut: Cut, tried: list[Cut]) -> bool:
    return any(np.linalg.norm(cut.point - t.point) < REPEAT_DISTANCE_M for t in tried)


class Episode:
    """A pruning episode run step by step: ``begin`` (survey), then ``choose`` and ``cut`` in turn, ``finish``.

    ``run_episode`` drives it the rules' way (the first cut the rules want, each round); a learning agent can
    choose among the candidates itself (``rosebot.sim.envs``). Frames: world, metres, seconds.
    """

    def __init__(self, config: EpisodeConfig, out: Path | None = None, log=print, observers=()) -> None:
        from rosebot.pruning import run_rule_set

        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            (out / "report.json").unlink(missing_ok=True)  # a folder being written holds no report (finished)
        self.config, self.out, self.log = config, out, log
        self.state = _Episode(config, out, log, observers)
        self.outcomes: list[CutOutcome] = []
        self.problems: list[str] = []
        self.rounds: list[dict] = []
        self.tried: list[Cut] = []
        self.first_choice: list[Cut] | None = None
        self.first_result = None
        self.candidates: list[Cut] = []
        ep = self.state
        self.truth_result = run_rule_set(ep.rule_set, ep.initial_skeleton, ep.tool)
        self.truth_cuts = [c.transformed(ep.T_wp, "world") for c in self.truth_result.cuts]
        self.finished = False
        log(f"rosebot episode: seed {config.seed}, {config.environment}, "
            f"{'oracle vision' if config.oracle_vision else 'vision'}, rules {ep.rule_set.name!r}, bush "
            f"{ep.initial_skeleton.height:.2f} m with {len(ep.initial_skeleton.branches)} branches")

    def stereo(self, width: int | None = None, height: int | None = None):
        """Return the StereoFrame the wrist cameras see now (RGB; the camera's size unless given, px)."""
        return self.state.stereo(width, height)

    @property
    def joint_angles(self) -> np.ndarray:
        """Return the arm's six joint angles now (rad, measured)."""
        return self.state.scene.data.qpos[self.state.scene.arm_qpos_adr].copy()

    @property
    def camera_pose(self) -> np.ndarray:
        """Return the left camera's optical frame in the world now (4x4, m), by forward kinematics."""
        from rosebot.control.frames import LEFT_CAMERA_SITE

        return self.state.scene.T_world_base @ self.state.robot.fk(self.joint_angles, LEFT_CAMERA_SITE)

    @property
    def done(self) -> bool:
        """Return True when the episode cannot go on: a problem, the cut or sim-time budget spent, or finished."""
        return (self.finished or bool(self.problems) or len(self.outcomes) >= self.config.max_cuts
                or self.state.scene.data.time >= self.config.max_sim_s or self.state.over_budget is not None)

    def begin(self) -> None:
        """Return None; survey the bush (vision) and choose the first candidates."""
        try:
            if not self.config.oracle_vision:
                self.state.survey()
        except _Unstable as e:
            self.problems.append(f"physics: {e}")
        self.choose()

    def choose(self) -> list[Cut]:
        """Return the cuts the rules want now on the plant model (world frame), in order, not tried before."""
        if self.problems:
            self.candidates = []
            return []
        ep = self.state
        ep.notify("phase", "choose", ep.sim_time)
        result, cuts = ep.decide()
        ep.notify("model", None if self.config.oracle_vision else ep.model, ep.sim_time, ep.cutter.skeletons[0],
                  ep.T_wp, len(self.rounds))
        self.rounds.append({"sim_time_s": ep.sim_time, "cuts": len(cuts),
                            "per_rule": {r["rule"]: len(r["cuts"]) for r in result.to_dict()["results"]},
                            "chosen": [_cut_entry(c) for c in cuts]})
        if self.first_choice is None:
            self.first_choice, self.first_result = cuts, result
        self.candidates = [c for c in cuts if not _repeats(c, self.tried)]
        return list(self.candidates)

    def cut(self, cut: Cut) -> CutOutcome:
        """Return the outcome of trying ``cut`` (world frame); the plant model is updated and the rules run again."""
        if self.done:
            raise SimError("the episode is over: no more cuts (see Episode.done)")
        if not isinstance(cut, Cut) or cut.frame != "world":
            raise SimError(f"cut must be a rosebot.pruning.Cut in the world frame, got {cut!r}")
        self.tried.append(cut)
        ep = self.state
        ep.cut_index = len(self.outcomes) + 1
        ep.notify("phase", "approach" if self.config.oracle_vision else "look", ep.sim_time, ep.cut_index, cut,
                  note=cut.reason)
        try:
            outcome = self.state.attempt(cut)
        except _Unstable as e:
            self.problems.append(f"physics: {e}")
            outcome = CutOutcome(cut, False, aimed_branch_id=None, failure_kind="physics", failure=str(e))
        except _OverBudget as e:  # not started: the episode ends here (see the module docstring)
            aim = aim_at(ep.cutter.skeletons[0], ep.T_wp, cut.point)
            outcome = CutOutcome(cut, False, aimed_branch_id=aim.branch_id, failure_kind="sim_budget", failure=str(e))
        if outcome.attempted and outcome.aimed_branch_id is not None:
            before = next((k for k, o in enumerate(self.outcomes, 1)
                           if o.succeeded and o.aimed_branch_id == outcome.aimed_branch_id), None)
            if before is not None:
                outcome = replace(outcome, repeat_of=before)
        self.outcomes.append(outcome)
        ep.notify("outcome", len(self.outcomes), outcome, ep.sim_time)
        _log_outcome(self.log, len(self.outcomes), outcome)
        if outcome.failure_kind in ("physics", "sim_budget"):  # the episode ends: untrusted physics, or no time
            if outcome.failure_kind == "physics" and not self.problems:
                self.problems.append(f"cut {len(self.outcomes)}: {outcome.failure}")
            self.candidates = []
            return outcome
        try:
            if outcome.attempted:
                self.state.look_again(outcome)
        except _Unstable as e:
            self.problems.append(f"physics: {e}")
        self.choose()
        return outcome

    def shortfalls(self) -> list[str]:
        """Return where the episode did less than asked: each tried cut not made within tolerance, and a
        sim-time budget spent while the rules still wanted cuts and fewer than ``max_cuts`` were tried.

        Asked: every cut the rules choose, one at a time, until they want no more, ``max_cuts`` cuts were tried or
        the physics failed (a problem, reported apart). Reaching ``max_cuts`` is what was asked, not less.
        """
        out = [f"cut {k}: {why}" for k, o in enumerate(self.outcomes, 1)
               if o.failure_kind != "physics" and (why := o.shortfall()) is not None]
        ep = self.state
        if (not self.problems and self.candidates and len(self.outcomes) < self.config.max_cuts
                and ep.sim_time >= self.config.max_sim_s):
            out.append(f"the {self.config.max_sim_s:g} s sim-time budget ran out with {len(self.candidates)} cuts "
                       "still wanted")
        return out

    def log_dict(self, agreement: dict) -> dict:
        """Return ``episode_log.json``'s content (format rosebot.episode_log/2; every point in the world frame, m)."""
        ep, config = self.state, self.config
        T = ep.T_wp
        severed = [{"branch_id": c["branch_id"], "s_m": c["s"],
                    "point_world_m": (T[:3, :3] @ np.asarray(c["point"]) + T[:3, 3]).tolist(),
                    "sim_time_s": c["time_s"]} for c in ep.cutter.skeletons[0].params.get("cuts", [])]
        return {
            "format": EPISODE_LOG_FORMAT, "seed": config.seed,
            "frame": "world: z up, ground at z = 0; metres, radians, seconds of simulated time",
            "standoff": ep.standoff.to_dict(), "base_moves": ep.base_moves, "views": ep.views,
            "survey_coverage": ep.survey_coverage, "plant_model": config.plant_model,
            "survey_wall_s": getattr(ep, "survey_wall_s", None), "events": ep.events, "rounds": self.rounds,
            "rule_agreement": {k: v for k, v in agreement.items() if k != "matches"},
            "ground_truth_cuts": [_cut_entry(c) for c in self.truth_cuts], "severed": severed,
            "frozen_pieces": list(ep.cutter.frozen), "video_frames": ep.recorder.frames if ep.recorder else 0,
            "video_still_frames": ep.recorder.still_frames if ep.recorder else 0,
            "video_stills": ep.recorder.stills if ep.recorder else [],
            "wind": ep.wind.to_dict() if ep.wind else None}

    def plant_model_quality(self) -> dict | None:
        """Return the survey's plant model judged against the initial ground truth (world frame, m; see
        :func:`rosebot.sim.episodes.model_quality.plant_model_quality`), or None with the oracle or no survey."""
        from rosebot.sim.episodes.model_quality import plant_model_quality, scene_surfaces

        ep = self.state
        model = getattr(ep, "survey_model", None)
        if self.config.oracle_vision or model is None:
            return None
        geoms, xpos, xmat = ep.survey_geoms
        surfaces = scene_surfaces(geoms, xpos, xmat, ep.plant_xy, BUSH_RADIUS_M, BUSH_TOP_M)
        return plant_model_quality(model, ep.initial_skeleton, ep.T_wp, ep.survey_in_view, surfaces,
                                   method=self.config.plant_model,
                                   views=sum(v["purpose"].startswith("survey") for v in ep.views),
                                   survey_coverage=ep.survey_coverage, survey_wall_s=ep.survey_wall_s["survey"],
                                   fusion_wall_s=ep.survey_wall_s["fusion"])

    def finish(self) -> EpisodeReport:
        """Return the EpisodeReport; write report.json, episode_log.json and plant.png when there is an ``out``."""
        ep, config = self.state, self.config
        self.finished = True
        ep.close()
        agreement = rule_agreement(self.first_choice or [], self.truth_cuts, ep.initial_skeleton, ep.T_wp)
        summary = EpisodeSummary.of(self.outcomes, ep.ik_failures, time.perf_counter() - ep.t_start,
                                    float(ep.scene.data.time), agreement["precision"], agreement["recall"])
        notes = self.first_result.notes if self.first_result is not None else ()
        quality = self.plant_model_quality()
        report = EpisodeReport(
            kind="oracle_episode" if config.oracle_vision else "episode", seed=config.seed, env=config.environment,
            summary=summary, cuts=tuple(self.outcomes), settings=config.to_dict(), problems=tuple(self.problems),
            rule_notes=tuple((b, f"{r}: {n}") for r, b, n in notes), shortfalls=tuple(self.shortfalls()),
            season=ep.initial_skeleton.params.get("season"), plant_model=quality)
        out = self.out
        if out is not None:
            write_json(out / "episode_log.json", _compact(self.log_dict(agreement)), indent=None)
            from rosebot.sim.episodes.pictures import plant_picture

            s = summary
            plant_picture(out / "plant.png", ep.initial_skeleton, ep.cutter.skeletons[0], ep.T_wp, ep.model,
                          self.outcomes, title=f"seed {config.seed}, {config.environment}, "
                          f"{'oracle' if config.oracle_vision else 'vision'}: {s.cuts_planned} cuts tried, "
                          f"{s.cuts_attempted} attempted, {s.cuts_within_tolerance} branches cut within tolerance "
                          "(numbered as in report.json)")
            ep.trajectory.sample(ep.scene)  # where the arm ended
            ep.trajectory.trajectory().save(out / "trajectory.npz")
            # The report last, whole or not at all: a folder with a report.json is a finished episode.
            write_json(out / "report.json", report.to_dict(), indent=2)
        self.log(summary_table(report))
        if quality is not None:
            from rosebot.sim.episodes.model_quality import quality_line

            self.log(f"plant model ({config.plant_model}): {quality_line(quality)}")
        return report


def run_episode(config: EpisodeConfig, out: Path | None = None, log=print, observers=()) -> EpisodeReport:
    """Return the EpisodeReport of one closed-loop pruning episode (see the module docstring); write it under ``out``.

    The rules decide: each round the first cut they want is tried. ``out`` receives ``report.json``,
    ``episode.mp4`` (outside and wrist views), ``plant.png`` (the plant model over the ground truth with the
    chosen cuts) and ``episode_log.json`` (views, base moves, the rules' results). Interrupted (Ctrl-C) or failed
    before it finished, it closes the video, observers and renderers, writes no report and re-raises.
    """
    episode = Episode(config, out, log, observers)
    try:
        episode.begin()
        while not episode.done and episode.candidates:
            episode.cut(episode.candidates[0])
    except BaseException:  # interrupted (Ctrl-C) or failed: free what it holds, write no report, re-raise
        with contextlib.suppress(Exception):  # the interruption is what to report, not a close failing after it
            episode.state.close()
        raise
    return episode.finish()


def _cut_entry(c: Cut) -> dict:
    """Return the log's compact entry of a world-frame cut (m)."""
    return {"rule": c.rule, "branch_id": c.branch_id, "point_world_m": c.point.tolist(),
            "diameter_m": float(c.diameter_m), "reason": c.reason}


def _compact(obj, digits: int = 5):
    """Return ``obj`` with every float rounded to ``digits`` decimals (10 um, 10 us at 5) for the log."""
    if isinstance(obj, float):
        return round(obj, digits)
    if isinstance(obj, dict):
        return {k: _compact(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_compact(v, digits) for v in obj]
    return obj


def _log_outcome(log, k: int, o: CutOutcome) -> None:
    if not o.attempted:
        log(f"  cut {k}: {o.cut.rule} on branch {o.aimed_branch_id}: not attempted ({o.failure_kind}: "
            f"{o.failure[:100]})")
        return
    err = "" if o.lateral_error_m is None else f"lateral {o.lateral_error_m * 1e3:.2f} mm "
    log(f"  cut {k}: {o.cut.rule} on branch {o.aimed_branch_id}: {err}{'ok' if o.within_tolerance else 'OUT'} "
        f"severed={o.severed_branch_id}" + (f" ({o.failure_kind}: {o.failure[:80]})" if o.failure_kind else ""))


def _id(v) -> str:
    return "-" if v is None else str(v)


def _contacts(collisions: tuple[str, ...]) -> str:
    """Return the distinct contacts of a cut's path with how often each was sampled ("forearm hits branch 41 x9")."""
    counts: dict[str, int] = {}
    for c in collisions:
        counts[c] = counts.get(c, 0) + 1
    ranked = sorted(counts.items(), key=lambda kv: -kv[1])
    text = ", ".join(f"{c} x{n}" if n > 1 else c for c, n in ranked[:4])
    return text + (f" and {len(ranked) - 4} more" if len(ranked) > 4 else "")


def summary_table(report: EpisodeReport) -> str:
    """Return the episode's cuts and summary as a text table for the terminal (mm, s); ``-`` where none."""
    rows = [f"{'#':>2} {'rule':<22}{'branch':>7}{'severed':>8}{'lateral mm':>11}{'tol mm':>8}{'contacts':>9}  result"]
    for k, o in enumerate(report.cuts, 1):
        tol = cut_tolerance(o.cut.diameter_m)
        lat = f"{o.lateral_error_m * 1e3:.2f}" if o.lateral_error_m is not None else "-"
        res = "within" if o.within_tolerance else (o.failure_kind or "out of tolerance")
        if o.repeat_of is not None:
            res += f" (branch cut again: cut {o.repeat_of} had severed it)"
        rows.append(f"{k:>2} {o.cut.rule:<22}{_id(o.aimed_branch_id):>7}{_id(o.severed_branch_id):>8}{lat:>11}"
                    f"{tol * 1e3:>8.2f}{len(o.collisions) if o.attempted else '-':>9}  {res}")
    s = report.summary
    pct = f"{s.cut_success_rate:.0%}" if s.cuts_attempted else "-"
    rules = ("" if s.rule_precision is None else
             f"; rules vs ground truth: precision {s.rule_precision:.2f}, recall {s.rule_recall:.2f}")
    rows.append(f"cuts: {s.cuts_planned} chosen, {s.cuts_attempted} attempted, {s.cuts_within_tolerance} branches "
                f"within tolerance ({pct} of attempted cuts severed as aimed"
                + (f"; {s.branches_cut_again} cut a branch again, counted once" if s.branches_cut_again else "")
                + f"){rules}; {s.sim_s:.1f} s simulated, {s.wall_s:.1f} s wall")
    if s.collisions:
        worst_k, worst = max(enumerate(report.cuts, 1), key=lambda kv: len(kv[1].collisions))
        rows.append(f"collisions: {s.collisions} cuts touched the plant or scenery, {s.contacts} contacts; worst: cut "
                    f"{worst_k}, {len(worst.collisions)} contacts ({_contacts(worst.collisions)})")
    else:
        rows.append("collisions: none (no executed path touched the plant or scenery)")
    for p in report.problems:
        rows.append(f"PROBLEM: {p}")
    if report.shortfalls:
        rows.append(f"did less than asked ({len(report.shortfalls)}): " + "; ".join(report.shortfalls)[:600])
    return "\n".join(rows)
