"""Trajectory pieces: Ruckig joint motions, splined Cartesian paths, jaw ramps, and the Plan that chains them.

Ruckig Community has no intermediate waypoints, so every segment starts and ends at rest and they chain.
Velocity, acceleration and jerk limits are the arm's (``Robot.limits``, read from the MJCF); angles are
in rad, times in s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory
from scipy.interpolate import CubicSpline

from rosebot.control.errors import ControlError
from rosebot.control.robot import MotionLimits

__all__ = [
    "JawSegment",
    "JointSegment",
    "LimitReport",
    "PathSegment",
    "Plan",
    "Segment",
    "TrajectorySamples",
    "check_limits",
    "jaw_motion",
    "joint_motion",
    "path_profile",
    "segment_from_dict",
]


@dataclass(frozen=True)
class Segment:
    """Base of one trajectory piece: a name, a duration (s) and a constant or ramped jaw reference (rad)."""

    name: str
    duration: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ControlError(f"{type(self).__name__}.name must be a non-empty string, got {self.name!r}")
        if not (np.isfinite(self.duration) and self.duration >= 0):
            raise ControlError(f"{type(self).__name__}.duration must be >= 0 (s), got {self.duration}")
        for f in ("trajectory", "spline", "profile", "q"):
            if hasattr(self, f) and getattr(self, f) is None:
                raise ControlError(f"{type(self).__name__}.{f} is required")

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q rad, qd rad/s, qdd rad/s^2) at time ``t`` (s) from the segment start (clamped)."""
        raise NotImplementedError

    def jaw(self, t: float) -> float:
        """Return the jaw angle reference (rad) at time ``t`` (s) from the segment start."""
        raise NotImplementedError

    def states(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q, qd, qdd), each (K, 6) in rad units, at the K segment times ``ts`` (s)."""
        rows = [self.state(float(t)) for t in ts]
        return tuple(np.array([r[k] for r in rows]).reshape(-1, 6) for k in range(3))

    @property
    def q_start(self) -> np.ndarray:
        """Return the joint angles (rad) at the segment start."""
        return self.state(0.0)[0]

    @property
    def q_end(self) -> np.ndarray:
        """Return the joint angles (rad) at the segment end."""
        return self.state(self.duration)[0]


@dataclass(frozen=True)
class JointSegment(Segment):
    """A Ruckig state-to-state joint motion (jerk-limited, time-optimal, all joints synchronised)."""

    trajectory: Trajectory = field(repr=False, default=None)
    jaw_angle: float = 0.0
    #: The velocity, acceleration and jerk limits (rad/s, rad/s^2, rad/s^3) Ruckig planned with, (3, 6).
    limits: np.ndarray | None = field(repr=False, default=None)

    def to_dict(self) -> dict:
        """Return the segment as a JSON-ready dict from which :func:`segment_from_dict` replans it exactly."""
        if self.limits is None:
            raise ControlError(f"JointSegment {self.name!r} does not know the limits it was planned with")
        return {"type": "joint", "name": self.name, "duration_s": self.duration, "q0": self.q_start.tolist(),
                "q1": self.q_end.tolist(), "v_max": self.limits[0].tolist(), "a_max": self.limits[1].tolist(),
                "j_max": self.limits[2].tolist(), "jaw_angle": self.jaw_angle}

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q rad, qd rad/s, qdd rad/s^2) at time ``t`` (s) of the Ruckig profile."""
        p, v, a = self.trajectory.at_time(float(np.clip(t, 0.0, self.duration)))
        return np.array(p), np.array(v), np.array(a)

    def jaw(self, t: float) -> float:
        """Return the (constant) jaw angle reference (rad)."""
        return self.jaw_angle


