"""Where the mower parks: stand-offs around a bush, the first one seeded, the others to move to when needed.

A stand-off is the mower base's pose on the ground (world x, y in m, yaw in rad) with the arm's base frame
``distance_m`` from the bush's axis, on a bearing ``bearing_rad`` from the bush (0: the side the robot comes
from, -x in the world), the mower facing the bush. The environments keep that side of the bush clear of
scenery, so bearings stay within +-``MAX_BEARING_RAD``. When a cut or a view is out of the arm's reach from
where it stands, the episode moves the base to the nearest other stand-off (closer, or turned around the
bush) and tries again; the move is kinematic (the mower drives there; driving is not simulated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["DISTANCE_RANGE_M", "MAX_BEARING_RAD", "Standoff", "alternative_standoffs", "seeded_standoff"]

#: Distance (m) from the bush's axis to the arm's base frame: the arm reaches 0.85 m; bushes spread 0.1-0.4 m.
DISTANCE_RANGE_M = (0.50, 0.62)
#: How far round the bush (rad) the base may park, either side of the approach side.
MAX_BEARING_RAD = np.deg2rad(35.0)


@dataclass(frozen=True)
class Standoff:
    """A parking pose: distance (m) and bearing (rad) from the bush, and the base pose it gives (world)."""

    distance_m: float
    bearing_rad: float
    x: float
    y: float
    yaw: float

    def to_dict(self) -> dict:
        """Return the stand-off as a JSON-ready dict (m, rad; world frame)."""
        return {k: float(v) for k, v in self.__dict__.items()}


def _standoff(plant_xy: tuple[float, float], distance: float, bearing: float) -> Standoff:
    """Return the stand-off ``distance`` m from ``plant_xy`` on ``bearing`` rad (0 = towards -x)."""
    direction = np.array([-np.cos(bearing), -np.sin(bearing)])
    x, y = np.asarray(plant_xy, dtype=float) + distance * direction
    return Standoff(float(distance), float(bearing), float(x), float(y), float(bearing))


def seeded_standoff(rng: np.random.Generator, plant_xy: tuple[float, float]) -> Standoff:
    """Return the first stand-off of an episode, drawn from ``rng`` (distance and bearing uniform in their ranges)."""
    if not isinstance(rng, np.random.Generator):
        raise SimError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    d = float(rng.uniform(*DISTANCE_RANGE_M))
    b = float(rng.uniform(-0.5, 0.5) * MAX_BEARING_RAD)
    return _standoff(plant_xy, d, b)


def alternative_standoffs(current: Standoff, plant_xy: tuple[float, float],
                          target_xy: tuple[float, float] | None = None) -> list[Standoff]:
    """Return other stand-offs to try, best first: towards ``target_xy`` (a cut's world x, y), closer, further.

    Bearings are kept within +-MAX_BEARING_RAD; the current stand-off is not among them.
    """
    bearings = [current.bearing_rad]
    if target_xy is not None:
        v = np.asarray(target_xy, dtype=float) - np.asarray(plant_xy, dtype=float)
        if np.linalg.norm(v) > 0.02:  # face the side of the bush the cut is on
            toward = float(np.arctan2(-v[1], -v[0]))
            bearings.insert(0, float(np.clip(toward, -MAX_BEARING_RAD, MAX_BEARING_RAD)))
    bearings += [current.bearing_rad + s * np.deg2rad(25.0) for s in (1, -1)]
    out: list[Standoff] = []
    for b in bearings:
        b = float(np.clip(b, -MAX_BEARING_RAD, MAX_BEARING_RAD))
        for d in (current.distance_m - 0.08, current.distance_m, current.distance_m + 0.08):
            d = float(np.clip(d, DISTANCE_RANGE_M[0] - 0.08, DISTANCE_RANGE_M[1] + 0.08))
            s = _standoff(plant_xy, d, b)
            if abs(s.distance_m - current.distance_m) < 1e-6 and abs(s.bearing_rad - current.bearing_rad) < 1e-6:
                continue
            if any(abs(s.distance_m - o.distance_m) < 1e-6 and abs(s.bearing_rad - o.bearing_rad) < 1e-6
                   for o in out):
                continue
            out.append(s)
    return out
