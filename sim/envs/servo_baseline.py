"""The scripted baseline of ``rosebot/RoseServo-v0``, the random policy beside it, and their measurement.

:class:`ScriptedServo` reads only what a policy is given: the observation (the target as the survey estimated
it, in the camera frame; the joints; the depth image) and the robot's calibration (its kinematics, the
camera's intrinsics and where the camera sits on the cutter). It keeps the estimate in the robot's base frame
(forward kinematics of the measured joints) and

1. turns the jaw hinge axis onto the estimated branch tangent while moving the jaw centre to a pre-cut point
   ``PRE_CUT_M`` before the branch along the current approach;
2. on the way, while the jaws are further than ``LOOK_UNTIL_M`` from it, takes a close look at every step: the
   depth round the estimate refines it (:func:`rosebot.vision.branch_localiser.localise_branch`, the survey
   estimate as the prior each time; the refined points are averaged);
3. at the pre-cut point goes straight in along the approach onto the refined branch axis, correcting sideways,
   and closes the jaws when their centre is on it.

Without ``depth`` in the observation it skips the looks and trusts the survey's estimate.

``python -m rosebot.sim.envs.servo_baseline --seeds 100-149 --season winter --json F`` runs a policy over reset
seeds and writes its success rate (see ``--help``); the seeds are ``env.reset(seed=s)``'s.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from rosebot.control.frames import CUT_SITE, LEFT_CAMERA_SITE
from rosebot.control.robot import Robot
from rosebot.sim.envs.servo_scene import PRE_CUT_M as SERVO_PRE_CUT_M
from rosebot.sim.errors import SimError

__all__ = ["LOOK_UNTIL_M", "PRE_CUT_M", "RandomPolicy", "ScriptedServo", "main", "run_policy"]

#: The pre-cut point: this far before the branch along the approach (m): the env keeps the straight path through
#: it clear.
PRE_CUT_M = SERVO_PRE_CUT_M
#: Close looks are taken while the jaw centre is further than this from the estimated branch (m).
LOOK_UNTIL_M = 0.07
#: Gains: the share of the error corrected per step (of 0.1 s), and the speeds used (m/s, rad/s).
GAIN = 0.6
IN_SPEED_M_S = 0.04
#: Aligned enough to go in: sideways error (m) and hinge angle (rad).
ALIGNED_M = 0.002
ALIGNED_RAD = np.deg2rad(3.0)
#: Close when the jaw centre is this near the branch axis (m).
CLOSE_AT_M = 0.0015


class ScriptedServo:
    """The scripted policy (see the module docstring): ``act(obs) -> action`` for one episode at a time."""

    def __init__(self, env, use_depth: bool = True) -> None:
        base = getattr(env, "unwrapped", env)
        self.camera = base.camera
        self.max_speed = float(base.max_speed_m_s)
        self.max_rate = float(base.max_rate_rad_s)
        self.auto_close = bool(base.auto_close)
        self.dt = 1.0 / float(base.metadata["render_fps"])
        self.robot = Robot()
        q = np.zeros(6)
        #: The left camera's pose in the cut_point frame (fixed: the rig is on the cutter).
        self.T_kc = np.linalg.inv(self.robot.fk(q, CUT_SITE)) @ self.robot.fk(q, LEFT_CAMERA_SITE)
        self.use_depth = bool(use_depth)
        self.reset()

    def reset(self) -> None:
        """Return None; forget the episode (call at every env reset)."""
        self._survey = None  # (point, tangent, diameter) in the base frame
        self._looks: list[np.ndarray] = []
        self._tangent = None
        self._phase = "approach"
        self.closing = False

    def _estimate(self, obs: dict, T_bk: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Return the branch estimate (base frame: point m, unit tangent, diameter m), refined by close looks."""
        T_bc = T_bk @ self.T_kc
        tgt = np.asarray(obs["target"], dtype=float)
        if self._survey is None:
            self._survey = (T_bc[:3, :3] @ tgt[:3] + T_bc[:3, 3], T_bc[:3, :3] @ tgt[3:6], float(tgt[6]))
        p, t, diameter = self._survey
        if self.use_depth and "depth" in obs:
            from rosebot.vision.branch_localiser import localise_branch

            T_cb = np.linalg.inv(T_bc)
            mean = np.mean(self._looks, axis=0) if self._looks else p
            if np.linalg.norm(mean - T_bk[:3, 3]) > LOOK_UNTIL_M and self._phase == "approach":
                p_c = T_cb[:3, :3] @ p + T_cb[:3, 3]
                if p_c[2] > 0.05:
                    seen = localise_branch(obs["depth"], self.camera, p_c, T_cb[:3, :3] @ t, diameter)
                    if seen is not None:
                        self._looks.append(T_bc[:3, :3] @ seen.point + T_bc[:3, 3])
                        self._tangent = T_bc[:3, :3] @ seen.tangent
            if self._looks:
                p = np.mean(self._looks, axis=0)
                t = self._tangent
        return p, t / np.linalg.norm(t), diameter

    def act(self, obs: dict) -> np.ndarray:
        """Return the action (float32, the env's action space) for observation ``obs``."""
        q = np.asarray(obs["joints"][:6], dtype=float)
        T_bk = self.robot.fk(q)
        p_b, t_b, _ = self._estimate(obs, T_bk)
        R_kb = T_bk[:3, :3].T
        p = R_kb @ (p_b - T_bk[:3, 3])  # the branch point in the cut_point frame
        t = R_kb @ t_b
        if t[1] < 0:
            t = -t
        ey, ez = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
        a = ez - (ez @ t) * t
        a /= np.linalg.norm(a)
        turn = np.cross(ey, t)  # rotates the hinge axis onto the tangent (|turn| = sin of the angle)
        angle = float(np.arcsin(np.clip(np.linalg.norm(turn), 0.0, 1.0)))
        w = turn / max(np.linalg.norm(turn), 1e-12) * min(GAIN * angle / self.dt, self.max_rate)
        if self._phase == "approach":
            goal = p - PRE_CUT_M * a
            if np.linalg.norm(goal) < ALIGNED_M and angle < ALIGNED_RAD:
                self._phase = "in"
        if self._phase == "in":  # onto the estimated axis: where along it no longer matters
            goal = p - (p @ t) * t
            if np.linalg.norm(goal) < CLOSE_AT_M or goal @ a < -CLOSE_AT_M:
                self.closing = True
        v = GAIN * goal / self.dt
        limit = self.max_speed if self._phase == "approach" else IN_SPEED_M_S
        if self._phase == "in":  # along the approach at the in-speed, sideways corrected fully
            along = float(np.clip(GAIN * (goal @ a) / self.dt, -limit, limit))
            v = along * a + GAIN * (goal - (goal @ a) * a) / self.dt
        speed = float(np.linalg.norm(v))
        if speed > self.max_speed:
            v *= self.max_speed / speed
        if self.closing:
            v, w = np.zeros(3), np.zeros(3)
        action = np.concatenate([v / self.max_speed, w / self.max_rate])
        if not self.auto_close:
            action = np.append(action, 1.0 if self.closing else -1.0)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


