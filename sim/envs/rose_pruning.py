"""``rosebot/RosePruning-v0``: the pruning episode as a Gymnasium environment (one step = one cut, or stop).

Each ``reset`` starts a new :class:`rosebot.sim.episodes.episode.Episode` (a new bush, garden, stand-off and
light, all drawn from ``self.np_random``); with vision the survey runs inside ``reset``. Each ``step`` asks
the control stack for one cut, which it plans, executes at 500 Hz and judges against the ground truth, then
the plant model is updated and the rules choose again.

**Observation** (a ``Dict``; every value is clipped into its bounds):

* ``left``, ``right``: the wrist stereo pair now, ``(h, w, 3)`` uint8, ``image_size`` = (w, h) px.
* ``joints``: the six arm joint angles (rad, measured), float32 in [-2 pi, 2 pi].
* ``camera``: fx, fy, cx, cy (px, of the observed image size), baseline (m), then the left optical frame's 4x4
  pose in the world (row-major, m): 21 float32.
* ``candidates``: ``(max_candidates * 13,)`` float32, flat (a 1-D vector, as Stable-Baselines3's policies take
  it): candidate ``k``'s 13 fields are ``[13 k, 13 k + 13)``, in ``CANDIDATE_FIELDS`` order
  (:func:`candidate_rows` gives the ``(max_candidates, 13)`` table). The cuts the rules want now on the plant
  model, in their order, **in the left camera's optical frame of this observation** (x right, y down, z forward;
  m): point x y z, normal (branch tangent) x y z, preferred approach x y z (zeros when none), diameter (m),
  lateral tolerance (m, (jaw opening - diameter) / 2), window before / after (m along the branch). Rows past the
  number of candidates are zeros.
* ``candidate_mask``: ``MultiBinary(max_candidates)`` (int8 0 / 1), 1 for a valid row.

**Action.** ``action_mode="discrete"``: ``Discrete(max_candidates + 1)``; ``i < max_candidates`` cuts
candidate ``i``, a masked-out ``i`` costs ``invalid_action`` and nothing happens; ``max_candidates`` stops
(terminates). ``info["action_mask"]`` (int8, ``max_candidates + 1``) marks the valid actions, and
:meth:`RosePruningEnv.action_masks` returns them as bools (what sb3-contrib's ``MaskablePPO`` calls).
``action_mode="continuous"``: ``Box(-1, 1, (5,))`` in the camera frame of the last observation: the cut
point, ``a[0:3]`` mapped linearly onto ``CUT_REGION_M`` (x -0.4..0.4, y -0.3..0.6, z 0.15..0.9 m: where the
rules' candidates lie, seen from the home pose and after cuts), and the approach direction tilted from the
optical axis by up to 45 deg (``a[3]`` toward +x, ``a[4]`` toward +y). The cut is on the
plant-model branch whose centreline passes within 3 cm of the point (its id, tangent and diameter), else on
branch -1 with a vertical tangent made square to the approach, 5 mm thick; the point is not moved. There is no stop:
the episode ends after ``max_cuts`` cuts. An action outside the action space (out of range, of another shape
or not numbers) raises SimError (a ValueError) naming ``action`` and the space; nothing is clipped.

**Reward**: the sum of ``info["reward_parts"]`` (the six keys of ``REWARD_PARTS``, in that order; default weights):
``within_tolerance`` (+1: the cut severed the aimed ground-truth branch within tolerance), ``rule_agreement``
(+0.5: an attempted cut matches one the same rules want on the ground truth as it stands before the cut: the
same branch within ``plant_models.MATCH_ALONG_M``, 3 cm), ``collision`` (-0.5: the arm or tool touched
anything but the aimed branch), ``time`` (-0.01 per simulated second the step took), ``not_attempted`` (-0.1:
no plan reached the cut), ``invalid_action`` (-0.1: a masked-out candidate). ``info["is_success"]``: at least
one cut attempted, every attempted cut within tolerance, and no physics instability (meaningful at the last
step).

**Rendering.** A step is a whole cut (seconds of simulated time, how many varies), so no frame rate makes one
frame a step a real-time video. ``render_mode="rgb_array"``: ``render()`` returns the outside view now, one frame
a step; ``metadata["render_fps"]`` is 1, so ``RecordVideo`` shows each step (cut) for a second: a slideshow of
cuts by design. ``render_mode="rgb_array_list"``: the step's execution renders the outside view at
``FRAMES_PER_SIM_S`` (25) frames a simulated second (the first at reset); ``render()`` returns the frames since
the last ``render()`` or reset (and forgets them), and this env's ``metadata["render_fps"]`` is 25, so
``imageio.mimsave(path, frames, fps=env.metadata["render_fps"])`` writes a real-time video.

**Wood.** ``wood="rigid"`` (the default) or ``"compliant"``: the bush's wood as
:class:`rosebot.sim.episodes.episode.EpisodeConfig` ``wood`` builds it; with compliant wood the arm may push thin
twigs aside, and ``info["outcome"]`` gains ``contact_force_n`` (N) and ``max_deflection_m`` (m) of the step's
cut (-1.0 with rigid wood).

**Processes.** The envs render with :class:`rosebot.sim.render.renderer.Renderer`, which is fork-safe: a vector
env's workers forked after the parent rendered (Gymnasium's default context) open their own EGL display.

**Episode end**: terminated on stop, when the episode is done (``max_cuts`` cuts tried, ``max_sim_s`` spent or
a physics instability) or, in discrete mode, when the rules want no more cuts; the registered TimeLimit
truncates after ``MAX_EPISODE_STEPS`` steps.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rosebot.control.accuracy import project_to_centreline
from rosebot.pruning import Cut, run_rule_set
from rosebot.sim.envs.rewards import reward_weights as reward_weights_of
from rosebot.sim.episodes.episode import EPISODE_ENVIRONMENTS, Episode, EpisodeConfig
from rosebot.sim.episodes.observers import EpisodeObserver
from rosebot.sim.episodes.plant_models import rule_agreement
from rosebot.sim.errors import SimError, check_choice
from rosebot.sim.world.plant_skeleton import DETACHED
from rosebot.sim.world.scene import WOOD_MODES

__all__ = ["ACTION_MODES", "CAMERA_FIELDS", "CANDIDATE_FIELDS", "CUT_REGION_M", "DEFAULT_REWARD_WEIGHTS",
           "FRAMES_PER_SIM_S", "REWARD_PARTS", "RosePruningEnv", "candidate_rows"]

ACTION_MODES = ("discrete", "continuous")
#: The fields of each candidate in ``obs["candidates"]`` (camera frame of the observation; m, unit vectors).
CANDIDATE_FIELDS = ("x", "y", "z", "normal_x", "normal_y", "normal_z", "approach_x", "approach_y", "approach_z",
                    "diameter_m", "tolerance_m", "window_before_m", "window_after_m")
#: The entries of ``obs["camera"]``: intrinsics (px), baseline (m), then T_world_left row-major (m).
CAMERA_FIELDS = ("fx", "fy", "cx", "cy", "baseline") + tuple(f"T{i}{j}" for i in range(4) for j in range(4))
#: The named parts of the reward, in the order they are summed.
REWARD_PARTS = ("within_tolerance", "rule_agreement", "collision", "time", "not_attempted", "invalid_action")
#: Each part's weight: per event, except ``time`` (per simulated second).
DEFAULT_REWARD_WEIGHTS = {"within_tolerance": 1.0, "rule_agreement": 0.5, "collision": -0.5, "time": -0.01,
                          "not_attempted": -0.1, "invalid_action": -0.1}
#: Options ``reset`` accepts (each overrides the constructor's value for that episode).
RESET_OPTIONS = ("env", "oracle_vision", "rules")

#: The wrist camera's own image size (px): the largest observation.
CAMERA_SIZE = (720, 480)
#: The continuous action's cut-point region in the camera frame (m): x, y, z ranges; the approach tilt (rad).
#: (Measured: 99 % of the oracle rules' candidates of seeds 0-3, at reset and after one or two cuts, lie in it.)
CUT_REGION_M = ((-0.4, 0.4), (-0.3, 0.6), (0.15, 0.9))
MAX_TILT_RAD = np.deg2rad(45.0)
#: A continuous cut belongs to the plant-model branch whose centreline passes this near its point (m) ...
NEAREST_BRANCH_M = 0.03
#: ... else to branch -1, this thick (m).
UNKNOWN_DIAMETER_M = 0.005
#: The outside view of ``render()``: distance (m), azimuth and elevation (deg), the bush at this height (m).
VIEW = {"distance": 1.5, "azimuth": 125.0, "elevation": -18.0}
VIEW_HEIGHT_M = 0.35
#: Frames a simulated second of ``render_mode="rgb_array_list"`` (its ``render_fps``); ``"rgb_array"``: one a step.
FRAMES_PER_SIM_S = 25

_POINT_M, _DIAMETER_M, _WINDOW_M = 5.0, 0.1, 2.0


def _size(name: str, value: object, limit: tuple[int, int]) -> tuple[int, int]:
    """Return ``value`` as (width, height) px, or raise SimError naming ``name``."""
    try:
        w, h = value
        ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (w, h))
    except (TypeError, ValueError):
        ok = False
    if not ok or not (16 <= w <= limit[0] and 16 <= h <= limit[1]):
        raise SimError(f"{name} must be (width, height) integers in 16..{limit[0]} x 16..{limit[1]} px, got {value!r}")
    return int(w), int(h)


def _box(low, high) -> spaces.Box:
    return spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32)


def candidate_rows(candidates) -> np.ndarray:
    """Return ``obs["candidates"]`` (flat, or a batch ``(..., max_candidates * 13)``) as ``(..., max_candidates, 13)``.

    Each row is one candidate's ``CANDIDATE_FIELDS`` (camera frame of its observation; m); a view, not a copy.
    """
    a = np.asarray(candidates)
    n = len(CANDIDATE_FIELDS)
    if a.ndim < 1 or a.shape[-1] % n:
        raise SimError(f"candidates must end in a multiple of {n} values (max_candidates * {n}), got shape {a.shape}")
    return a.reshape(*a.shape[:-1], a.shape[-1] // n, n)


class _FrameHook(EpisodeObserver):
    """A step hook that renders the env's outside view at FRAMES_PER_SIM_S of the scene's sim time."""

    def __init__(self, env: RosePruningEnv) -> None:
        self.env = env
        self.frames: list[np.ndarray] = []
        self._due_from = 0  # index of the next frame due (frame i at sim time i / FRAMES_PER_SIM_S)

    def __call__(self, scene, t: float) -> None:
        """Return None; append the frames due by the scene's sim time (the same image when the clock jumped)."""
        due = self._index(scene) + 1 - self._due_from
        if due > 0:
            img = self.env._outside_view()
            self.frames.extend([img] * due)
            self._due_from += due

    def start(self, scene) -> None:
        """Return None; at the end of a reset, make sure the frames begin with the state now (sim time s)."""
        if not self.frames:
            self.frames.append(self.env._outside_view())
        self._due_from = self._index(scene) + 1

    @staticmethod
    def _index(scene) -> int:
        """Return the index of the frame whose time the scene's sim clock has reached (frame i at i / 25 s)."""
        return int(np.floor(float(scene.data.time) * FRAMES_PER_SIM_S + 1e-6))