@dataclass(frozen=True)
class PathSegment(Segment):
    """A joint path q(s) splined through IK samples of a Cartesian line, timed by a 1-DOF Ruckig s(t)."""

    spline: CubicSpline = field(repr=False, default=None)
    profile: Trajectory = field(repr=False, default=None)
    length_m: float = 0.0
    reverse: bool = False
    jaw_angle: float = 0.0
    #: The IK samples the spline goes through: arc lengths (K,) m and joint angles (K, 6) rad.
    knots_s: np.ndarray | None = field(repr=False, default=None)
    knots_q: np.ndarray | None = field(repr=False, default=None)
    #: The 1-DOF profile's limits on the arc length: speed (m/s), acceleration (m/s^2), jerk (m/s^3).
    profile_limits: tuple[float, float, float] | None = None

    def to_dict(self) -> dict:
        """Return the segment as a JSON-ready dict from which :func:`segment_from_dict` rebuilds it exactly."""
        if self.knots_s is None or self.profile_limits is None:
            raise ControlError(f"PathSegment {self.name!r} does not know the samples it was splined through")
        return {"type": "path", "name": self.name, "duration_s": self.duration, "length_m": self.length_m,
                "reverse": bool(self.reverse), "jaw_angle": self.jaw_angle, "knots_s": self.knots_s.tolist(),
                "knots_q": self.knots_q.tolist(), "profile_limits": list(self.profile_limits)}

    def _s(self, t: float) -> tuple[float, float, float]:
        p, v, a = self.profile.at_time(float(np.clip(t, 0.0, self.duration)))
        if self.reverse:
            return self.length_m - p[0], -v[0], -a[0]
        return p[0], v[0], a[0]

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q rad, qd rad/s, qdd rad/s^2) at time ``t`` (s) along the path."""
        s, sd, sdd = self._s(t)
        s = float(np.clip(s, 0.0, self.length_m))
        q, dq, ddq = self.spline(s), self.spline(s, 1), self.spline(s, 2)
        return q, dq * sd, ddq * sd * sd + dq * sdd

    def jaw(self, t: float) -> float:
        """Return the (constant) jaw angle reference (rad)."""
        return self.jaw_angle

    def states(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q, qd, qdd), each (K, 6) in rad units, at the K segment times ``ts`` (s)."""
        s, sd, sdd = np.array([self._s(float(t)) for t in ts]).reshape(-1, 3).T
        s = np.clip(s, 0.0, self.length_m)
        dq, ddq = self.spline(s, 1), self.spline(s, 2)
        return self.spline(s), dq * sd[:, None], ddq * (sd * sd)[:, None] + dq * sdd[:, None]

    def reversed(self, name: str) -> PathSegment:
        """Return the same path run backwards under the name ``name``."""
        return PathSegment(name, self.duration, self.spline, self.profile, self.length_m, not self.reverse,
                           self.jaw_angle, self.knots_s, self.knots_q, self.profile_limits)


@dataclass(frozen=True)
class JawSegment(Segment):
    """The arm holds still while the jaw moves from ``jaw_from`` to ``jaw_to`` (rad) on a quintic ramp."""

    q: np.ndarray = None
    jaw_from: float = 0.0
    jaw_to: float = 0.0

    def to_dict(self) -> dict:
        """Return the segment as a JSON-ready dict (rad, s)."""
        return {"type": "jaw", "name": self.name, "duration_s": self.duration, "q": np.asarray(self.q).tolist(),
                "jaw_from": self.jaw_from, "jaw_to": self.jaw_to}

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q rad, 0, 0): the arm does not move."""
        z = np.zeros(6)
        return np.array(self.q), z, z.copy()

    def jaw(self, t: float) -> float:
        """Return the jaw angle reference (rad) at time ``t`` (s) of the ramp."""
        u = float(np.clip(t / self.duration, 0.0, 1.0)) if self.duration > 0 else 1.0
        return self.jaw_from + (self.jaw_to - self.jaw_from) * (10 * u**3 - 15 * u**4 + 6 * u**5)


@dataclass(frozen=True)
class TrajectorySamples:
    """A plan sampled every ``dt`` (s): times t (K,), q/qd/qdd (K, 6) in rad units, jaw (K,), segment (K,)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    jaw: np.ndarray
    segment: np.ndarray