class RandomPolicy:
    """Uniform random actions from the env's action space, seeded."""

    def __init__(self, env, seed: int = 0) -> None:
        self.space = getattr(env, "unwrapped", env).action_space
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Return None (the random policy keeps nothing of an episode)."""

    def act(self, obs: dict) -> np.ndarray:
        """Return a uniform random action (float32)."""
        return self.rng.uniform(self.space.low, self.space.high).astype(np.float32)


def run_policy(env, policy, seeds: list[int], progress: bool = True, options: dict | None = None) -> dict:
    """Return {success_rate, episodes: [...]} of ``policy`` over reset ``seeds`` of ``env`` (a made RoseServo-v0)."""
    from tqdm import tqdm

    episodes = []
    bar = tqdm(seeds, desc="episodes", unit="ep", disable=not progress, file=sys.stderr)
    for seed in bar:
        t0 = time.perf_counter()
        obs, info = env.reset(seed=int(seed), options=options)
        policy.reset()
        ret, steps, done = 0.0, 0, False
        terminated = truncated = False
        while not done:
            obs, r, terminated, truncated, info = env.step(policy.act(obs))
            ret += r
            steps += 1
            done = terminated or truncated
        cut = info.get("cut", {})
        episodes.append({"seed": int(seed), "episode_seed": info["episode_seed"], "env": info["env"],
                         "season": info["season"], "success": bool(info["is_success"]), "return": float(ret),
                         "steps": steps, "terminated": bool(terminated), "outcome": cut.get("outcome", "none"),
                         "lateral_m": cut.get("lateral_m", -1.0), "along_m": cut.get("along_m", -1.0),
                         "target_diameter_m": info["target_diameter_m"], "instability": info.get("instability", ""),
                         "wall_s": time.perf_counter() - t0})
        rate = np.mean([e["success"] for e in episodes])
        bar.set_postfix(success=f"{100 * rate:.0f}%")
    n = len(episodes)
    return {"success_rate": float(np.mean([e["success"] for e in episodes])) if n else 0.0, "episodes": episodes,
            "mean_return": float(np.mean([e["return"] for e in episodes])) if n else 0.0}


def _seeds(text: str) -> list[int]:
    """Return the seeds of ``A-B`` (inclusive) or ``A,B,C``; SimError otherwise."""
    try:
        if "-" in text:
            a, b = (int(x) for x in text.split("-"))
            out = list(range(a, b + 1))
        else:
            out = [int(x) for x in text.split(",")]
    except ValueError:
        out = []
    if not out or min(out) < 0:
        raise SimError(f"--seeds must be A-B or A,B,C of integers >= 0, got {text!r}")
    return out


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise SimError(f"--image-size must be WxH pixels, e.g. 320x240, got {text!r}") from None
    return w, h


def main(argv: list[str] | None = None) -> int:
    """Return the exit status of measuring a policy on RoseServo-v0 (0; 2 on bad input)."""
    ap = argparse.ArgumentParser(prog="python -m rosebot.sim.envs.servo_baseline", description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="100-149", help="reset seeds, A-B inclusive or A,B,C (default 100-149)")
    ap.add_argument("--season", default="winter",
                    help="winter, spring, summer, autumn, or 'all' (each bush draws its own season)")
    ap.add_argument("--policy", choices=("scripted", "random"), default="scripted")
    ap.add_argument("--image-size", default="128x96", help="the wrist images, WxH px (default 128x96, the env's)")
    ap.add_argument("--no-depth", action="store_true", help="observe no depth (the scripted policy then trusts "
                                                            "the survey's estimate)")
    ap.add_argument("--target-noise-m", type=float, default=0.005, help="the survey estimate's noise (m, std)")
    ap.add_argument("--auto-close", action="store_true", help="the env closes the jaws when a branch is between them "
                                                              "(the action is the twist alone)")
    ap.add_argument("--json", type=Path, default=None, help="write the result here (JSON)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        import gymnasium as gym

        import rosebot.sim  # noqa: F401  (registers the environments)

        seeds = _seeds(args.seeds)
        season = None if args.season == "all" else args.season
        env = gym.make("rosebot/RoseServo-v0", season=season, image_size=_size(args.image_size),
                       depth=not args.no_depth, target_noise_m=args.target_noise_m, auto_close=args.auto_close)
        policy = ScriptedServo(env) if args.policy == "scripted" else RandomPolicy(env, seed=seeds[0])
        t0 = time.perf_counter()
        result = run_policy(env, policy, seeds, progress=not args.no_progress)
        env.close()
    except (SimError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    result = {"format": "rosebot.servo_baseline/1", "policy": args.policy, "season": args.season,
              "seeds": args.seeds, "image_size": list(_size(args.image_size)), "depth": not args.no_depth,
              "target_noise_m": args.target_noise_m, "auto_close": args.auto_close, "wall_s": time.perf_counter() - t0,
              **result}
    n_ok = sum(e["success"] for e in result["episodes"])
    print(f"{args.policy} policy, season {args.season}, seeds {args.seeds}: {n_ok}/{len(result['episodes'])} "
          f"succeeded ({100 * result['success_rate']:.0f} %), mean return {result['mean_return']:.2f}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_name(args.json.name + f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(result, indent=1))
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