class RosePruningEnv(gym.Env):
    """The pruning episode as a Gymnasium env: observe the wrist pair and candidates, choose a cut (see module)."""

    #: ``render_fps`` 1: ``rgb_array`` renders one frame a step (a cut); an ``rgb_array_list`` env's is 25.
    metadata = {"render_modes": ["rgb_array", "rgb_array_list"], "render_fps": 1}

    def __init__(self, render_mode: str | None = None, *, action_mode: str = "discrete", oracle_vision: bool = False,
                 env: str | None = None, rules: str | None = None, max_cuts: int = 4, survey_views: int = 3,
                 max_base_moves: int = 3, max_candidates: int = 8, image_size: tuple[int, int] = (180, 120),
                 render_size: tuple[int, int] = (432, 288), reward_weights: dict | None = None,
                 wood: str = "rigid") -> None:
        check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        check_choice("wood", wood, WOOD_MODES)
        check_choice("action_mode", action_mode, ACTION_MODES)
        if not isinstance(oracle_vision, (bool, np.bool_)):
            raise SimError(f"oracle_vision must be True or False, got {oracle_vision!r}")
        if isinstance(max_candidates, bool) or not isinstance(max_candidates, (int, np.integer)) \
                or not 1 <= max_candidates <= 64:
            raise SimError(f"max_candidates must be an integer in 1..64, got {max_candidates!r}")
        self.image_size = _size("image_size", image_size, CAMERA_SIZE)
        self.render_size = _size("render_size", render_size, CAMERA_SIZE)
        self.reward_weights = reward_weights_of(DEFAULT_REWARD_WEIGHTS, reward_weights, REWARD_PARTS)
        self.render_mode = render_mode
        if render_mode == "rgb_array_list":
            self.metadata = {**type(self).metadata, "render_fps": FRAMES_PER_SIM_S}
        self.action_mode = action_mode
        self.max_candidates = int(max_candidates)
        self._settings = {"oracle_vision": bool(oracle_vision), "env": env, "rules": rules}
        self._budgets = {"max_cuts": max_cuts, "survey_views": survey_views, "max_base_moves": max_base_moves,
                         "wood": wood}
        self._config(0, self._settings)  # the budgets, garden and rule file are checked here (SimError)

        w, h = self.image_size
        image = spaces.Box(0, 255, (h, w, 3), dtype=np.uint8)
        big = float(CAMERA_SIZE[0]) * 20
        pose = 10.0 * np.ones(16)
        self.observation_space = spaces.Dict({
            "left": image,
            "right": spaces.Box(0, 255, (h, w, 3), dtype=np.uint8),
            "joints": _box(-2 * np.pi * np.ones(6), 2 * np.pi * np.ones(6)),
            "camera": _box([0.0, 0.0, -big, -big, 0.0, *-pose], [big, big, big, big, 1.0, *pose]),
            "candidates": _box(np.tile([-_POINT_M] * 3 + [-1.0] * 6 + [0.0, -_DIAMETER_M, -_WINDOW_M, -_WINDOW_M],
                                       self.max_candidates),
                               np.tile([_POINT_M] * 3 + [1.0] * 6 + [_DIAMETER_M, _DIAMETER_M, _WINDOW_M, _WINDOW_M],
                                       self.max_candidates)),
            "candidate_mask": spaces.MultiBinary(self.max_candidates),
        })
        if action_mode == "discrete":
            self.action_space = spaces.Discrete(self.max_candidates + 1)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (5,), dtype=np.float32)
        self._episode: Episode | None = None
        self._episode_seed = -1
        self._T_wc = np.eye(4)
        self._over = False
        self._view = None
        self._view_key: tuple | None = None
        self._frames: _FrameHook | None = None

    # -- episodes ---------------------------------------------------------------------------------------------

    def _config(self, seed: int, settings: dict) -> EpisodeConfig:
        """Return the EpisodeConfig of an episode with integer ``seed`` (SimError on a bad setting)."""
        return EpisodeConfig(seed=seed, rules=settings["rules"], env=settings["env"],
                             oracle_vision=bool(settings["oracle_vision"]), video=False, **self._budgets)

    @property
    def episode(self) -> Episode | None:
        """Return the running Episode (world frame, m, s), or None before the first reset."""
        return self._episode

    @property
    def candidates(self) -> list[Cut]:
        """Return the cuts the rules want now (world frame), the rows of ``obs["candidates"]`` first."""
        return list(self._episode.candidates) if self._episode is not None and not self._episode.done else []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Return (observation, info) of a new episode drawn from ``self.np_random`` (``options``: env, rules...)."""
        super().reset(seed=seed)
        options = dict(options or {})
        for k in options:
            check_choice("options key", k, RESET_OPTIONS)
        episode_seed = int(self.np_random.integers(0, 2**31 - 1))
        garden = EPISODE_ENVIRONMENTS[int(self.np_random.integers(0, len(EPISODE_ENVIRONMENTS)))]
        settings = {**self._settings, **options}
        if not isinstance(settings["oracle_vision"], (bool, np.bool_)):
            raise SimError(f"options['oracle_vision'] must be True or False, got {settings['oracle_vision']!r}")
        settings["env"] = settings["env"] or garden
        config = self._config(episode_seed, settings)
        self._close_episode()
        self._frames = _FrameHook(self) if self.render_mode == "rgb_array_list" else None
        self._episode = Episode(config, None, log=lambda *_: None, observers=[self._frames] if self._frames else ())
        self._episode_seed = episode_seed
        self._over = False
        self._episode.begin()
        obs = self._observation()
        if self._frames is not None:
            self._frames.start(self._episode.state.scene)
        return obs, self._info(None, None)

    def step(self, action):
        """Return (observation, reward, terminated, truncated, info) after the cut ``action`` asks for (or stop)."""
        ep = self._episode
        if ep is None:
            raise SimError("call reset() before step()")
        if self._over:
            raise SimError("the episode is over: call reset()")
        a = self._discrete(action) if self.action_mode == "discrete" else self._continuous(action)
        parts = dict.fromkeys(REWARD_PARTS, 0.0)
        outcome, agree = None, False
        if ep.done or (self.action_mode == "discrete" and not ep.candidates):
            terminated = True  # nothing left to do: this step only ends the episode
        elif self.action_mode == "discrete":
            if a == self.max_candidates:
                terminated = True
            elif a >= min(len(ep.candidates), self.max_candidates):
                parts["invalid_action"] = self.reward_weights["invalid_action"]
                terminated = False
            else:
                outcome, agree = self._cut(ep.candidates[a], parts)
                terminated = ep.done or not ep.candidates
        else:
            outcome, agree = self._cut(self._continuous_cut(a), parts)
            terminated = ep.done
        obs = self._observation()
        reward = 0.0
        for k in REWARD_PARTS:
            reward += parts[k]
        info = self._info(parts, (outcome, agree))
        if terminated:
            self._over = True
            report = ep.finish()
            s = report.summary
            info["report"] = {"cuts_attempted": int(s.cuts_attempted), "cuts_within_tolerance":
                              int(s.cuts_within_tolerance), "rule_precision": float(s.rule_precision),
                              "rule_recall": float(s.rule_recall), "collisions": int(s.collisions),
                              "sim_s": float(s.sim_s), "problems": len(report.problems)}
        return obs, float(reward), bool(terminated), False, info

    def action_masks(self) -> np.ndarray:
        """Return the valid discrete actions now: ``(max_candidates + 1,)`` bool, the last (stop) always True.

        The mask sb3-contrib's ``MaskablePPO`` asks for (``info["action_mask"]`` as bools); discrete mode only.
        """
        if self.action_mode != "discrete":
            raise SimError("action_masks() is for action_mode='discrete' (the continuous action has no mask)")
        if self._episode is None:
            raise SimError("call reset() before action_masks()")
        mask = np.zeros(self.max_candidates + 1, dtype=bool)
        mask[:min(len(self.candidates), self.max_candidates)] = True
        mask[-1] = True
        return mask

    def _discrete(self, action) -> int:
        """Return the discrete action as an int, or raise SimError when it is not one of the action space."""
        a = np.asarray(action)
        if a.shape != () or not np.issubdtype(a.dtype, np.integer) or not 0 <= int(a) <= self.max_candidates:
            raise SimError(f"action must be an integer in 0..{self.max_candidates} (the action space "
                           f"{self.action_space}), got {action!r}")
        return int(a)

    def _cut(self, cut: Cut, parts: dict) -> tuple:
        """Return (CutOutcome, rule agreement) of trying ``cut`` (world); add its reward parts to ``parts``."""
        ep = self._episode
        w = self.reward_weights
        agree = self._agrees(cut)
        t0 = float(ep.state.scene.data.time)
        outcome = ep.cut(cut)
        dt = float(ep.state.scene.data.time) - t0
        parts["within_tolerance"] = w["within_tolerance"] if outcome.within_tolerance else 0.0
        parts["rule_agreement"] = w["rule_agreement"] if (agree and outcome.attempted) else 0.0
        parts["collision"] = w["collision"] if outcome.collisions else 0.0
        parts["time"] = w["time"] * dt + 0.0  # + 0.0: no -0.0 when no time passed
        parts["not_attempted"] = 0.0 if outcome.attempted else w["not_attempted"]
        return outcome, agree

    def _agrees(self, cut: Cut) -> bool:
        """Return True when ``cut`` (world) is one the rules want on the ground truth now (MATCH_ALONG_M)."""
        st = self._episode.state
        skeleton = st.cutter.skeletons[0]
        truth = [c.transformed(st.T_wp, "world") for c in run_rule_set(st.rule_set, skeleton, st.tool).cuts]
        return rule_agreement([cut], truth, skeleton, st.T_wp)["matched"] > 0

    def _continuous(self, action) -> np.ndarray:
        """Return the continuous action as 5 floats, or raise SimError when it is not in the action space."""
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != (5,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1.0):
            raise SimError(f"action must be 5 finite numbers in [-1, 1] (the action space {self.action_space}), "
                           f"got {action!r}")
        return a

    def _continuous_cut(self, a: np.ndarray) -> Cut:
        """Return the world-frame Cut a continuous action ``a`` (5 values in [-1, 1], camera frame) asks for."""
        lo, hi = np.array(CUT_REGION_M).T
        p_c = 0.5 * (lo + hi) + 0.5 * (hi - lo) * a[:3]
        d_c = np.array([np.tan(MAX_TILT_RAD * a[3]), np.tan(MAX_TILT_RAD * a[4]), 1.0])
        R, t = self._T_wc[:3, :3], self._T_wc[:3, 3]
        point = R @ p_c + t
        approach = R @ (d_c / np.linalg.norm(d_c))
        branch_id, tangent, diameter, s = self._nearest_branch(point)
        if tangent is None:  # no branch there: a vertical one, made square to the approach
            tangent = np.array([0.0, 0.0, 1.0]) - approach[2] * approach
            if np.linalg.norm(tangent) < 0.2:
                tangent = R[:, 0]
        normal = tangent / np.linalg.norm(tangent)
        across = approach - np.dot(approach, normal) * normal
        appr = across / np.linalg.norm(across) if np.linalg.norm(across) > 0.1 else None
        return Cut(branch_id, point, normal, diameter, "agent", "the agent's continuous action", "world", s, appr)

    def _nearest_branch(self, point: np.ndarray) -> tuple:
        """Return (id, unit tangent, diameter m, arc length m) of the plant-model branch nearest ``point`` (world).

        Only a branch within NEAREST_BRANCH_M counts; else (-1, None, UNKNOWN_DIAMETER_M, 0.0).
        """
        st = self._episode.state
        if st.config.oracle_vision:
            model, T = st.cutter.skeletons[0], st.T_wp
        else:
            model, T = st.model, np.eye(4)
        best = (-1, None, UNKNOWN_DIAMETER_M, 0.0)
        if model is None:
            return best
        nearest = NEAREST_BRANCH_M
        for b in model.branches:
            if getattr(b, "parent", None) == DETACHED:
                continue
            pts = np.asarray(b.points, dtype=float) @ T[:3, :3].T + T[:3, 3]
            if len(pts) < 2:
                continue
            radii = np.nan_to_num(np.asarray(b.radii, dtype=float), nan=UNKNOWN_DIAMETER_M / 2)
            s, dist, r = project_to_centreline(pts, np.maximum(radii, 1e-4), point)
            if dist >= nearest:
                continue
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
            i = int(np.clip(np.searchsorted(arc, s) - 1, 0, len(pts) - 2))
            tangent = pts[i + 1] - pts[i]
            if np.linalg.norm(tangent) < 1e-9:
                continue
            nearest = dist
            best = (int(b.id), tangent / np.linalg.norm(tangent), max(2.0 * r, 1e-3), float(s))
        return best

    # -- what the agent sees ------------------------------------------------------------------------------

    def _observation(self) -> dict:
        """Return the observation now (see the module docstring), every value inside the observation space."""
        ep, space = self._episode, self.observation_space
        frame = ep.stereo(*self.image_size)
        T_wc = np.asarray(ep.camera_pose, dtype=float)
        self._T_wc = T_wc
        cam = frame.camera
        camera = np.concatenate([[cam.fx, cam.fy, cam.cx, cam.cy, cam.baseline], T_wc.ravel()])
        T_cw = np.linalg.inv(T_wc)
        R, t = T_cw[:3, :3], T_cw[:3, 3]
        jaw = ep.state.tool.jaw_opening_m
        rows = np.zeros((self.max_candidates, len(CANDIDATE_FIELDS)))  # flattened below, row after row
        mask = np.zeros(self.max_candidates, dtype=np.int8)
        for k, c in enumerate(self.candidates[:self.max_candidates]):
            approach = np.zeros(3) if c.approach is None else R @ c.approach
            rows[k] = [*(R @ c.point + t), *(R @ c.normal), *approach, c.diameter_m, (jaw - c.diameter_m) / 2,
                       *c.window_m]
            mask[k] = 1

        def clip(name: str, v: np.ndarray) -> np.ndarray:
            return np.clip(v, space[name].low, space[name].high).astype(np.float32)

        return {"left": np.array(frame.left, dtype=np.uint8), "right": np.array(frame.right, dtype=np.uint8),
                "joints": clip("joints", ep.joint_angles), "camera": clip("camera", camera),
                "candidates": clip("candidates", rows.ravel()), "candidate_mask": mask}

    def _info(self, parts: dict | None, result: tuple | None) -> dict:
        """Return the info dict of a reset (``parts`` None) or a step (its reward parts and cut outcome)."""
        ep = self._episode
        attempted = [o for o in ep.outcomes if o.attempted]
        info = {"is_success": bool(attempted and all(o.within_tolerance for o in attempted) and not ep.problems),
                "episode_seed": self._episode_seed, "env": ep.config.environment,
                "sim_time_s": float(ep.state.scene.data.time), "cuts": len(ep.outcomes),
                "n_candidates": len(self.candidates)}
        if self.action_mode == "discrete":
            info["action_mask"] = self.action_masks().astype(np.int8)
        if parts is not None:
            info["reward_parts"] = dict(parts)
            outcome, agree = result
            info["outcome"] = _outcome_info(outcome, agree)
        return info

    # -- rendering and closing -------------------------------------------------------------------------------

    def render(self):
        """Return the outside view now (``render_size`` RGB uint8) with ``render_mode="rgb_array"``; with
        ``"rgb_array_list"`` the views rendered since the last ``render()`` or reset (25 a sim second); else None.
        """
        if self.render_mode == "rgb_array_list":
            if self._frames is None:
                return []
            frames, self._frames.frames = self._frames.frames, []
            return frames
        if self.render_mode != "rgb_array":
            return None
        return self._outside_view()

    def _outside_view(self) -> np.ndarray:
        """Return the outside view of the scene now (``render_size`` RGB uint8; black before the first reset)."""
        w, h = self.render_size
        if self._episode is None:
            return np.zeros((h, w, 3), dtype=np.uint8)
        from rosebot.sim.render.renderer import Renderer

        st = self._episode.state
        key = (id(st.scene), st.scene.version)
        if self._view is None or self._view_key != key:
            self._close_view()
            self._view = Renderer(st.scene, width=w, height=h, shadows=False)
            self._view_key = key
        return self._view.view(lookat=(*st.plant_xy, VIEW_HEIGHT_M), **VIEW)

    def _close_view(self) -> None:
        """Return None; free the outside view's renderer."""
        if self._view is not None:
            self._view.close()
            self._view, self._view_key = None, None

    def _close_episode(self) -> None:
        """Return None; free the running episode's renderers (it is not reported)."""
        self._close_view()
        if self._episode is not None and not self._episode.finished:
            self._episode.state.close()
        self._episode = None

    def close(self) -> None:
        """Return None; free the renderers (safe to call more than once)."""
        self._close_episode()
        super().close()


