"""rosebot/RosePruning-v0: registration, Gymnasium's checker, seeded rollouts, reward parts, vector envs.

Short oracle-vision episodes (one or two cuts, 180x120 images); vision episodes cost 10-25 s each and are left
to ``rosebot episode`` and ``tests/test_episode.py``.
"""

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import rosebot.sim  # noqa: F401 - registers the environment
from rosebot.sim.envs import ENV_ID, MAX_EPISODE_STEPS, register_envs
from rosebot.sim.envs.rose_pruning import CANDIDATE_FIELDS, CUT_REGION_M, REWARD_PARTS, RosePruningEnv
from rosebot.sim.errors import SimError

ORACLE = {"oracle_vision": True}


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


@pytest.mark.parametrize("action_mode", ["discrete", "continuous"])
def test_check_env_passes(action_mode):
    env = gym.make(ENV_ID, action_mode=action_mode, max_cuts=1, render_mode="rgb_array", **ORACLE)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)  # includes the render modes and close() twice
    assert [str(w.message) for w in caught if "WARN" in str(w.message)] == []  # Gymnasium's own warnings
    env.reset(seed=1)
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


def test_seeded_rollouts_are_equal_and_rewards_are_their_parts():
    actions = [0, 63, 1, 0]  # a cut, a masked-out candidate, a cut (the second ends the episode)
    a, b = _rollout(7, actions, max_candidates=64), _rollout(7, actions, max_candidates=64)
    assert len(a) == len(b) == 4
    for x, y in zip(a, b, strict=True):
        assert data_equivalence(x, y, exact=True)
    obs, info = a[0]
    assert obs["candidates"].shape == (64, len(CANDIDATE_FIELDS)) and obs["left"].shape == (120, 180, 3)
    assert info["is_success"] is False and info["action_mask"][-1] == 1
    n = int(obs["candidate_mask"].sum())
    assert 0 < n < 64 and obs["candidate_mask"][:n].all() and not obs["candidates"][n:].any()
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
    points = obs["candidates"][obs["candidate_mask"].astype(bool), :3]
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