@dataclass(frozen=True)
class Plan:
    """Segments executed one after another; times are from the plan start (s)."""

    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        if not segs or not all(isinstance(s, Segment) for s in segs):
            raise ControlError("Plan.segments must be a non-empty sequence of Segment")
        for a, b in zip(segs[:-1], segs[1:], strict=False):
            gap = float(np.max(np.abs(a.q_end - b.q_start)))
            if gap > 1e-6:
                raise ControlError(f"Plan.segments {a.name!r} -> {b.name!r} do not chain: joint gap {gap:.2e} rad")
        object.__setattr__(self, "segments", segs)
        object.__setattr__(self, "_starts", np.cumsum([0.0] + [s.duration for s in segs]))

    @property
    def duration(self) -> float:
        """Return the total duration (s)."""
        return float(self._starts[-1])

    @property
    def starts(self) -> np.ndarray:
        """Return the start time (s) of every segment, then the end time."""
        return self._starts.copy()

    def segment_index(self, t: float) -> int:
        """Return the index of the segment running at plan time ``t`` (s)."""
        k = int(np.searchsorted(self._starts, t, side="right") - 1)
        return int(np.clip(k, 0, len(self.segments) - 1))

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Return (q rad, qd rad/s, qdd rad/s^2, jaw rad) at plan time ``t`` (s)."""
        k = self.segment_index(t)
        seg = self.segments[k]
        tl = t - self._starts[k]
        q, qd, qdd = seg.state(tl)
        return q, qd, qdd, seg.jaw(tl)

    def to_dict(self) -> dict:
        """Return the plan as a JSON-ready dict: its segments in order (rad, s, m)."""
        return {"segments": [s.to_dict() for s in self.segments], "duration_s": self.duration}

    @classmethod
    def from_dict(cls, d: dict) -> Plan:
        """Return the Plan of :meth:`to_dict`'s dict, every segment rebuilt (Ruckig replans the same profiles)."""
        return cls(tuple(segment_from_dict(s) for s in d["segments"]))

    def sample(self, dt: float) -> TrajectorySamples:
        """Return the plan sampled every ``dt`` (s), both ends included."""
        if not (np.isfinite(dt) and dt > 0):
            raise ControlError(f"dt must be positive (s), got {dt}")
        n = int(np.floor(self.duration / dt + 1e-9)) + 1
        ts = np.arange(n) * dt
        if ts[-1] < self.duration - 1e-12:
            ts = np.append(ts, self.duration)
        seg = np.clip(np.searchsorted(self._starts, ts, side="right") - 1, 0, len(self.segments) - 1)
        Q, QD, QDD = np.zeros((len(ts), 6)), np.zeros((len(ts), 6)), np.zeros((len(ts), 6))
        J = np.zeros(len(ts))
        for k, sg in enumerate(self.segments):
            idx = np.nonzero(seg == k)[0]
            if len(idx) == 0:
                continue
            local = ts[idx] - self._starts[k]
            Q[idx], QD[idx], QDD[idx] = sg.states(local)
            J[idx] = [sg.jaw(float(t)) for t in local]
        return TrajectorySamples(ts, Q, QD, QDD, J, seg)


@dataclass(frozen=True)
class LimitReport:
    """Largest sampled |value| / limit of velocity, acceleration, jerk (1 = at the limit); position in range."""

    velocity_ratio: float
    acceleration_ratio: float
    jerk_ratio: float
    within_position_limits: bool

    @property
    def ok(self) -> bool:
        """Return True when every sampled quantity stays within its limit (1e-6 relative slack)."""
        return self.within_position_limits and max(
            self.velocity_ratio, self.acceleration_ratio, self.jerk_ratio) <= 1.0 + 1e-6


def _samples_limits(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                    limits: MotionLimits) -> LimitReport:
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None] if len(t) > 1 else np.zeros((0, 6))
    return LimitReport(
        velocity_ratio=float(np.max(np.abs(qd) / limits.v_max)),
        acceleration_ratio=float(np.max(np.abs(qdd) / limits.a_max)),
        jerk_ratio=float(np.max(np.abs(jerk) / limits.j_max)) if len(jerk) else 0.0,
        within_position_limits=bool(np.all(q >= limits.q_min - 1e-9) and np.all(q <= limits.q_max + 1e-9)),
    )


def check_limits(plan: Plan | Segment, limits: MotionLimits, dt: float = 1e-3) -> LimitReport:
    """Return the LimitReport of ``plan`` sampled every ``dt`` (s); jerk by finite differences."""
    p = plan if isinstance(plan, Plan) else Plan((plan,))
    s = p.sample(dt)
    return _samples_limits(s.t, s.q, s.qd, s.qdd, limits)


