"""``rosebot/RoseServo-v0``: move the cutter onto one branch and cut it (one episode = one target cut).

**Reset.** A seeded bush grows in a garden (the garden drawn from ``EPISODE_ENVIRONMENTS`` unless ``env`` is
given; the season from ``season``, or drawn by the generator when None), the mower parks at its seeded stand-off,
and the target is drawn among the cuts the shipped rules want on the ground truth that the cutter reaches straight
in along an approach clear of the wood (:func:`rosebot.sim.envs.servo_scene.choose_start`: cut-pose IK, then the
straight servo path from the start through a pre-cut point 5 cm out to the cut keeps 5 mm from the wood and 1 cm
from the mower and the ground). The arm starts, still, at the cut pose moved ``start_distance_m`` (0.20-0.30 m)
back along that approach, shifted up to 2 cm and turned up to 8 deg at random, from where the target is in the
left camera's view. Reset options: ``env`` (the garden) and ``season``. The bush's wood is physical: capsules
along every branch the arm and the fixed jaw push on (the moving blade passes through: it cuts); the wood is rigid.
Bushes with no such cut are passed over for the next seed. With ``targets_per_bush=n`` (default 1) up to ``n``
successive episodes take their targets on the same bush while nothing has been cut from it (a reset then costs the
target search only, not the bush; for training).

**Action.** ``Box(-1, 1, (7,))``: a twist of the cutter in its own ``cut_point`` frame (z approach, y jaw hinge
= where the branch tangent belongs, x across the 1.4 cm opening): ``a[0:3] * max_speed_m_s`` (default 0.1 m/s)
and ``a[3:6] * max_rate_rad_s`` (default 0.5 rad/s); ``a[6] > 0`` closes the jaws (once closing, they close).
With ``auto_close=True`` the action is ``Box(-1, 1, (6,))`` and the jaws close by themselves as soon as a
branch's whole cross-section lies inside the opening at the jaw centre (a beam across the jaws).

**Control.** 10 Hz (``CONTROL_HZ``): each step holds the twist for 0.1 s, 50 physics steps at 500 Hz. The
twist becomes joint velocities by differential IK on the Pinocchio model (:mod:`rosebot.control.diff_ik`: damped
least squares with the joints' position and velocity limits from the MJCF), solved ``ik_substeps`` times a step
(default 5: every 20 ms) on the integrated joint reference; the reference streams at 500 Hz to the arm's
position servos through :class:`rosebot.sim.robot.execution.TrackingController` (feed-forward of gravity,
Coriolis and inertia), ramping from the previous velocity over 20 ms. The reference never leads the measured
joints by more than ``MAX_LEAD_RAD`` (0.02 rad): an arm held by the wood pushes with a bounded effort rather than
winding up its servos. The jaw's position servo closes the blade when asked;
:class:`rosebot.sim.robot.severing.PlantCutter` (a step hook) severs what the jaws catch, and
:class:`rosebot.sim.robot.execution.PhysicsWatch` watches every step.

**Observation** (a ``Dict``, every value clipped into its bounds):

* ``left``, ``right``: the wrist stereo pair, ``(h, w, 3)`` uint8 at ``image_size`` = (w, h), default (128, 96)
  (left out with ``images=False``: a state-only observation, nothing rendered);
* ``depth`` (with ``depth=True``): the left camera's z-depth, ``(h, w, 1)`` float32 m, clipped to ``MAX_DEPTH_M``;
* ``joints``: the six arm joint angles (rad) then velocities (rad/s), float32 (12,);
* ``target``: the target as the survey estimated it, **in the left camera's optical frame now** (x right, y
  down, z forward; m): point x y z, branch tangent x y z (unit, base to tip), diameter (m); float32 (7,). With
  ``target_mode="oracle"`` the estimate is the ground truth plus seeded noise drawn once at reset (the point:
  Gaussian, ``target_noise_m`` = 5 mm std per axis; the tangent turned by a Gaussian angle of
  ``target_noise_rad`` = 0.05 rad std; the diameter scaled by 1 + N(0, 0.1)). ``target_mode="vision"`` is not
  available yet (SimError).
* ``jaw``: the moving jaw's angle (rad, 0 open, 0.42 closed) and 1 when closing was commanded; float32 (2,).

**Reward**: the sum of ``info["reward_parts"]`` (``REWARD_PARTS``, default weights ``DEFAULT_REWARD_WEIGHTS``):
``progress`` (+10 per metre the jaws' pose distance to the target fell this step: distance of the jaw centre to
the true cut point plus 0.05 m per radian between the jaw hinge axis and the branch tangent), ``cut`` (+10: the
target severed within tolerance), ``wrong_cut`` (-5: the jaws closed but did not: nothing, another branch, the
target outside tolerance or further than ``ALONG_TOLERANCE_M`` beyond the rule's window along the branch),
``contact`` (-0.01 per newton of the total normal force between the robot and the wood beyond
``contact_threshold_n`` = 5 N, at most ``CONTACT_CAP_N`` = 100 N, averaged over the step's physics steps),
``time`` (-0.01 a step) and ``instability`` (-5: the physics went unstable).

**End.** Terminated when the jaws closed (a cut, a miss or a refusal) or the physics went unstable; the
registered TimeLimit truncates after ``MAX_EPISODE_STEPS`` (150 steps, 15 s). ``info["is_success"]`` is True
when the target was severed within tolerance.

**Other options.** ``neighbours=False`` leaves the garden's neighbouring bushes out of the scene;
``plant_detail="coarse"`` draws the bush at a background bush's level of detail (about half the triangles, ~12 %
faster to render); ``render_mode="rgb_array"``: ``render()`` is an outside view of the jaws and the target, one
frame a step (``render_fps`` 10).
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from rosebot.control.accuracy import project_to_centreline
from rosebot.control.diff_ik import DiffIKOptions, twist_to_qd
from rosebot.control.frames import CUT_SITE
from rosebot.control.robot import Robot
from rosebot.pruning import Tool
from rosebot.sim.envs import SERVO_MAX_EPISODE_STEPS as MAX_EPISODE_STEPS
from rosebot.sim.envs.rewards import reward_weights as reward_weights_of
from rosebot.sim.envs.servo_scene import ServoStart, WristView, choose_start, robot_geoms, servo_scene, wood_geoms
from rosebot.sim.errors import SimError, check_choice
from rosebot.sim.robot.execution import PhysicsWatch, TrackingController
from rosebot.sim.robot.severing import PlantCutter
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_skeleton import PlantSkeleton, plant_pose
from rosebot.sim.world.scene import ARM_PREFIX, Scene

__all__ = ["ALONG_TOLERANCE_M", "CONTROL_HZ", "DEFAULT_REWARD_WEIGHTS", "MAX_DEPTH_M", "MAX_EPISODE_STEPS",
           "PLANT_DETAILS", "REWARD_PARTS", "STATE_KEYS", "TARGET_MODES", "RoseServoEnv", "ServoStateObservation"]

#: Env steps a second (the policy's rate); each is PHYSICS_STEPS physics steps of the scene's 2 ms.
CONTROL_HZ = 10
TARGET_MODES = ("oracle", "vision")
#: How the bush is drawn: as in the episodes, or at a background bush's level of detail (about half the triangles).
PLANT_DETAILS = ("full", "coarse")
#: The named parts of the reward, in the order they are summed, and their default weights.
REWARD_PARTS = ("progress", "cut", "wrong_cut", "contact", "time", "instability")
DEFAULT_REWARD_WEIGHTS = {"progress": 10.0, "cut": 10.0, "wrong_cut": -5.0, "contact": -0.01, "time": -0.01,
                          "instability": -5.0}
#: Reset options (each overrides the constructor's value for one episode).
RESET_OPTIONS = ("env", "season")
#: A cut of the target counts when it lies within the rule's window along the branch, extended by this (m).
ALONG_TOLERANCE_M = 0.02
#: The progress distance's weight of the hinge axis's angle to the branch tangent (m per rad).
ANGLE_WEIGHT_M = 0.05
#: The contact part counts at most this excess force (N): a step's contact part is at least -1 by default.
CONTACT_CAP_N = 100.0
#: The joint reference leads the measured joints by at most this (rad), at every physics step.
MAX_LEAD_RAD = 0.02
#: The joint velocity ramps from the previous command to the new one over this many physics steps (20 ms).
RAMP_STEPS = 10
#: Depth beyond this (m), or nothing at all, reads as it.
MAX_DEPTH_M = 10.0
#: Bushes tried at a reset before giving up (each has no reachable rule cut with probability ~few %).
MAX_BUSHES = 20
#: The outside view of ``render()``: distance (m), elevation (deg), looking at the jaws from the side.
VIEW_DISTANCE_M = 0.45
VIEW_ELEVATION_DEG = -25.0
_IK = DiffIKOptions()
_POINT_M = 5.0
_JOINT_V = 2 * np.pi


def _size(name: str, value: object) -> tuple[int, int]:
    """Return ``value`` as (width, height) px, or raise SimError naming ``name``."""
    try:
        w, h = value
        ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (w, h))
    except (TypeError, ValueError):
        ok = False
    if not ok or not (16 <= w <= 1280 and 16 <= h <= 720):
        raise SimError(f"{name} must be (width, height) integers in 16..1280 x 16..720 px, got {value!r}")
    return int(w), int(h)


def _positive(name: str, value: object, allow_zero: bool = False) -> float:
    """Return ``value`` as a float > 0 (or >= 0), or raise SimError naming ``name``."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not ok or not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise SimError(f"{name} must be a finite number {'>=' if allow_zero else '>'} 0, got {value!r}")
    return float(value)


