"""How fast ``rosebot/RoseServo-v0`` steps, per core: CPU time and wall time a step, by season.

    OMP_NUM_THREADS=1 LP_NUM_THREADS=1 python assets/examples/servo_speed.py --episodes 4 --steps 60

Each episode resets the registered env (its defaults: the 128x96 stereo pair, oracle targets, the garden with its
neighbours) on the next seed and takes ``--steps`` random twists (jaws open). Resets are not counted. CPU time is
the process's (all its threads: run with one thread each for MuJoCo's renderer, llvmpipe, and BLAS, as above), so
``steps per CPU-second`` is the rate one core sustains whatever else the machine runs; wall time depends on that
too. ``--json F`` writes the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "measure"]


def measure(season: str | None, episodes: int, steps: int, **env_kwargs) -> dict:
    """Return {cpu_ms, wall_ms (means a step), steps_per_cpu_s, per_episode} of ``episodes`` x ``steps`` steps."""
    import gymnasium as gym

    import rosebot.sim  # noqa: F401  (registers the environments)
    from rosebot.sim.envs import SERVO_ENV_ID

    env = gym.make(SERVO_ENV_ID, season=season, **env_kwargs)
    rng = np.random.default_rng(0)
    rows, cpu_all, wall_all, n_all = [], 0.0, 0.0, 0
    try:
        for ep in range(episodes):
            env.reset(seed=ep)
            c0, w0, n = time.process_time(), time.perf_counter(), 0
            info = {}
            for _ in range(steps):
                a = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
                if a.shape[0] == 7:
                    a[6] = -1.0
                _, _, term, trunc, info = env.step(a)
                n += 1
                if term or trunc:
                    break
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            rows.append({"seed": ep, "env": info.get("env"), "season": info.get("season"), "steps": n,
                         "cpu_ms": 1e3 * cpu / n, "wall_ms": 1e3 * wall / n})
            cpu_all, wall_all, n_all = cpu_all + cpu, wall_all + wall, n_all + n
    finally:
        env.close()
    return {"season": season or "all", "cpu_ms": 1e3 * cpu_all / n_all, "wall_ms": 1e3 * wall_all / n_all,
            "steps_per_cpu_s": n_all / cpu_all, "steps_per_wall_s": n_all / wall_all, "per_episode": rows}


def main(argv: list[str] | None = None) -> int:
    """Return 0 after printing (and writing) the speed of RoseServo-v0 for each season asked."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seasons", default="winter,summer,all", help="comma-separated seasons ('all': drawn per bush)")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.steps < 1:
        print("error: --episodes and --steps must be >= 1", file=sys.stderr)
        return 2
    out = {"threads": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "LP_NUM_THREADS", "MUJOCO_GL")},
           "load_before": os.getloadavg()[0], "results": []}
    for season in args.seasons.split(","):
        r = measure(None if season == "all" else season, args.episodes, args.steps)
        out["results"].append(r)
        print(f"{r['season']:>7}: {r['cpu_ms']:.1f} ms CPU a step ({r['steps_per_cpu_s']:.1f} steps per CPU-second), "
              f"{r['wall_ms']:.1f} ms wall ({r['steps_per_wall_s']:.1f} steps/s)", flush=True)
    out["load_after"] = os.getloadavg()[0]
    if args.json is not None:
        tmp = args.json.with_name(args.json.name + f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(out, indent=1))
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
