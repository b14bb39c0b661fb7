"""A localised or cut point's error against the ground-truth branch, split along the cut's own axes.

The cut frame at the branch: ``along the branch`` (its tangent at the nearest centreline point), ``along the
approach`` (the approach direction made perpendicular to it) and ``across the jaws`` (tangent x approach).
The lateral error and the tolerance are control's one definition (:func:`rosebot.control.accuracy.cut_error`);
the along-branch error is the arc length from the intended point. Points in the world frame, metres.
"""

from __future__ import annotations

import numpy as np

from rosebot.control.accuracy import cut_error, project_to_centreline

__all__ = ["error_split"]


def error_split(points_plant: np.ndarray, radii: np.ndarray, T_world_plant: np.ndarray, point_w: np.ndarray,
                target_w: np.ndarray, approach_w: np.ndarray, jaw_opening_m: float) -> dict:
    """Return the errors (m) of ``point_w`` against the branch (plant-frame centreline ``points_plant``/``radii``):
    lateral, along the branch, across the jaws, along the approach; its diameter, tolerance and the verdict."""
    T_pw = np.linalg.inv(T_world_plant)

    def to_p(p):
        return T_pw[:3, :3] @ np.asarray(p, float) + T_pw[:3, 3]

    P, r = np.asarray(points_plant, float), np.asarray(radii, float)
    q = to_p(point_w)
    err = cut_error(q, P, r, to_p(target_w), jaw_opening_m)
    s, _, _ = project_to_centreline(P, r, q)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    nearest = np.array([np.interp(s, arc, P[:, k]) for k in range(3)])
    i = int(np.clip(np.searchsorted(arc, s) - 1, 0, len(P) - 2))
    t = P[i + 1] - P[i]
    t /= np.linalg.norm(t)
    z = T_pw[:3, :3] @ np.asarray(approach_w, float)
    z -= np.dot(z, t) * t
    if np.linalg.norm(z) < 1e-9:  # an approach along the branch: no across/approach split
        z = np.cross(t, [1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.cross(t, [0.0, 1.0, 0.0])
    z /= np.linalg.norm(z)
    x = np.cross(t, z)
    e = q - nearest
    return {"lateral_m": err.lateral_m, "along_m": err.along_m, "across_jaws_m": abs(float(e @ x)),
            "along_approach_m": abs(float(e @ z)), "tolerance_m": err.tolerance_m, "diameter_m": err.diameter_m,
            "within_tolerance": bool(err.within_tolerance)}