def joint_motion(q0: object, q1: object, limits: MotionLimits, name: str = "move",
                 jaw_angle: float = 0.0) -> JointSegment:
    """Return the Ruckig time-optimal rest-to-rest JointSegment from ``q0`` to ``q1`` (rad) within ``limits``."""
    a, b = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    for nm, v in (("q0", a), ("q1", b)):
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise ControlError(f"{nm} must be 6 finite joint angles (rad), got {v!r}")
        if np.any(v < limits.q_min - 1e-9) or np.any(v > limits.q_max + 1e-9):
            raise ControlError(f"{nm} must lie within the joint ranges, got {v.tolist()}")
    inp = InputParameter(6)
    inp.current_position = a.tolist()
    inp.current_velocity = [0.0] * 6
    inp.current_acceleration = [0.0] * 6
    inp.target_position = b.tolist()
    inp.target_velocity = [0.0] * 6
    inp.target_acceleration = [0.0] * 6
    inp.max_velocity = limits.v_max.tolist()
    inp.max_acceleration = limits.a_max.tolist()
    inp.max_jerk = limits.j_max.tolist()
    traj = Trajectory(6)
    result = Ruckig(6).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise ControlError(f"Ruckig could not plan {name!r} from {a.tolist()} to {b.tolist()}: {result}")
    return JointSegment(name, float(traj.duration), traj, float(jaw_angle),
                        np.array([limits.v_max, limits.a_max, limits.j_max], dtype=float))


def jaw_motion(q: object, jaw_from: float, jaw_to: float, duration: float, name: str) -> JawSegment:
    """Return a JawSegment holding the arm at ``q`` (rad) while the jaw goes ``jaw_from`` -> ``jaw_to`` (rad)."""
    q = np.array(q, dtype=float)
    if q.shape != (6,):
        raise ControlError(f"q must have shape (6,), got {q.shape}")
    if not (np.isfinite(duration) and duration > 0):
        raise ControlError(f"duration must be positive (s), got {duration}")
    q.setflags(write=False)
    return JawSegment(name, float(duration), q, float(jaw_from), float(jaw_to))


def path_profile(length_m: float, v: float, a: float, j: float, name: str = "path") -> Trajectory:
    """Return the 1-DOF Ruckig rest-to-rest profile of the arc length 0 -> ``length_m`` (m) within v, a, j."""
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [float(length_m)]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [float(v)], [float(a)], [float(j)]
    prof = Trajectory(1)
    if Ruckig(1).calculate(inp, prof) not in (Result.Working, Result.Finished):
        raise ControlError(f"{name}: Ruckig failed on the path profile (v={v}, a={a}, j={j})")
    return prof


def segment_from_dict(d: dict) -> Segment:
    """Return the Segment described by a segment's ``to_dict`` dict (replanned; checked against its duration)."""
    kind = d.get("type")
    if kind == "joint":
        lim = MotionLimits(np.full(6, -1e9), np.full(6, 1e9), d["v_max"], d["a_max"], d["j_max"], 500.0)
        seg = joint_motion(d["q0"], d["q1"], lim, d["name"], d["jaw_angle"])
    elif kind == "path":
        s, q = np.asarray(d["knots_s"], dtype=float), np.asarray(d["knots_q"], dtype=float)
        v, a, j = (float(x) for x in d["profile_limits"])
        prof = path_profile(d["length_m"], v, a, j, d["name"])
        seg = PathSegment(d["name"], float(prof.duration), CubicSpline(s, q, axis=0), prof, float(d["length_m"]),
                          bool(d["reverse"]), float(d["jaw_angle"]), s, q, (v, a, j))
    elif kind == "jaw":
        seg = jaw_motion(d["q"], d["jaw_from"], d["jaw_to"], d["duration_s"], d["name"])
    else:
        raise ControlError(f"segment type must be 'joint', 'path' or 'jaw', got {kind!r}")
    if abs(seg.duration - float(d["duration_s"])) > 1e-9:
        raise ControlError(f"segment {d['name']!r} replans to {seg.duration} s, not the recorded {d['duration_s']} s")
    return seg
