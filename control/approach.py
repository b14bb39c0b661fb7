"""Which way to bring the open jaws to a cut: approach directions to try, best guess first.

All vectors share one frame of the caller's choice (the world or the robot base frame), metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rosebot.control.errors import ControlError

__all__ = ["approach_directions"]


def _vec(name: str, v: object) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ControlError(f"{name} must be a finite 3-vector, got {v!r}")
    return a


def approach_directions(point: object, tangent: object, shoulder: object, plant_axis: object,
                        preferred: Sequence[object] = (), min_angle_to_tangent_rad: float = np.deg2rad(15.0),
                        min_separation_rad: float = np.deg2rad(30.0)) -> list[np.ndarray]:
    """Return unit approach directions to try for a cut at ``point`` on a branch with ``tangent``.

    First the ``preferred`` ones (e.g. a rule's), then from the shoulder towards the point, from outside the
    bush towards its vertical axis through ``plant_axis``, and from above. Directions within
    ``min_angle_to_tangent_rad`` of the branch tangent, or within ``min_separation_rad`` of one already
    listed, are left out.
    """
    point, tangent = _vec("point", point), _vec("tangent", tangent)
    shoulder, plant_axis = _vec("shoulder", shoulder), _vec("plant_axis", plant_axis)
    n_t = float(np.linalg.norm(tangent))
    if n_t < 1e-9:
        raise ControlError("tangent must be a non-zero direction")
    tangent = tangent / n_t
    radial = point - plant_axis
    radial[2] = 0.0
    out: list[np.ndarray] = []
    candidates = [_vec(f"preferred[{k}]", p) for k, p in enumerate(preferred)]
    candidates += [point - shoulder, -radial, np.array([0.0, 0.0, -1.0])]
    sin_min, cos_sep = np.sin(min_angle_to_tangent_rad), np.cos(min_separation_rad)
    for d in candidates:
        n = float(np.linalg.norm(d))
        if n < 1e-6:
            continue
        d = d / n
        if np.linalg.norm(d - np.dot(d, tangent) * tangent) < sin_min:
            continue
        if any(np.dot(d, e) > cos_sep for e in out):
            continue
        out.append(d)
    return out
