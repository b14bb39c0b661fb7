"""Bench rows of the Gymnasium environments: ``env.rose_servo_step``, one step of ``rosebot/RoseServo-v0``.

The row steps the environment as registered (its defaults: the 128x96 wrist pair observed at the 10 Hz control
rate, oracle targets, the garden with its neighbouring bushes, the season drawn per bush), with random twists
(seeded; the jaws kept open, so an episode only ends at its TimeLimit). One call is one ``env.step``: 50 physics
steps at 500 Hz with the differential IK, the wood's contacts and the severing hook, and the stereo pair rendered.
A call that ends the episode resets it (a reset costs seconds: it grows a bush and searches for a target), which
the median leaves out. For the per-core figure run it with one thread everywhere: ``OMP_NUM_THREADS=1
LP_NUM_THREADS=1 rosebot bench --only env.``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["bench_cases"]


def bench_cases() -> list[tuple[str, Callable[[], object]]]:
    """Return the row ``env.rose_servo_step``: one RoseServo-v0 step (random twist) per call, from seed 0."""
    import weakref

    import gymnasium as gym

    import rosebot.sim  # noqa: F401  (registers the environments)
    from rosebot.sim.envs import SERVO_ENV_ID

    env = gym.make(SERVO_ENV_ID)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    episodes = iter(range(1, 10**9))

    def rose_servo_step() -> object:
        a = rng.uniform(-1.0, 1.0, 7).astype(np.float32)
        a[6] = -1.0
        out = env.step(a)
        if out[2] or out[3]:
            env.reset(seed=next(episodes))
        return out

    weakref.finalize(rose_servo_step, env.close)
    return [("env.rose_servo_step", rose_servo_step)]
