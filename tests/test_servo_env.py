"""rosebot/RoseServo-v0: spaces, reward parts, severing the target, contact with the wood, conventions (Gymnasium, SB3,
determinism, vector envs, rendering), and the scripted baseline on a seed."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import rosebot.sim  # noqa: F401  (registers the environments)
from rosebot.assets import asset_path
from rosebot.sim.envs import SERVO_ENV_ID
from rosebot.sim.envs.rose_servo import REWARD_PARTS, RoseServoEnv
from rosebot.sim.envs.servo_baseline import ScriptedServo
from rosebot.sim.envs.servo_scene import WristView
from rosebot.sim.errors import SimError

#: Small and quick: no neighbouring bushes, winter (leafless).
FAST = {"season": "winter", "neighbours": False}


def _run(env, policy, steps: int = 150):
    """Return (infos, total reward) of running ``policy`` until the episode ends or ``steps`` pass."""
    obs = env.observation
    infos, total = [], 0.0
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(policy.act(obs))
        assert r == pytest.approx(sum(info["reward_parts"][k] for k in REWARD_PARTS))
        assert list(info["reward_parts"]) == list(REWARD_PARTS)
        infos.append(info)
        total += r
        if term or trunc:
            break
    env.observation = obs
    return infos, total


class _Env:
    """A RoseServoEnv with its last observation kept (for _run)."""

    def __init__(self, **kw) -> None:
        self.env = RoseServoEnv(**kw)

    def reset(self, seed: int):
        self.observation, info = self.env.reset(seed=seed)
        return self.observation, info

    def step(self, a):
        return self.env.step(a)

    def close(self):
        self.env.close()


def test_bad_arguments_name_themselves():
    with pytest.raises(SimError, match="target_mode='vision' is not available"):
        RoseServoEnv(target_mode="vision")
    for kw, word in (({"image_size": (8, 8)}, "image_size"), ({"target_noise_m": -1.0}, "target_noise_m"),
                     ({"ik_substeps": 7}, "ik_substeps"), ({"season": "monsoon"}, "season"),
                     ({"start_distance_m": (0.3, 0.2)}, "start_distance_m"), ({"env": "moon"}, "env"),
                     ({"reward_weights": {"bonus": 1.0}}, "reward_weights"), ({"depth": 1}, "depth")):
        with pytest.raises(SimError, match=word):
            RoseServoEnv(**kw)
    env = RoseServoEnv(**FAST)
    with pytest.raises(SimError, match="reset"):
        env.step(np.zeros(7, np.float32))
    with pytest.raises(SimError, match="options key"):
        env.reset(seed=0, options={"garden": "fence"})


def test_scripted_servo_severs_the_target_and_a_blind_closing_misses():
    """With an exact estimate the scripted policy severs the target within tolerance: cut bonus, success, end."""
    env = _Env(target_noise_m=0.0, target_noise_rad=0.0, depth=True, image_size=(160, 120), **FAST)
    try:
        obs, info = env.reset(seed=3)
        assert env.env.observation_space.contains(obs)
        assert not info["is_success"]
        infos, total = _run(env, ScriptedServo(env.env))
        last = infos[-1]
        assert last["is_success"] and last["cut"]["outcome"] == "severed"
        assert last["cut"]["branch_id"] == last["target_branch_id"]
        assert last["reward_parts"]["cut"] == 10.0 and last["reward_parts"]["wrong_cut"] == 0.0
        assert 0.0 <= last["cut"]["lateral_m"] <= 0.5 * (0.014 - last["target_diameter_m"])
        assert sum(i["reward_parts"]["progress"] for i in infos) > 1.0  # it went ~0.2 m towards the target
        with pytest.raises(SimError, match="over"):
            env.step(np.zeros(7, np.float32))
        # Closing at once, far from any branch: a miss, penalised, and the episode ends.
        env.reset(seed=3)
        a = np.zeros(7, np.float32)
        a[6] = 1.0
        for _ in range(5):
            obs, r, term, trunc, info = env.step(a)
            if term:
                break
        assert term and not info["is_success"] and info["cut"]["outcome"] == "miss"
        assert info["reward_parts"]["wrong_cut"] == -5.0
    finally:
        env.close()


def test_wood_pushes_back_on_the_fixed_jaw():
    """The jaws on the branch, the cutter moved across the opening: the fixed jaw meets the wood (contact part < 0)."""
    env = _Env(target_noise_m=0.0, target_noise_rad=0.0, **FAST)
    try:
        env.reset(seed=3)
        policy = ScriptedServo(env.env, use_depth=False)
        obs = env.observation
        for _ in range(120):
            a = policy.act(obs)
            if policy.closing:
                break
            obs, *_ = env.step(a)
        assert policy.closing  # the jaw centre is on the branch
        push = np.zeros(7, np.float32)
        push[0] = -1.0  # -x: the branch moves to +x in the jaws, against the fixed jaw
        forces, parts = [], []
        for _ in range(4):
            obs, r, term, trunc, info = env.step(push)
            forces.append(info["contact_force_n"])
            parts.append(info["reward_parts"]["contact"])
        assert max(forces) > 5.0 and min(parts) < 0.0
        assert not term
    finally:
        env.close()


def test_state_observation_and_bushes_reused():
    """images=False renders nothing; the state wrapper gives 21 numbers; a second episode takes a new target on the
    same bush (targets_per_bush), a closed-on bush is replaced."""
    from rosebot.sim.envs.rose_servo import ServoStateObservation

    env = ServoStateObservation(RoseServoEnv(images=False, targets_per_bush=2, **FAST))
    try:
        obs, info = env.reset(seed=2)
        assert obs.shape == (21,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert env.unwrapped._view is None  # nothing was rendered
        _, info2 = env.reset()
        assert info2["bush_seed"] == info["bush_seed"] and info2["episode_seed"] != info["episode_seed"]
        _, info3 = env.reset()
        assert info3["bush_seed"] != info["bush_seed"]  # two targets a bush
    finally:
        env.close()


def test_culled_wrist_view_is_the_same_image():
    env = RoseServoEnv(season="spring")
    try:
        env.reset(seed=1)
        view = WristView(env.scene, 96, 64, depth=True)
        a, b = view.pair(cull=False), view.pair(cull=True)
        view.close()
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    finally:
        env.close()


def test_same_seed_same_rollout():
    def rollout():
        env = RoseServoEnv(depth=True, **FAST)
        rng = np.random.default_rng(7)
        obs, info = env.reset(seed=11)
        out = [obs]
        rewards = []
        for _ in range(4):
            obs, r, *_ = env.step(rng.uniform(-1, 1, 7).astype(np.float32) * np.array([1, 1, 1, 1, 1, 1, 0]))
            out.append(obs)
            rewards.append(r)
        env.close()
        return info, out, rewards

    (i1, o1, r1), (i2, o2, r2) = rollout(), rollout()
    assert i1["episode_seed"] == i2["episode_seed"] and r1 == r2
    for a, b in zip(o1, o2, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])


def test_auto_close_closes_on_the_branch():
    env = RoseServoEnv(auto_close=True, target_noise_m=0.0, target_noise_rad=0.0, **FAST)
    try:
        assert env.action_space.shape == (6,)
        obs, _ = env.reset(seed=3)
        policy = ScriptedServo(env, use_depth=False)
        for _ in range(150):
            obs, r, term, trunc, info = env.step(policy.act(obs))
            if term or trunc:
                break
        assert term and info["jaw_closing"] and info["cut"]["outcome"] == "severed"
    finally:
        env.close()


@pytest.mark.slow
def test_render_and_registered_make():
    env = gym.make(SERVO_ENV_ID, render_mode="rgb_array", render_size=(160, 120), **FAST)
    try:
        assert env.spec.max_episode_steps == 150
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 5
        assert env.metadata["render_fps"] == 10
    finally:
        env.close()


@pytest.mark.slow
def test_gymnasium_and_sb3_check_env_without_warnings():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(SERVO_ENV_ID, render_mode="rgb_array", **FAST).unwrapped  # with its spec, as the checker wants
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gym_check(env, skip_render_check=False)
            sb3_check(env, warn=True)
        ours = [str(w.message) for w in caught if "gymnasium" in w.filename or "stable_baselines3" in w.filename]
        assert ours == []
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["sync", "async-spawn", "async"])
def test_make_vec(mode):
    """make_vec runs sync and async; async as users write it (Gymnasium's default context, fork) after this process
    has stepped and rendered an env of its own."""
    kwargs = {"vectorization_mode": mode.split("-")[0]}
    if mode == "async-spawn":
        kwargs["vector_kwargs"] = {"context": "spawn"}
    if mode == "async":
        parent = RoseServoEnv(render_mode="rgb_array", **FAST)
        parent.reset(seed=0)
        parent.step(np.zeros(7, np.float32))
        parent.render()
        parent.close()
    envs = gym.make_vec(SERVO_ENV_ID, num_envs=2, **kwargs, **FAST)
    try:
        obs, info = envs.reset(seed=5)
        assert obs["left"].shape == (2, 96, 128, 3) and obs["target"].shape == (2, 7)
        assert info["episode_seed"][0] != info["episode_seed"][1]
        for _ in range(2):
            obs, r, term, trunc, info = envs.step(np.zeros((2, 7), np.float32))
        assert r.shape == (2,) and np.all(np.isfinite(r))
    finally:
        envs.close()


@pytest.mark.slow
def test_ppo_runs_end_to_end(tmp_path):
    """A few hundred PPO steps through the shipped example: trains, saves, evaluates, plots (an integration test)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("servo_ppo", asset_path("examples", "servo_ppo.py"))
    servo_ppo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(servo_ppo)
    result = servo_ppo.train(256, tmp_path, season="winter", targets_per_bush=4, eval_episodes=1, n_steps=128)
    assert result["timesteps"] == 256 and result["episodes"] >= 1
    for name in ("model.zip", "learning_curve.png", "result.json", "monitor.monitor.csv"):
        assert (tmp_path / name).stat().st_size > 0
    assert np.isfinite(result["learned"]["mean_return"]) and np.isfinite(result["random"]["mean_return"])