def _season(value: object) -> str | float | None:
    """Return ``value`` as a season (None, a SEASONS name or a foliage fraction), or raise SimError."""
    from rosebot.sim.world.plant_generator import SEASONS

    if value is None or (isinstance(value, str) and value in SEASONS):
        return value
    if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and 0.0 <= value <= 1.0:
        return float(value)
    raise SimError(f"season must be None, one of {sorted(SEASONS)} or a foliage fraction 0..1, got {value!r}")


def _box(low, high) -> spaces.Box:
    return spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32)


class RoseServoEnv(gym.Env):
    """Servo the cutter onto one target branch from the wrist pair and cut it (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(self, render_mode: str | None = None, *, image_size: tuple[int, int] = (128, 96),
                 depth: bool = False, target_mode: str = "oracle", target_noise_m: float = 0.005,
                 target_noise_rad: float = 0.05, season: str | float | None = None, env: str | None = None,
                 neighbours: bool = True, auto_close: bool = False, max_speed_m_s: float = 0.1,
                 max_rate_rad_s: float = 0.5, start_distance_m: tuple[float, float] = (0.20, 0.30),
                 contact_threshold_n: float = 5.0, ik_substeps: int = 5, render_size: tuple[int, int] = (320, 240),
                 images: bool = True, targets_per_bush: int = 1, plant_detail: str = "full",
                 reward_weights: dict | None = None) -> None:
        from rosebot.sim.episodes.episode import EPISODE_ENVIRONMENTS
        from rosebot.sim.world.environments import ENVIRONMENTS

        check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        check_choice("target_mode", target_mode, TARGET_MODES)
        check_choice("plant_detail", plant_detail, PLANT_DETAILS)
        if target_mode == "vision":
            raise SimError("target_mode='vision' is not available yet: the survey's vision estimate of a single "
                           "target is not wired into RoseServo-v0; use target_mode='oracle' (ground truth + noise)")
        for name, v in (("depth", depth), ("neighbours", neighbours), ("auto_close", auto_close), ("images", images)):
            if not isinstance(v, (bool, np.bool_)):
                raise SimError(f"{name} must be True or False, got {v!r}")
        if env is not None:
            check_choice("env", env, sorted(ENVIRONMENTS))
        self.image_size = _size("image_size", image_size)
        self.render_size = _size("render_size", render_size)
        self.target_noise_m = _positive("target_noise_m", target_noise_m, allow_zero=True)
        self.target_noise_rad = _positive("target_noise_rad", target_noise_rad, allow_zero=True)
        self.max_speed_m_s = _positive("max_speed_m_s", max_speed_m_s)
        self.max_rate_rad_s = _positive("max_rate_rad_s", max_rate_rad_s)
        self.contact_threshold_n = _positive("contact_threshold_n", contact_threshold_n, allow_zero=True)
        try:
            lo, hi = (float(x) for x in start_distance_m)
        except (TypeError, ValueError):
            lo = hi = float("nan")
        if not (0.05 <= lo <= hi <= 0.5):
            raise SimError(f"start_distance_m must be (min, max) m with 0.05 <= min <= max <= 0.5, got "
                           f"{start_distance_m!r}")
        self.start_distance_m = (lo, hi)
        steps = int(round(500 / CONTROL_HZ))
        if isinstance(ik_substeps, bool) or not isinstance(ik_substeps, (int, np.integer)) or ik_substeps < 1 \
                or steps % ik_substeps:
            raise SimError(f"ik_substeps must be a divisor of {steps} (physics steps a control step), got "
                           f"{ik_substeps!r}")
        self.ik_substeps = int(ik_substeps)
        if isinstance(targets_per_bush, bool) or not isinstance(targets_per_bush, (int, np.integer)) \
                or targets_per_bush < 1:
            raise SimError(f"targets_per_bush must be an integer >= 1, got {targets_per_bush!r}")
        self.targets_per_bush = int(targets_per_bush)
        self.reward_weights = reward_weights_of(DEFAULT_REWARD_WEIGHTS, reward_weights, REWARD_PARTS)
        self.render_mode = render_mode
        self.target_mode = target_mode
        self.depth = bool(depth)
        self.images = bool(images)
        if self.depth and not self.images:
            raise SimError("depth=True needs images=True (the depth image comes from the left camera's pass)")
        self.neighbours = bool(neighbours)
        self.plant_detail = plant_detail
        self.auto_close = bool(auto_close)
        self._settings = {"env": env, "season": _season(season)}
        self._gardens = EPISODE_ENVIRONMENTS

        w, h = self.image_size
        obs = {}
        if self.images:
            obs["left"] = spaces.Box(0, 255, (h, w, 3), dtype=np.uint8)
            obs["right"] = spaces.Box(0, 255, (h, w, 3), dtype=np.uint8)
        if self.depth:
            obs["depth"] = _box(np.zeros((h, w, 1)), np.full((h, w, 1), MAX_DEPTH_M))
        obs["joints"] = _box([-2 * np.pi] * 6 + [-_JOINT_V] * 6, [2 * np.pi] * 6 + [_JOINT_V] * 6)
        obs["target"] = _box([-_POINT_M] * 3 + [-1.0] * 3 + [0.0], [_POINT_M] * 3 + [1.0] * 3 + [0.1])
        obs["jaw"] = _box([-0.1, 0.0], [0.5, 1.0])
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (6 if self.auto_close else 7,), dtype=np.float32)

        self.robot = Robot()
        self.tool = Tool(self.robot.cutter.jaw_opening_m)
        from rosebot.control.frames import LEFT_CAMERA, RIGHT_CAMERA, arm_mjcf_path
        from rosebot.sim.render.renderer import camera_model

        arm = mujoco.MjModel.from_xml_path(str(arm_mjcf_path()))
        #: The wrist pair's calibration at ``image_size`` (pixels, m): what a policy may know of the cameras.
        self.camera = camera_model(arm, LEFT_CAMERA, RIGHT_CAMERA).scaled(*self.image_size)
        self._steps_per_action = steps
        self._scene: Scene | None = None
        self._view: WristView | None = None
        self._outside = None
        self._outside_version = -1
        self._over = True
        self._success = False
        self._bush_episodes, self._bush_version, self._bush_seed = 0, -1, -1

    # -- episodes ---------------------------------------------------------------------------------------------

    @property
    def scene(self) -> Scene | None:
        """Return the running episode's Scene (world frame), or None before the first reset."""
        return self._scene

    @property
    def start(self) -> ServoStart | None:
        """Return the running episode's target and start (world frame, rad), or None before the first reset."""
        return getattr(self, "_start", None)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Return (observation, info) of a new episode drawn from ``self.np_random`` (options: env, season)."""
        super().reset(seed=seed)
        options = dict(options or {})
        for k in options:
            check_choice("options key", k, RESET_OPTIONS)
        settings = {**self._settings, **options}
        if options.get("env") is not None:
            from rosebot.sim.world.environments import ENVIRONMENTS

            check_choice("options['env']", options["env"], sorted(ENVIRONMENTS))
        season = _season(settings["season"])
        if self._reusable(options):
            episode_seed = int(self.np_random.integers(0, 2**31 - 1))
            if self._begin_on_bush(episode_seed):
                return self._observation(), self._info()
        self._close_episode()
        for _ in range(MAX_BUSHES):
            episode_seed = int(self.np_random.integers(0, 2**31 - 1))
            garden = settings["env"] or self._gardens[int(self.np_random.integers(0, len(self._gardens)))]
            if self._begin(episode_seed, garden, season):
                break
        else:
            raise SimError(f"no bush of {MAX_BUSHES} drawn had a reachable rule cut: reset again")
        return self._observation(), self._info()

    def _reusable(self, options: dict) -> bool:
        """Return True when the next episode may take its target on the current bush (``targets_per_bush``)."""
        return (self._scene is not None and not options and self._bush_episodes < self.targets_per_bush
                and self._scene.version == self._bush_version)

    def _begin(self, episode_seed: int, garden: str, season) -> bool:
        """Return True after setting up the episode of ``episode_seed`` on a new bush (False: no reachable cut)."""
        seeds = run_seeds(episode_seed)
        skeleton, geometry, standoff, scene = servo_scene(seeds, garden, season, self.neighbours,
                                                          coarse=self.plant_detail == "coarse")
        T_wp = plant_pose(geometry.position, geometry.yaw)
        self._scene, self._skeleton, self._T_wp, self._garden = scene, skeleton, T_wp, garden
        self._bush_seed, self._bush_version, self._bush_episodes = episode_seed, scene.version, 0
        if not self._begin_on_bush(episode_seed):
            self._scene = None
            return False
        return True

    def _begin_on_bush(self, episode_seed: int) -> bool:
        """Return True after drawing the target and start of ``episode_seed`` on the current bush (False: none)."""
        from rosebot.sim.render.renderer import camera_model

        scene, skeleton, T_wp = self._scene, self._skeleton, self._T_wp
        mujoco.mj_resetData(scene.model, scene.data)
        mujoco.mj_forward(scene.model, scene.data)
        seeds = run_seeds(episode_seed)
        start = choose_start(scene, self.robot, skeleton, T_wp, self.tool, seeds.rng("cut_order"),
                             self.start_distance_m, camera_model(scene.model))
        if start is None:
            return False
        scene.set_arm(start.q_start)
        self._start = start
        self._episode_seed = episode_seed
        self._bush_episodes += 1
        self._season = skeleton.params.get("season")
        self._ctl = TrackingController(scene)
        self._watch = PhysicsWatch(scene)
        self._cutter = PlantCutter(scene, [skeleton], detach="remove")
        self._site = scene.model.site(ARM_PREFIX + CUT_SITE).id
        self._refresh_masks()
        self._q_ref = start.q_start.copy()
        self._qd_ref = np.zeros(6)
        self._closing = False
        self._over = False
        self._success = False
        self._steps = 0
        self._event = None
        aimed = skeleton.branch(start.cut.branch_id)
        self._aimed_points = np.asarray(aimed.points, dtype=float) @ T_wp[:3, :3].T + T_wp[:3, 3]
        self._aimed_radii = np.asarray(aimed.radii, dtype=float)
        self._target_s, _, _ = project_to_centreline(self._aimed_points, self._aimed_radii, start.cut.point)
        self._estimate = self._draw_estimate(seeds.rng("vision"))
        self._distance = self._pose_distance()
        self._beam = _BeamSensor(skeleton, T_wp, self.tool.jaw_opening_m) if self.auto_close else None
        return True

    def _draw_estimate(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
        """Return the survey's estimate of the target (world: point m, unit tangent, diameter m), drawn once."""
        cut = self._start.cut
        p = cut.point + rng.normal(0.0, self.target_noise_m, 3)
        t = np.asarray(cut.normal, dtype=float)
        axis = np.cross(t, rng.normal(size=3))
        if np.linalg.norm(axis) > 1e-9 and self.target_noise_rad > 0:
            import pinocchio as pin

            t = pin.exp3(axis / np.linalg.norm(axis) * rng.normal(0.0, self.target_noise_rad)) @ t
        diameter = float(np.clip(cut.diameter_m * (1.0 + rng.normal(0.0, 0.1)), 0.5e-3, 0.1))
        return p, t / np.linalg.norm(t), diameter

    def _refresh_masks(self) -> None:
        """Return None; re-read which geoms are the robot's and the wood's (after a recompile)."""
        m = self._scene.model
        self._robot_mask = robot_geoms(m)
        self._wood_mask = wood_geoms(m)
        self._mask_model = m

    # -- stepping ---------------------------------------------------------------------------------------------

    def step(self, action):
        """Return (observation, reward, terminated, truncated, info) after holding the twist ``action`` for 0.1 s."""
        if self._scene is None:
            raise SimError("call reset() before step()")
        if self._over:
            raise SimError("the episode is over: call reset()")
        a = self._action(action)
        twist = np.concatenate([a[:3] * self.max_speed_m_s, a[3:6] * self.max_rate_rad_s])
        if not self.auto_close and a[6] > 0:
            self._closing = True
        contact, instability = self._advance(twist)
        self._steps += 1
        w = self.reward_weights
        parts = dict.fromkeys(REWARD_PARTS, 0.0)
        distance = self._pose_distance()
        parts["progress"] = w["progress"] * (self._distance - distance) + 0.0
        self._distance = distance
        parts["contact"] = w["contact"] * contact["excess_n"] + 0.0
        parts["time"] = w["time"]
        success = False
        if self._event is not None:
            success = self._judge()["success"]
            parts["cut" if success else "wrong_cut"] = w["cut" if success else "wrong_cut"]
        if instability is not None:
            parts["instability"] = w["instability"]
        terminated = self._event is not None or instability is not None
        self._over = terminated
        self._success = success
        reward = 0.0
        for k in REWARD_PARTS:
            reward += parts[k]
        info = self._info()
        info.update(reward_parts=parts, contact_force_n=contact["max_n"], instability=instability or "")
        return self._observation(), float(reward), bool(terminated), False, info

    def _action(self, action) -> np.ndarray:
        """Return the action as floats, or raise SimError when it is not in the action space."""
        n = self.action_space.shape[0]
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1.0):
            raise SimError(f"action must be {n} finite numbers in [-1, 1] (the action space {self.action_space}), "
                           f"got {action!r}")
        return a

    def _advance(self, twist: np.ndarray) -> tuple[dict, str | None]:
        """Return (contact forces {excess_n, max_n}, instability or None) after tracking ``twist`` for one step."""
        scene, robot, ctl = self._scene, self.robot, self._ctl
        jaw_open, jaw_closed = robot.cutter.jaw_open_rad, robot.cutter.jaw_closed_rad
        dt = float(scene.model.opt.timestep)
        per = self._steps_per_action // self.ik_substeps
        n_events = len(self._cutter.events)
        excess, peak, instability, done, stop = 0.0, 0.0, None, 0, False
        ramp = min(RAMP_STEPS, per)
        for _ in range(self.ik_substeps):
            qd_start = self._qd_ref
            qd_new = twist_to_qd(robot, self._q_ref, twist, per * dt, options=_IK).qd
            for k in range(per):
                qd = qd_new if k + 1 >= ramp else qd_start + (qd_new - qd_start) * ((k + 1) / ramp)
                qdd = (qd - self._qd_ref) / dt
                m, d = scene.model, scene.data
                q_meas = d.qpos[ctl.qadr]
                self._q_ref = q_meas + np.clip(self._q_ref - q_meas, -MAX_LEAD_RAD, MAX_LEAD_RAD)
                mujoco.mj_step1(m, d)
                ctl.apply(self._q_ref, qd, qdd, jaw_closed if self._closing else jaw_open)
                mujoco.mj_step2(m, d)
                self._q_ref = self._q_ref + qd * dt
                self._qd_ref = qd
                done += 1
                instability = self._watch.check_step()
                if instability is None:
                    force = self._wood_force()
                    excess += min(max(0.0, force - self.contact_threshold_n), CONTACT_CAP_N)
                    peak = max(peak, force)
                    if self._closing:  # the cutter acts when the jaws reach their closed angle: only once closing
                        self._cutter(scene, float(scene.data.time))
                        instability = self._watch.check_hooks()
                if instability is not None:
                    stop = True
                    break
                if scene.model is not ctl.model:
                    ctl.refresh()
                if len(self._cutter.events) > n_events:
                    self._event = self._cutter.events[n_events]
                    stop = True
                    break
                if self._beam is not None and not self._closing and self._beam(scene.data.site_xpos[self._site]):
                    self._closing = True
            if stop:
                break
        if scene.model is not self._mask_model:
            self._refresh_masks()
        return {"excess_n": excess / max(done, 1), "max_n": peak}, instability

    def _wood_force(self) -> float:
        """Return the total normal force (N) of the contacts between the robot and the wood now."""
        m, d = self._scene.model, self._scene.data
        if d.ncon == 0 or m is not self._mask_model:
            return 0.0
        g1, g2 = d.contact.geom1[:d.ncon], d.contact.geom2[:d.ncon]
        rob, wood = self._robot_mask, self._wood_mask
        hits = np.flatnonzero((rob[g1] & wood[g2]) | (rob[g2] & wood[g1]))
        if hits.size == 0:
            return 0.0
        f = np.zeros(6)
        total = 0.0
        for i in hits:
            mujoco.mj_contactForce(m, d, int(i), f)
            total += abs(float(f[0]))
        return total

    def _pose_distance(self) -> float:
        """Return the jaws' pose distance to the true target: metres to the point + ANGLE_WEIGHT_M x hinge angle."""
        d = self._scene.data
        p = d.site_xpos[self._site]
        y = d.site_xmat[self._site].reshape(3, 3)[:, 1]
        cut = self._start.cut
        angle = float(np.arccos(np.clip(abs(float(np.dot(y, cut.normal))), 0.0, 1.0)))
        return float(np.linalg.norm(p - cut.point)) + ANGLE_WEIGHT_M * angle

    def _judge(self) -> dict:
        """Return what the closing did to the target: {success, outcome, branch_id, lateral_m, along_m}."""
        e = self._event
        out = {"success": False, "outcome": e.outcome, "branch_id": -1 if e.branch_id is None else int(e.branch_id),
               "lateral_m": -1.0 if e.lateral_m is None else float(e.lateral_m), "along_m": -1.0}
        if e.branch_id is None or int(e.branch_id) != self._start.cut.branch_id:
            return out
        s, _, _ = project_to_centreline(self._aimed_points, self._aimed_radii, e.jaw_centre)
        along = s - self._target_s
        out["along_m"] = float(along)
        lo, hi = self._start.cut.window_m
        out["success"] = bool(e.outcome == "severed" and lo - ALONG_TOLERANCE_M <= along <= hi + ALONG_TOLERANCE_M)
        return out

    # -- what the agent sees ----------------------------------------------------------------------------------

    def _observation(self) -> dict:
        """Return the observation now (see the module docstring), every value inside the observation space."""
        from rosebot.sim.render.renderer import camera_pose

        scene, space = self._scene, self.observation_space
        obs = {}
        if self.images:
            if self._view is None or self._view.version != scene.version:
                if self._view is not None:
                    self._view.close()
                self._view = WristView(scene, *self.image_size, depth=self.depth)
            obs["left"], obs["right"], z = self._view.pair()
        d = scene.data
        T_wc = camera_pose(d)
        p, t, diameter = self._estimate
        R = T_wc[:3, :3].T
        target = np.concatenate([R @ (p - T_wc[:3, 3]), R @ t, [diameter]])
        joints = np.concatenate([d.qpos[self._ctl.qadr], d.qvel[self._ctl.dadr]])
        jaw = np.array([d.qpos[scene.jaw_qpos_adr], 1.0 if self._closing else 0.0])

        def clip(name: str, v: np.ndarray) -> np.ndarray:
            return np.clip(v, space[name].low, space[name].high).astype(np.float32)

        if self.depth:
            obs["depth"] = clip("depth", np.nan_to_num(z, posinf=MAX_DEPTH_M)[..., None])
        obs.update(joints=clip("joints", joints), target=clip("target", target), jaw=clip("jaw", jaw))
        return obs

    def _info(self) -> dict:
        """Return the info of the step (or reset): success, the target, where the jaws are, the closing's verdict."""
        d = self._scene.data
        cut = self._start.cut
        info = {"is_success": bool(self._success) and self._over,
                "episode_seed": self._episode_seed, "bush_seed": self._bush_seed, "env": self._garden,
                "season": str(self._season),
                "target_branch_id": int(cut.branch_id), "target_rule": cut.rule,
                "target_diameter_m": float(cut.diameter_m),
                "distance_m": float(np.linalg.norm(d.site_xpos[self._site] - cut.point)),
                "sim_time_s": float(d.time), "jaw_closing": bool(self._closing)}
        if self._event is not None:
            info["cut"] = self._judge()
        return info

    # -- rendering and closing -------------------------------------------------------------------------------

    def render(self):
        """Return the outside view of the jaws and the target (``render_size`` RGB uint8) in rgb_array mode."""
        if self.render_mode != "rgb_array":
            return None
        w, h = self.render_size
        if self._scene is None:
            return np.zeros((h, w, 3), dtype=np.uint8)
        from rosebot.sim.render.renderer import Renderer

        scene = self._scene
        if self._outside is None or self._outside_version != scene.version:
            self._close_outside()
            self._outside = Renderer(scene, width=w, height=h, shadows=False)
            self._outside_version = scene.version
        d = scene.data
        jaw = d.site_xpos[self._site]
        lookat = 0.5 * (jaw + self._start.cut.point)
        a = self._start.approach
        side = np.array([-a[1], a[0], 0.0])
        side /= max(float(np.linalg.norm(side)), 1e-9)
        if np.dot(side, d.body(ARM_PREFIX + "forearm_link").xpos - lookat) > 0:
            side = -side  # beside the approach, on the side away from the elbow (which would hide the jaws)
        azimuth = float(np.rad2deg(np.arctan2(-side[1], -side[0])))
        return self._outside.view(lookat=tuple(lookat), distance=VIEW_DISTANCE_M, azimuth=azimuth,
                                  elevation=VIEW_ELEVATION_DEG)

    def _close_outside(self) -> None:
        if self._outside is not None:
            self._outside.close()
            self._outside = None

    def _close_episode(self) -> None:
        """Return None; free the running episode's renderers."""
        self._close_outside()
        if self._view is not None:
            self._view.close()
            self._view = None
        self._scene = None

    def close(self) -> None:
        """Return None; free the renderers (safe to call more than once)."""
        self._close_episode()
        super().close()


