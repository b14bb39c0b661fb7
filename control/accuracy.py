"""The one definition of a cut's error and tolerance, used by every report (control, sim, closed loop).

At the moment the jaws close, the jaw centre (the ``cut_point`` frame's origin) is compared with the
ground-truth branch centreline:

* lateral error: the distance (m) from the jaw centre to the nearest centreline point;
* along error: the distance (m) along the centreline from that point to the intended cut point;
* tolerance: ``(jaw_opening - diameter) / 2`` (m), with the diameter at the nearest centreline point;
  the cut is within tolerance iff lateral <= tolerance, i.e. when the whole branch cross-section lies
  inside the jaw opening. The simulated jaws catch (and sever) a branch exactly then.

All points share one frame of the caller's choice (m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rosebot.control.cutter import load_cutter_geometry
from rosebot.control.errors import ControlError

__all__ = ["CutError", "cut_error", "cut_tolerance", "project_to_centreline"]


@dataclass(frozen=True)
class CutError:
    """A cut's errors (m): lateral to the centreline, along it to the target; branch diameter and tolerance (m)."""

    lateral_m: float
    along_m: float
    diameter_m: float
    tolerance_m: float

    def __post_init__(self) -> None:
        for name in ("lateral_m", "along_m", "diameter_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ControlError(f"CutError.{name} must be a finite distance >= 0 (m), got {v}")
        if not np.isfinite(self.tolerance_m):
            raise ControlError(f"CutError.tolerance_m must be finite (m), got {self.tolerance_m}")

    @property
    def within_tolerance(self) -> bool:
        """Return True when the whole branch cross-section lies inside the jaw opening (lateral <= tolerance)."""
        return self.lateral_m <= self.tolerance_m


def cut_tolerance(diameter_m: float, jaw_opening_m: float | None = None) -> float:
    """Return the largest lateral error (m) that keeps a branch of ``diameter_m`` inside the jaw opening (m)."""
    opening = load_cutter_geometry().jaw_opening_m if jaw_opening_m is None else float(jaw_opening_m)
    if not (np.isfinite(opening) and opening > 0):
        raise ControlError(f"jaw_opening_m must be positive (m), got {jaw_opening_m}")
    if not (np.isfinite(diameter_m) and diameter_m > 0):
        raise ControlError(f"diameter_m must be positive (m), got {diameter_m}")
    return (opening - float(diameter_m)) / 2.0


def _polyline(points: object, radii: object) -> tuple[np.ndarray, np.ndarray]:
    P = np.asarray(points, dtype=float)
    r = np.asarray(radii, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 2 or not np.all(np.isfinite(P)):
        raise ControlError(f"points must be a finite (N >= 2, 3) centreline (m), got shape {P.shape}")
    if r.shape != (len(P),) or not np.all(r > 0):
        raise ControlError(f"radii must be {len(P)} positive radii (m), got shape {r.shape}")
    return P, r


def project_to_centreline(points: object, radii: object, p: object) -> tuple[float, float, float]:
    """Return (arc length s (m), distance (m), radius (m)) of the centreline point nearest ``p``."""
    P, r = _polyline(points, radii)
    q = np.asarray(p, dtype=float)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        raise ControlError(f"p must be a finite 3-vector (m), got {p!r}")
    a, ab = P[:-1], np.diff(P, axis=0)
    L2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
    i = int(np.argmin(dist))
    arc = np.concatenate([[0.0], np.cumsum(np.sqrt(L2))])
    s = float(arc[i] + t[i] * (arc[i + 1] - arc[i]))
    return s, float(dist[i]), float(r[i] + t[i] * (r[i + 1] - r[i]))


def cut_error(jaw_centre: object, points: object, radii: object, target: object,
              jaw_opening_m: float | None = None) -> CutError:
    """Return the CutError of jaws closing at ``jaw_centre`` on the centreline ``points``/``radii`` (m).

    ``target`` is the intended cut point (m, same frame); its arc length is that of its own projection.
    """
    s, lateral, radius = project_to_centreline(points, radii, jaw_centre)
    s_target, _, _ = project_to_centreline(points, radii, target)
    diameter = 2.0 * radius
    return CutError(lateral_m=lateral, along_m=abs(s - s_target), diameter_m=diameter,
                    tolerance_m=cut_tolerance(diameter, jaw_opening_m))
