"""PPO (Stable-Baselines3) on ``rosebot/RoseServo-v0``'s state: a short learning run, its curve, and the figures.

    python assets/examples/servo_ppo.py --timesteps 30000 --out runs/servo_ppo

PPO (``MlpPolicy``, ``n_steps`` 512, initial action std e^-1) trains through ``VecNormalize`` (running means of
the observation and the return). The policy sees the state only
(:class:`rosebot.sim.envs.rose_servo.ServoStateObservation`: joints, the target as estimated in the camera frame,
the jaw; 21 numbers) and the env renders nothing (``images=False``); the jaws close by themselves when a branch
lies between them (``auto_close=True``: the action is the cutter's twist); the contact part weighs
``CONTACT_WEIGHT`` (-0.001 per N, a tenth of the env's default); each bush serves up to
``--targets-per-bush`` episodes while nothing is cut from it (resets cost seconds). Episodes are logged by SB3's
``Monitor`` (return, length, success). After training, the learned policy (deterministic) and the uniform random
policy are each run on the same ``--eval-episodes`` reset seeds. Written to ``--out``: ``monitor.monitor.csv``,
``model.zip``, ``vecnormalize.pkl``, ``learning_curve.png`` (episode return against timesteps, a rolling mean, the
random policy's mean return as a line) and ``result.json``. An experiment, not a test: what the curve shows
depends on the budget (the README says what it showed here).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["evaluate", "main", "make_env", "plot_curve", "train"]


#: The contact part's weight in these runs (per N beyond the threshold; the env's default is -0.01): with rigid wood
#: and position servos a touch is ~100 N at once, which at the default outweighs all progress PPO can make early.
CONTACT_WEIGHT = -0.001


def make_env(season: str | None = None, targets_per_bush: int = 8, monitor: str | None = None):
    """Return RoseServo-v0 as PPO sees it: state observation, nothing rendered, the jaws closing by themselves on a
    branch (``auto_close``: the action is the twist alone), episodes logged to ``monitor``."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import rosebot.sim  # noqa: F401  (registers the environments)
    from rosebot.sim.envs import SERVO_ENV_ID
    from rosebot.sim.envs.rose_servo import ServoStateObservation

    env = ServoStateObservation(gym.make(SERVO_ENV_ID, images=False, season=season, auto_close=True,
                                         targets_per_bush=targets_per_bush,
                                         reward_weights={"contact": CONTACT_WEIGHT}))
    return Monitor(env, monitor, info_keywords=("is_success",))


def evaluate(env, act, seeds: list[int]) -> dict:
    """Return {mean_return, success_rate, returns} of ``act(obs) -> action`` over reset ``seeds`` of ``env``."""
    returns, successes = [], []
    for s in seeds:
        obs, _ = env.reset(seed=int(s))
        total, done, info = 0.0, False, {}
        while not done:
            obs, r, term, trunc, info = env.step(act(obs))
            total += float(r)
            done = term or trunc
        returns.append(total)
        successes.append(bool(info.get("is_success", False)))
    return {"mean_return": float(np.mean(returns)), "success_rate": float(np.mean(successes)), "returns": returns}


