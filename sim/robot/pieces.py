"""A cut-off piece as a rigid body: capsules along its branches for contact, mass and inertia from their wood.

MuJoCo handles capsule-plane contact well; a piece's branch meshes are curved tubes whose convex hulls
make poor, jittery contacts, so the meshes are drawn and the capsules collide. Mass and inertia are those
of the capsules' cylinders filled with fresh rose wood (``WOOD_DENSITY``), summed with the parallel-axis
theorem about the piece's centre of mass: a 10 cm twig of 2 mm radius weighs about 1 g, as it should.
Everything is in the frame of the given points (the plant frame for a piece still standing where it was cut).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_skeleton import PlantSkeleton

__all__ = ["WOOD_DENSITY", "PieceBody", "piece_body", "piece_capsules"]

#: Fresh rose wood (kg/m^3): green stems of woody shrubs are 0.8-1.0 g/cm^3.
WOOD_DENSITY = 900.0


@dataclass(frozen=True)
class PieceBody:
    """Capsules (start (K, 3) m, end (K, 3) m, radius (K,) m), mass (kg), centre of mass (m), inertia (kg m^2).

    ``inertia`` is the 3x3 inertia tensor about the centre of mass, axes of the points' frame.
    """

    starts: np.ndarray
    ends: np.ndarray
    radii: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def principal(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (principal moments (3,) kg m^2, quaternion w x y z of the principal axes in the points' frame)."""
        w, V = np.linalg.eigh(self.inertia)
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        return w, _quat_from_matrix(V)


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Return the unit quaternion (w, x, y, z) of the rotation matrix ``R``."""
    tr = float(np.trace(R))
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-12))
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q)


def piece_capsules(skeleton: PlantSkeleton, max_segment_m: float = 0.04) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (starts (K, 3), ends (K, 3), radii (K,)) in metres: capsules along every branch of ``skeleton``.

    Each branch's centreline is cut into pieces of at most ``max_segment_m`` of arc; a capsule takes the
    mean radius of the samples it covers.
    """
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    if not max_segment_m > 0:
        raise SimError(f"max_segment_m must be > 0 (m), got {max_segment_m}")
    starts, ends, radii = [], [], []
    for b in skeleton.branches:
        arc = b.arc_length
        n = max(1, int(np.ceil(arc[-1] / max_segment_m)))
        cuts = np.linspace(0.0, arc[-1], n + 1)
        for s0, s1 in zip(cuts[:-1], cuts[1:], strict=True):
            p0, _ = b.point_at(float(s0))
            p1, _ = b.point_at(float(s1))
            inside = (arc >= s0) & (arc <= s1)
            r = float(np.mean(b.radii[inside])) if inside.any() else b.point_at(0.5 * (s0 + s1))[1]
            starts.append(p0)
            ends.append(p1)
            radii.append(r)
    return np.asarray(starts), np.asarray(ends), np.asarray(radii)


def piece_body(skeleton: PlantSkeleton, density: float = WOOD_DENSITY, max_segment_m: float = 0.04) -> PieceBody:
    """Return the PieceBody of ``skeleton``: its capsules, and the mass and inertia of their wood (SI units)."""
    if not (np.isfinite(density) and density > 0):
        raise SimError(f"density must be > 0 (kg/m^3), got {density}")
    a, b, r = piece_capsules(skeleton, max_segment_m)
    axis = b - a
    length = np.linalg.norm(axis, axis=1)
    masses = density * np.pi * r**2 * length
    centres = 0.5 * (a + b)
    mass = float(masses.sum())
    com = (masses[:, None] * centres).sum(axis=0) / mass
    inertia = np.zeros((3, 3))
    for m, c, d, L, rad in zip(masses, centres, axis, length, r, strict=True):
        u = d / L if L > 0 else np.array([0.0, 0.0, 1.0])
        axial, transverse = 0.5 * m * rad**2, m * (3 * rad**2 + L**2) / 12.0  # solid cylinder about its centre
        own = transverse * np.eye(3) + (axial - transverse) * np.outer(u, u)
        off = c - com
        inertia += own + m * (np.dot(off, off) * np.eye(3) - np.outer(off, off))
    return PieceBody(a, b, r, mass, com, inertia)
