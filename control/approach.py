"""Which way to bring the open jaws to a cut: approach directions to try, best guess first.

All vectors share one frame of the caller's choice (the world or the robot base frame), metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rosebot.control.errors import ControlError

__all__ = ["approach_directions", "rank_approaches"]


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


def _point_segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the (P, S) distances (m) from every point to every segment a-b."""
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("pij,ij->pi", points[:, None, :] - a[None], ab) / L2[None], 0.0, 1.0)
    return np.linalg.norm(a[None] + t[..., None] * ab[None] - points[:, None, :], axis=2)


def rank_approaches(point: object, tangent: object, capsules: Sequence, shoulder: object, ignore: Sequence[str] = (),
                    preferred: Sequence[object] = (), n_around: int = 16, tilts_rad: Sequence[float] = (0.0, 0.5, -0.5),
                    corridor_m: tuple[float, float] = (0.20, 0.04), step_m: float = 0.004
                    ) -> list[tuple[np.ndarray, float]]:
    """Return (unit approach direction, clearance m) pairs for a cut at ``point``, most promising first.

    Candidates: ``preferred``, then ``n_around`` directions round the branch ``tangent`` tilted by ``tilts_rad``
    towards it. Each is judged by the clearance of the tool's corridor along it (from ``corridor_m[0]`` behind
    the jaw centre, where the wrist and camera are, to ``corridor_m[1]`` beyond it, the jaw tips) from every
    capsule (``rosebot.control.collision.Capsule``; other obstacles are left to the planner) not named in
    ``ignore``, and by how directly it points
    away from ``shoulder`` (an arm reaches out, not back). All vectors in one frame, metres.
    """
    point, tangent, shoulder = _vec("point", point), _vec("tangent", tangent), _vec("shoulder", shoulder)
    tangent = tangent / max(float(np.linalg.norm(tangent)), 1e-12)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tangent[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(tangent, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(tangent, e1)
    cands = [_vec(f"preferred[{k}]", p) for k, p in enumerate(preferred)]
    for tilt in tilts_rad:
        for phi in 2 * np.pi * np.arange(n_around) / n_around:
            cands.append(np.cos(tilt) * (np.cos(phi) * e1 + np.sin(phi) * e2) + np.sin(tilt) * tangent)
    keep = [c for c in capsules if c.name not in set(ignore) and hasattr(c, "p0")]  # capsules only
    a = np.array([c.p0 for c in keep]).reshape(-1, 3)
    b = np.array([c.p1 for c in keep]).reshape(-1, 3)
    r = np.array([c.radius for c in keep])
    out = []
    outward = point - shoulder
    outward = outward / max(float(np.linalg.norm(outward)), 1e-12)
    s = np.arange(-corridor_m[0], corridor_m[1] + 1e-9, step_m)
    for k, d in enumerate(cands):
        n = float(np.linalg.norm(d))
        if n < 1e-9:
            continue
        d = d / n
        if np.linalg.norm(d - np.dot(d, tangent) * tangent) < np.sin(np.deg2rad(15.0)):
            continue
        clearance = float("inf")
        if len(keep):
            pts = point[None] + s[:, None] * d[None]
            clearance = float((_point_segment_distances(pts, a, b) - r[None]).min())
        # Preferred directions first among equals; then clearance, then reaching out rather than back.
        out.append((d, clearance, k < len(preferred), float(np.dot(d, outward))))
    out.sort(key=lambda x: (-(min(x[1], 0.02)), not x[2], -x[3]))
    return [(d, c) for d, c, _, _ in out]