def _outcome_info(outcome, agree: bool) -> dict:
    """Return a step's cut outcome as plain values (-1 / -1.0 / "" where there is none: no NaN, no None)."""
    if outcome is None:
        return {"cut": False, "attempted": False, "within_tolerance": False, "aimed_branch_id": -1,
                "severed_branch_id": -1, "lateral_error_m": -1.0, "collisions": 0, "failure_kind": "", "rule": "",
                "rule_agreement": False, "contact_force_n": -1.0, "max_deflection_m": -1.0}
    pc = outcome.plant_contact
    return {"cut": True, "attempted": bool(outcome.attempted), "within_tolerance": bool(outcome.within_tolerance),
            "aimed_branch_id": -1 if outcome.aimed_branch_id is None else int(outcome.aimed_branch_id),
            "severed_branch_id": -1 if outcome.severed_branch_id is None else int(outcome.severed_branch_id),
            "lateral_error_m": -1.0 if outcome.lateral_error_m is None else float(outcome.lateral_error_m),
            "collisions": len(outcome.collisions), "failure_kind": outcome.failure_kind or "",
            "rule": outcome.cut.rule, "rule_agreement": bool(agree),
            # with compliant wood: the most contact force on the plant (N) and deflection of any branch (m)
            "contact_force_n": -1.0 if pc is None else float(pc["max_contact_force_n"]),
            "max_deflection_m": -1.0 if pc is None else float(pc["max_deflection_m"])}
