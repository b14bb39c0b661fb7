"""The arm's trajectory over an episode, recorded for replay (``trajectory.npz``, ``rosebot view --episode``).

:class:`TrajectoryRecorder` is a step hook (see :func:`rosebot.sim.robot.execution.execute_plan`): every
``1 / rate_hz`` s of simulated time it samples the sim time, the arm's six joint angles, the moving jaw's
angle and the mower base's pose on the ground (x, y in the world frame, m; yaw about world z, rad). The base
only moves between executions (``Scene.move_base``), so the first sample after a move carries the new pose.
Cuts recompile the scene (severed pieces fall, frozen ones are welded): the trajectory holds none of that, so a
replay shows the bush as it stood before the first cut.

The file (``numpy.savez_compressed``): ``format`` (:data:`TRAJECTORY_FORMAT`), ``t_s`` (N,), ``q_rad`` (N, 6,
shoulder_pan .. wrist_3), ``jaw_rad`` (N,), ``base_xyyaw`` (N, 3), and the episode's ``seed`` and ``env``, which
rebuild its scene (:func:`rosebot.sim.episodes.episode.episode_scene`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rosebot.sim.errors import SimError
from rosebot.sim.world.scene import Scene

__all__ = ["TRAJECTORY_FILE", "TRAJECTORY_FORMAT", "TRAJECTORY_RATE_HZ", "Trajectory", "TrajectoryRecorder",
           "load_trajectory"]

#: The format string stored in every trajectory file.
TRAJECTORY_FORMAT = "rosebot.trajectory/1"
#: The file an episode writes its trajectory to, in its output folder.
TRAJECTORY_FILE = "trajectory.npz"
#: Samples per second of simulated time (Hz).
TRAJECTORY_RATE_HZ = 50.0


@dataclass(frozen=True)
class Trajectory:
    """An episode's recorded trajectory: sim time (s), arm and jaw angles (rad), base pose (world m, rad)."""

    t_s: np.ndarray
    q_rad: np.ndarray
    jaw_rad: np.ndarray
    base_xyyaw: np.ndarray
    seed: int
    env: str

    def __post_init__(self) -> None:
        n = len(self.t_s)
        shapes = {"t_s": (n,), "q_rad": (n, 6), "jaw_rad": (n,), "base_xyyaw": (n, 3)}
        for name, shape in shapes.items():
            a = getattr(self, name)
            if not isinstance(a, np.ndarray) or a.shape != shape:
                raise SimError(f"Trajectory.{name} must be an array of shape {shape}, got "
                               f"{getattr(a, 'shape', type(a).__name__)}")
            if not np.all(np.isfinite(a)):
                raise SimError(f"Trajectory.{name} must be finite")
        if n == 0:
            raise SimError("a Trajectory needs at least one sample")
        if np.any(np.diff(self.t_s) < 0):
            raise SimError("Trajectory.t_s must not decrease")

    @property
    def duration_s(self) -> float:
        """Return the sim time of the last sample (s)."""
        return float(self.t_s[-1])

    def at(self, t: float) -> tuple[np.ndarray, float, np.ndarray]:
        """Return (arm q (6,) rad, jaw angle rad, base x y yaw (3,) world m/rad) at sim time ``t`` (s).

        Joint and jaw angles are interpolated linearly between samples (held before the first and after the last);
        the base pose is that of the last sample at or before ``t``: the base jumps, it is not driven.
        """
        t = float(np.clip(t, self.t_s[0], self.t_s[-1]))
        q = np.array([np.interp(t, self.t_s, self.q_rad[:, j]) for j in range(6)])
        jaw = float(np.interp(t, self.t_s, self.jaw_rad))
        i = max(int(np.searchsorted(self.t_s, t, side="right")) - 1, 0)
        return q, jaw, self.base_xyyaw[i].copy()

    def save(self, path: str | Path) -> Path:
        """Return ``path`` after writing the trajectory there (compressed npz, whole or not at all)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp.npz")
        np.savez_compressed(tmp, format=np.array(TRAJECTORY_FORMAT), t_s=self.t_s, q_rad=self.q_rad,
                            jaw_rad=self.jaw_rad, base_xyyaw=self.base_xyyaw, seed=np.array(self.seed, np.int64),
                            env=np.array(self.env))
        os.replace(tmp, path)
        return path


class TrajectoryRecorder:
    """A step hook sampling ``scene``'s arm, jaw and base every 1/``rate_hz`` s of sim time (see the module docstring).

    The state at construction is the first sample.
    """

    def __init__(self, scene: Scene, seed: int, env: str, rate_hz: float = TRAJECTORY_RATE_HZ) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise SimError(f"rate_hz must be > 0 (Hz), got {rate_hz!r}")
        self.seed, self.env, self.rate_hz = int(seed), str(env), float(rate_hz)
        self._t: list[float] = []
        self._q: list[np.ndarray] = []
        self._jaw: list[float] = []
        self._base: list[tuple[float, float, float]] = []
        self._version = scene.version
        self.sample(scene)

    def __call__(self, scene: Scene, t: float) -> None:
        """Return None; as a step hook, sample when 1/rate_hz s of sim time (``scene.data.time``) has passed.

        A recompiled scene (a cut, a base move) is sampled at once when its base stands elsewhere.
        """
        moved = False
        if scene.version != self._version:
            self._version = scene.version
            moved = not np.allclose(scene.base_pose, self._base[-1])
        if moved or float(scene.data.time) - self._t[-1] >= 1.0 / self.rate_hz - 1e-9:
            self.sample(scene)

    def sample(self, scene: Scene) -> None:
        """Return None; append the state now (a time already sampled is sampled again only if the base moved)."""
        t, base = float(scene.data.time), scene.base_pose
        if self._t and t <= self._t[-1] and np.allclose(base, self._base[-1]):
            return
        self._t.append(max(t, self._t[-1]) if self._t else t)
        self._q.append(scene.data.qpos[scene.arm_qpos_adr].copy())
        self._jaw.append(float(scene.data.qpos[scene.jaw_qpos_adr]))
        self._base.append(base)

    @property
    def samples(self) -> int:
        """Return the number of samples recorded."""
        return len(self._t)

    def trajectory(self) -> Trajectory:
        """Return what was recorded as a Trajectory."""
        return Trajectory(np.array(self._t, dtype=float), np.array(self._q, dtype=float).reshape(-1, 6),
                          np.array(self._jaw, dtype=float), np.array(self._base, dtype=float).reshape(-1, 3),
                          self.seed, self.env)


def load_trajectory(path: str | Path) -> Trajectory:
    """Return the Trajectory in ``path`` (a ``trajectory.npz``); SimError naming the file when it is not one."""
    path = Path(path)
    if not path.is_file():
        raise SimError(f"{str(path)!r} is not a file; expected an episode's {TRAJECTORY_FILE}")
    try:
        with np.load(path, allow_pickle=False) as z:
            fmt = str(z["format"]) if "format" in z.files else None
            if fmt != TRAJECTORY_FORMAT:
                raise SimError(f"{str(path)!r} is not a rosebot trajectory (format {fmt!r}, expected "
                               f"{TRAJECTORY_FORMAT!r})")
            return Trajectory(z["t_s"].astype(float), z["q_rad"].astype(float), z["jaw_rad"].astype(float),
                              z["base_xyyaw"].astype(float), int(z["seed"]), str(z["env"]))
    except SimError:
        raise
    except (OSError, ValueError, KeyError) as e:
        raise SimError(f"{str(path)!r} is not a readable trajectory file ({type(e).__name__}: {e})") from None
