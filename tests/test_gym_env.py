"""rosebot/RosePruning-v0: registration, Gymnasium's checker, seeded rollouts, reward parts, vector envs.

Short oracle-vision episodes (one or two cuts, 180x120 images); vision episodes cost 10-25 s each and are left
to ``rosebot episode`` and ``tests/test_episode.py``.
"""

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import imageio
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import rosebot.sim  # noqa: F401 - registers the environment
from rosebot.sim.envs import ENV_ID, MAX_EPISODE_STEPS, register_envs
from rosebot.sim.envs.rose_pruning import (
    CANDIDATE_FIELDS,
    CUT_REGION_M,
    FRAMES_PER_SIM_S,
    REWARD_PARTS,
    RosePruningEnv,
    candidate_rows,
)
from rosebot.sim.errors import SimError

ORACLE = {"oracle_vision": True}
#: The API checkers' episodes in the cheapest garden (a reset ~1 s, a cut ~5 s against ~2 s and ~6.5 s in the others);
#: the spaces are the same in every garden, and the drawn garden is the other tests' (seeded rollouts, vector envs).
CHECKED = {**ORACLE, "env": "fence"}


def test_registered_on_import_without_loading_mujoco():
    code = ("import sys, gymnasium, rosebot.sim; from rosebot.sim.envs import register_envs; register_envs(); "
            "spec = gymnasium.spec('rosebot/RosePruning-v0'); "
            "print(spec.entry_point, spec.max_episode_steps, sorted(m for m in ('mujoco', 'torch', 'pinocchio') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["rosebot.sim.envs.rose_pruning:RosePruningEnv", str(MAX_EPISODE_STEPS), "[]"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()  # a second registration is a no-op, not an "overriding" warning
    assert gym.spec(ENV_ID).max_episode_steps == MAX_EPISODE_STEPS


@pytest.mark.slow
@pytest.mark.parametrize("action_mode", ["discrete", "continuous"])
def test_check_env_passes(action_mode):
    # 14 resets and 4 steps (each a cut); the render modes' envs are made from the spec, in the same garden.
    env = gym.make(ENV_ID, action_mode=action_mode, max_cuts=1, render_mode="rgb_array", **CHECKED)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)  # includes the render modes and close() twice
    assert [str(w.message) for w in caught if "WARN" in str(w.message)] == []  # Gymnasium's own warnings
    _, info = env.reset(seed=1)
    assert info["env"] == "fence"
    frame = env.render()
    assert frame.shape == (288, 432, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()
    env.close()


def _rollout(seed, actions, **kwargs):
    env = RosePruningEnv(max_cuts=2, **ORACLE, **kwargs)
    steps = [env.reset(seed=seed)]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        steps.append((obs, reward, terminated, truncated, info))
        if terminated:
            break
    env.close()
    return steps


@pytest.mark.slow
def test_seeded_rollouts_are_equal_and_rewards_are_their_parts():
    actions = [0, 63, 1, 0]  # a cut, a masked-out candidate, a cut (the second ends the episode)
    a, b = _rollout(7, actions, max_candidates=64), _rollout(7, actions, max_candidates=64)
    assert len(a) == len(b) == 4
    for x, y in zip(a, b, strict=True):
        assert data_equivalence(x, y, exact=True)
    obs, info = a[0]
    assert obs["candidates"].shape == (64 * len(CANDIDATE_FIELDS),) and obs["left"].shape == (120, 180, 3)
    assert info["is_success"] is False and info["action_mask"][-1] == 1
    n = int(obs["candidate_mask"].sum())
    rows = candidate_rows(obs["candidates"])
    assert rows.shape == (64, 13) and np.shares_memory(rows, obs["candidates"])
    assert 0 < n < 64 and obs["candidate_mask"][:n].all() and not rows[n:].any() and rows[:n, 9].all()  # diameters
    for _, reward, _, _, info in a[1:]:
        parts = info["reward_parts"]
        assert tuple(parts) == REWARD_PARTS
        assert reward == sum(parts.values())
    cut, invalid, last = (s[4] for s in a[1:])
    for info in (cut, last):  # each part follows the cut's outcome
        o, parts = info["outcome"], info["reward_parts"]
        assert o["cut"] and parts["within_tolerance"] == (1.0 if o["within_tolerance"] else 0.0)
        assert parts["rule_agreement"] == (0.5 if o["attempted"] and o["rule_agreement"] else 0.0)
        assert parts["not_attempted"] == (0.0 if o["attempted"] else -0.1) and parts["invalid_action"] == 0.0
        assert parts["collision"] == (-0.5 if o["collisions"] else 0.0) and parts["time"] <= 0.0
        # The oracle's candidates are the rules' cuts on the ground truth; what it attempts it cuts within tolerance.
        assert o["rule_agreement"] and o["within_tolerance"] == o["attempted"]
    assert cut["outcome"]["attempted"] or last["outcome"]["attempted"]
    assert invalid["reward_parts"] == {**dict.fromkeys(REWARD_PARTS, 0.0), "invalid_action": -0.1}
    assert invalid["sim_time_s"] == cut["sim_time_s"] and invalid["cuts"] == 1 and not a[2][2]
    assert a[3][2] and last["cuts"] == 2  # max_cuts=2 ends it
    report = last["report"]
    assert last["is_success"] == (report["cuts_attempted"] > 0 and report["cuts_within_tolerance"] == report[
        "cuts_attempted"])
    other = RosePruningEnv(**ORACLE)
    first, _ = other.reset(seed=8)
    assert not np.array_equal(first["left"], obs["left"])
    other.close()


def test_stop_ends_the_episode_and_options_choose_the_garden():
    env = RosePruningEnv(max_candidates=4, image_size=(64, 48), **ORACLE)
    obs, info = env.reset(seed=3, options={"env": "garden"})
    assert info["env"] == "garden" and obs["left"].shape == (48, 64, 3)
    assert obs["camera"][:4].tolist() == pytest.approx([600 * 64 / 720, 600 * 48 / 480, 31.5, 23.5], abs=1e-4)
    T = obs["camera"][5:].reshape(4, 4)
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-5) and T[3].tolist() == [0, 0, 0, 1]
    obs, reward, terminated, truncated, info = env.step(4)
    assert terminated and not truncated and reward == 0.0 and info["is_success"] is False
    assert info["outcome"]["cut"] is False and info["report"]["cuts_attempted"] == 0
    with pytest.raises(SimError, match="call reset"):
        env.step(0)
    env.close()