#: The state keys of the observation, in the order :class:`ServoStateObservation` concatenates them.
STATE_KEYS = ("joints", "target", "jaw")


class ServoStateObservation(gym.ObservationWrapper):
    """RoseServo-v0 seen through its state only: joints (12), target (7) and jaw (2) in one float32 Box (21,).

    Make the env with ``images=False`` too, so that nothing is rendered for it.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or any(k not in space.spaces for k in STATE_KEYS):
            raise SimError(f"env must have a Dict observation with the keys {STATE_KEYS}, got {space}")
        self.observation_space = spaces.Box(np.concatenate([space[k].low for k in STATE_KEYS]),
                                            np.concatenate([space[k].high for k in STATE_KEYS]), dtype=np.float32)

    def observation(self, observation: dict) -> np.ndarray:
        """Return the state keys of ``observation`` concatenated (float32; units as in the Dict)."""
        return np.concatenate([observation[k] for k in STATE_KEYS]).astype(np.float32)


class _BeamSensor:
    """Whether a branch's whole cross-section lies in the jaw opening at a point (world): auto_close's trigger."""

    def __init__(self, skeleton: PlantSkeleton, T_wp: np.ndarray, opening_m: float) -> None:
        from rosebot.sim.world.plant_skeleton import DETACHED

        a, b, ra, rb = [], [], [], []
        for br in skeleton.branches:
            if br.parent == DETACHED or len(br.points) < 2:
                continue
            P = np.asarray(br.points, dtype=float) @ T_wp[:3, :3].T + T_wp[:3, 3]
            r = np.asarray(br.radii, dtype=float)
            a.append(P[:-1])
            b.append(P[1:])
            ra.append(r[:-1])
            rb.append(r[1:])
        self.a, self.b = np.concatenate(a), np.concatenate(b)
        self.ra, self.rb = np.concatenate(ra), np.concatenate(rb)
        self.ab = self.b - self.a
        self.L2 = np.maximum(np.einsum("ij,ij->i", self.ab, self.ab), 1e-18)
        self.opening = float(opening_m)

    def __call__(self, p: np.ndarray) -> bool:
        """Return True when some centreline passes within (opening - diameter) / 2 of ``p`` (world, m)."""
        t = np.clip(np.einsum("ij,ij->i", p - self.a, self.ab) / self.L2, 0.0, 1.0)
        dist = np.linalg.norm(self.a + t[:, None] * self.ab - p, axis=1)
        r = self.ra + t * (self.rb - self.ra)
        return bool(np.any(dist <= 0.5 * self.opening - r))