def plot_curve(monitor_csv: Path, random_return: float, out: Path, window: int = 20) -> None:
    """Return None; write the learning curve (episode return against timesteps, rolling mean) to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = np.genfromtxt(monitor_csv, delimiter=",", skip_header=2, usecols=(0, 1))
    rows = rows.reshape(-1, 2)
    returns, lengths = rows[:, 0], rows[:, 1]
    steps = np.cumsum(lengths)
    k = max(1, min(window, len(returns)))
    rolling = np.convolve(returns, np.ones(k) / k, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.plot(steps, returns, ".", alpha=0.3, label="episode return")
    ax.plot(steps[k - 1:], rolling, "-", lw=2, label=f"rolling mean ({k} episodes)")
    ax.axhline(random_return, color="k", ls="--", label=f"random policy ({random_return:.2f})")
    ax.set_xlabel("timesteps (env steps of 0.1 s)")
    ax.set_ylabel("episode return")
    ax.set_title("PPO on RoseServo-v0 (state observation)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    tmp = out.with_name(out.stem + f".tmp{os.getpid()}.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, out)


def train(timesteps: int, out: Path, seed: int = 0, season: str | None = "winter", targets_per_bush: int = 8,
          eval_episodes: int = 10, n_steps: int = 512, batch_size: int = 64) -> dict:
    """Return the run's figures after training PPO for ``timesteps`` env steps; write its files into ``out``."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    venv = VecNormalize(DummyVecEnv([lambda: make_env(season, targets_per_bush, str(out / "monitor"))]),
                        norm_obs=True, norm_reward=True, gamma=0.99)
    venv.seed(seed)
    t0 = time.perf_counter()
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch_size, learning_rate=3e-4, gamma=0.99,
                gae_lambda=0.95, policy_kwargs={"log_std_init": -1.0}, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=timesteps)
    train_s = time.perf_counter() - t0
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    venv.close()
    eval_env = make_env(season, targets_per_bush=1)
    seeds = list(range(10_000, 10_000 + eval_episodes))

    def policy(obs: np.ndarray) -> np.ndarray:
        return model.predict(venv.normalize_obs(obs), deterministic=True)[0]

    learned = evaluate(eval_env, policy, seeds)
    rng = np.random.default_rng(seed)
    space = eval_env.action_space
    rand = evaluate(eval_env, lambda o: rng.uniform(space.low, space.high).astype(np.float32), seeds)
    eval_env.close()
    monitor = out / "monitor.monitor.csv"
    plot_curve(monitor, rand["mean_return"], out / "learning_curve.png")
    rows = np.genfromtxt(monitor, delimiter=",", skip_header=2, usecols=(0, 1)).reshape(-1, 2)
    first, last = rows[: max(1, len(rows) // 5), 0], rows[-max(1, len(rows) // 5):, 0]
    result = {"format": "rosebot.servo_ppo/1", "timesteps": int(timesteps), "train_wall_s": train_s,
              "season": season, "targets_per_bush": targets_per_bush, "episodes": int(len(rows)),
              "return_first_fifth": float(first.mean()), "return_last_fifth": float(last.mean()),
              "eval_seeds": seeds, "learned": learned, "random": rand}
    tmp = out / f"result.json.tmp{os.getpid()}"
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, out / "result.json")
    return result


def main(argv: list[str] | None = None) -> int:
    """Return the exit status of a PPO run (0; 2 on bad input)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timesteps", type=int, default=30_000, help="env steps to train for (default 30000)")
    ap.add_argument("--out", type=Path, default=Path("runs/servo_ppo"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--season", default="winter", help="a season name, or 'all' (each bush draws its own)")
    ap.add_argument("--targets-per-bush", type=int, default=8)
    ap.add_argument("--eval-episodes", type=int, default=10)
    args = ap.parse_args(argv)
    if args.timesteps < 1 or args.eval_episodes < 1 or args.targets_per_bush < 1:
        print("error: --timesteps, --eval-episodes and --targets-per-bush must be >= 1", file=sys.stderr)
        return 2
    result = train(args.timesteps, args.out, args.seed, None if args.season == "all" else args.season,
                   args.targets_per_bush, args.eval_episodes)
    print(f"PPO {args.timesteps} steps in {result['train_wall_s']:.0f} s, {result['episodes']} episodes: return "
          f"{result['return_first_fifth']:.2f} (first fifth) -> {result['return_last_fifth']:.2f} (last fifth); "
          f"eval over {args.eval_episodes} seeds: learned {result['learned']['mean_return']:.2f} "
          f"(success {100 * result['learned']['success_rate']:.0f} %), random {result['random']['mean_return']:.2f} "
          f"(success {100 * result['random']['success_rate']:.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