def test_a_continuous_action_cuts_where_it_points():
    env = RosePruningEnv(action_mode="continuous", max_cuts=1, **ORACLE)
    obs, _ = env.reset(seed=0)
    lo, hi = np.array(CUT_REGION_M).T
    points = candidate_rows(obs["candidates"])[obs["candidate_mask"].astype(bool), :3]
    p = next(p for p in points if np.all((p > lo) & (p < hi)))
    action = np.concatenate([(2 * p - (lo + hi)) / (hi - lo), [0.0, 0.0]]).astype(np.float32)
    obs, reward, terminated, _, info = env.step(action)
    assert info["outcome"]["attempted"] and info["outcome"]["within_tolerance"], info["outcome"]
    assert info["outcome"]["rule"] == "agent" and info["outcome"]["rule_agreement"]
    assert reward == sum(info["reward_parts"].values()) and terminated  # max_cuts=1
    env.close()


@pytest.mark.parametrize("kwargs, name", [
    ({"image_size": (8, 8)}, "image_size"), ({"image_size": "big"}, "image_size"),
    ({"render_size": (2000, 100)}, "render_size"), ({"action_mode": "joystick"}, "action_mode"),
    ({"render_mode": "human"}, "render_mode"), ({"max_candidates": 0}, "max_candidates"),
    ({"max_cuts": 0}, "max_cuts"), ({"survey_views": 9}, "survey_views"), ({"env": "moon"}, "env"),
    ({"rules": "no/such.toml"}, "rules"), ({"oracle_vision": "yes"}, "oracle_vision"),
    ({"reward_weights": {"style": 1.0}}, "reward_weights"), ({"reward_weights": [1.0]}, "reward_weights"),
    ({"reward_weights": {"time": float("nan")}}, "time"),
])
def test_bad_arguments_are_one_line_naming_them(kwargs, name):
    with pytest.raises(SimError) as e:
        RosePruningEnv(**kwargs)
    assert name in str(e.value) and "\n" not in str(e.value)


def test_bad_reset_options_and_actions():
    env = RosePruningEnv(**ORACLE)
    with pytest.raises(SimError, match="options key"):
        env.reset(seed=0, options={"weather": "rain"})
    with pytest.raises(SimError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(SimError, match="action must be an integer"):
        env.step(99)
    env.close()


@pytest.mark.slow
def test_async_vector_env_in_spawned_processes():
    code = f"""
import json, numpy as np, gymnasium as gym, rosebot.sim
envs = gym.make_vec({ENV_ID!r}, num_envs=2, vectorization_mode="async", vector_kwargs={{"context": "spawn"}},
                    oracle_vision=True, max_cuts=1, image_size=(64, 48))
obs, info = envs.reset(seed=[11, 12])
out = {{"left": list(obs["left"].shape), "seeds": info["episode_seed"].tolist()}}
obs, r, term, trunc, info = envs.step(np.array([8, 0]))
parts = {{k: v for k, v in info["reward_parts"].items() if not k.startswith("_")}}  # "_k": which envs have k
out.update(term=term.tolist(), r=r.tolist(), parts=[float(sum(v[i] for v in parts.values())) for i in range(2)])
obs, r, term, trunc, info = envs.step(np.array([8, 8]))  # both ended: this step resets them (next-step autoreset)
out["after"] = list(obs["candidate_mask"].shape)
envs.close()
print(json.dumps(out))
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=170)
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["left"] == [2, 48, 64, 3] and len(set(out["seeds"])) == 2
    assert out["term"] == [True, True]  # a stop, and one cut of max_cuts=1
    assert out["r"] == out["parts"] and out["after"] == [2, 8]


def test_a_continuous_action_outside_its_space_is_one_line_naming_it():
    env = RosePruningEnv(action_mode="continuous", max_cuts=1, **ORACLE)
    env.reset(seed=0)
    t0 = env.episode.state.sim_time
    for action in (np.full(5, 1.5, np.float32), np.array([0, 0, 0, 0, -1.01]), "abc", [0.0] * 4,
                   [0.0, 0.0, float("nan"), 0.0, 0.0], None):
        with pytest.raises(SimError) as e:  # not clipped, not a bare numpy error
            env.step(action)
        msg = str(e.value)
        assert msg.startswith("action must be 5 finite numbers in [-1, 1]") and "Box(" in msg and "\n" not in msg
    assert env.episode.state.sim_time == t0 and not env.episode.outcomes  # nothing was tried
    env.close()


def test_action_masks_are_what_maskable_ppo_reads_on_the_env_and_on_a_vec_env():
    from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported
    from stable_baselines3.common.vec_env import DummyVecEnv

    env = gym.make(ENV_ID, max_candidates=4, image_size=(64, 48), **ORACLE)
    obs, info = env.reset(seed=3)
    mask = get_action_masks(env)  # through gymnasium's wrappers (get_wrapper_attr)
    n = int(obs["candidate_mask"].sum())
    assert mask.dtype == bool and mask.tolist() == [True] * n + [False] * (4 - n) + [True]
    assert np.array_equal(mask, info["action_mask"].astype(bool)) and n == min(info["n_candidates"], 4)
    env.close()
    vec = DummyVecEnv([lambda: gym.make(ENV_ID, max_candidates=4, image_size=(64, 48), **ORACLE)] * 2)
    assert is_masking_supported(vec)
    vec.seed(3)
    obs = vec.reset()
    masks = get_action_masks(vec)
    assert masks.shape == (2, 5) and masks.dtype == bool and masks[:, -1].all()
    assert np.array_equal(masks[:, :4], obs["candidate_mask"].astype(bool))
    vec.close()
    with pytest.raises(SimError, match="action_mode='discrete'"):
        RosePruningEnv(action_mode="continuous", **ORACLE).action_masks()


@pytest.mark.slow
def test_render_modes_one_frame_a_step_or_every_frame_at_render_fps(tmp_path):
    env = gym.make(ENV_ID, max_cuts=1, render_mode="rgb_array", render_size=(96, 64), **ORACLE)
    assert env.metadata["render_fps"] == 1  # one frame a step (a cut): RecordVideo shows each for a second
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
    env.close()
    env = gym.make(ENV_ID, max_cuts=1, render_mode="rgb_array_list", render_size=(96, 64), **ORACLE)
    assert env.metadata["render_fps"] == FRAMES_PER_SIM_S == 25
    _, info = env.reset(seed=0)
    at_reset = env.render()
    assert len(at_reset) == 1 and env.render() == []  # the frames since the last render(), then none
    t0 = info["sim_time_s"]
    _, _, terminated, _, info = env.step(0)
    frames = env.render()
    t1 = info["sim_time_s"]
    assert t1 - t0 > 1.0 and terminated  # a whole cut: seconds of simulated time
    assert len(frames) == int(np.floor(t1 * 25 + 1e-6)) - int(np.floor(t0 * 25 + 1e-6))  # 25 a sim second
    assert all(f.shape == (64, 96, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[-1])  # the arm moved
    video = tmp_path / "cut.mp4"  # written at render_fps, the video lasts what the cut took in sim time
    imageio.mimsave(video, at_reset + frames, fps=env.metadata["render_fps"], macro_block_size=16)
    with imageio.get_reader(video) as reader:
        assert reader.get_meta_data()["fps"] == 25 and reader.count_frames() == len(frames) + 1
    env.close()


@pytest.mark.slow
def test_async_make_vec_as_written_after_the_parent_rendered():
    # Gymnasium's default context (fork on Linux before Python 3.14): the workers inherit the parent's EGL display,
    # whose llvmpipe threads they lack; without the fork-safe renderer they hung for ever making their renderer.
    code = f"""
import hashlib, json, multiprocessing, os, numpy as np, gymnasium as gym, rosebot.sim
env = gym.make({ENV_ID!r}, render_mode="rgb_array", oracle_vision=True, max_cuts=1)
env.reset(seed=0)
env.step(env.action_space.n - 1)  # the parent stepped (a stop) ...
env.render()                      # ... and rendered
expected = [env.reset(seed=seed)[0]["left"] for seed in (11, 12)]
envs = gym.make_vec("rosebot/RosePruning-v0", num_envs=2, vectorization_mode="async")
obs, info = envs.reset(seed=[11, 12], options={{"oracle_vision": True}})
out = {{"method": multiprocessing.get_start_method(), "same": [bool(np.array_equal(obs["left"][i], expected[i]))
       for i in range(2)], "seeds": info["episode_seed"].tolist()}}
obs, r, term, trunc, info = envs.step(np.array([8, 8]))
out["term"] = term.tolist()
envs.close()

def digest():  # the inherited env, mid-episode: a step (its wrist renderer) and the outside view
    o = env.step(env.action_space.n - 1)[0]
    return hashlib.sha1(o["left"].tobytes() + o["right"].tobytes() + env.render().tobytes()).hexdigest()

read, write = os.pipe()
pid = os.fork()
if pid == 0:
    os.write(write, digest().encode())
    os._exit(0)
os.close(write)
child = os.read(read, 100).decode()
out["child_exit"] = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
out["child_same"] = child == digest()
env.close()
print(json.dumps(out))
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    if sys.platform.startswith("linux") and sys.version_info < (3, 14):
        assert out["method"] == "fork"
    assert out["same"] == [True, True] and len(set(out["seeds"])) == 2  # the workers render what the parent does
    assert out["term"] == [True, True]
    assert out["child_exit"] == 0 and out["child_same"]  # a forked child renders with the parent's renderers too


@pytest.mark.slow
def test_stable_baselines3_check_env_passes_without_warnings():
    # SB3 takes a step and 10 random ones (seeded here); a cut takes ~5 s in the fence garden.
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    # One candidate: Discrete(2), so about half the random actions stop (a reset) rather than cut (~5 s each).
    env = gym.make(ENV_ID, max_cuts=1, max_candidates=1, image_size=(64, 48), **CHECKED)
    env.unwrapped.action_space.seed(0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env.unwrapped, warn=True)
    assert [f"{w.filename}: {w.message}" for w in caught if "stable_baselines3" in w.filename] == []
    env.close()


@pytest.mark.slow
def test_maskable_ppo_learns_a_few_steps_on_the_dict_observation():
    from sb3_contrib import MaskablePPO

    env = gym.make(ENV_ID, max_cuts=1, max_candidates=4, image_size=(64, 48), **ORACLE)
    model = MaskablePPO("MultiInputPolicy", env, n_steps=4, batch_size=4, n_epochs=1, seed=0, device="cpu")
    model.learn(4)
    assert model.num_timesteps == 4
    obs, _ = env.reset(seed=5)
    for allowed in range(5):  # the policy reads the Dict observation and honours any mask
        mask = np.arange(5) == allowed
        action, _ = model.predict(obs, action_masks=mask, deterministic=True)
        assert int(action) == allowed
    env.close()
