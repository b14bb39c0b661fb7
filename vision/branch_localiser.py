"""The simplest close look: refine an estimate of one branch from a depth image near it (pure numpy).

Given the left camera's z-depth image (m), its :class:`~rosebot.vision.camera.CameraModel` and an estimate of a
point on the branch with its tangent, in the camera's optical frame (x right, y down, z forward; m), the
localiser

1. back-projects the depth pixels round the estimate's projection that lie within ``search_m`` of the estimated
   branch line and within ``half_length_m`` of the point along it;
2. projects them onto the plane across the estimated tangent: a branch running along the estimate shows there as
   one compact blob, while a crossing branch or a leaf smears out; the densest blob (counts on a 1 mm grid,
   smoothed, weighted by a Gaussian prior of ``prior_m`` round the estimate) is the branch;
3. fits a line to that blob's points in 3-D (principal axis: the refined tangent, kept only within
   ``max_turn_rad`` of the estimate) and moves its centroid from the visible surface to the axis (by pi/4 of the
   radius, away from the camera: the mean depth offset of a cylinder's visible side);
4. returns the point of that line nearest the estimated point.

It sees what a depth sensor sees: nothing of colour or labels, so a leaf or another branch running alongside the
target within a few millimetres can win. Returns None when fewer than ``min_points`` pixels qualify.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError

__all__ = ["LocalisedBranch", "localise_branch"]

#: Grid cell (m) of the cross-section histogram.
_CELL_M = 0.001


@dataclass(frozen=True)
class LocalisedBranch:
    """A refined branch: axis point (camera frame, m), unit tangent, pixels used, rms distance to the axis (m)."""

    point: np.ndarray
    tangent: np.ndarray
    n_points: int
    rms_m: float


def _vec3(name: str, v: object, unit: bool = False) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise VisionError(f"{name} must be a finite 3-vector, got {v!r}")
    if unit:
        n = float(np.linalg.norm(a))
        if n < 1e-9:
            raise VisionError(f"{name} must be a non-zero direction, got {v!r}")
        a = a / n
    return a


def localise_branch(depth: np.ndarray, camera: CameraModel, point: object, tangent: object, diameter_m: float,
                    search_m: float = 0.015, half_length_m: float = 0.02, prior_m: float = 0.008,
                    max_turn_rad: float = 0.5, min_points: int = 6) -> LocalisedBranch | None:
    """Return the LocalisedBranch (camera frame, m) of the branch nearest the estimate in ``depth``, or None.

    ``depth`` is the (H, W) or (H, W, 1) z-depth image (m; non-finite or <= 0: nothing) of ``camera``;
    ``point``/``tangent`` the estimate (camera frame); ``diameter_m`` its diameter (m). See the module docstring.
    """
    z_img = np.asarray(depth, dtype=float)
    if z_img.ndim == 3 and z_img.shape[2] == 1:
        z_img = z_img[..., 0]
    if z_img.shape != (camera.height, camera.width):
        raise VisionError(f"depth must be the camera's ({camera.height}, {camera.width}) image, got {z_img.shape}")
    p0, t0 = _vec3("point", point), _vec3("tangent", tangent, unit=True)
    for name, v in (("diameter_m", diameter_m), ("search_m", search_m), ("half_length_m", half_length_m),
                    ("prior_m", prior_m), ("max_turn_rad", max_turn_rad)):
        if not (np.isfinite(v) and v > 0):
            raise VisionError(f"{name} must be a positive number, got {v!r}")
    if p0[2] <= 0.02:
        raise VisionError(f"point must lie in front of the camera (z > 0.02 m), got z = {p0[2]:.3f} m")
    # The pixels round the estimate: its segment's projection, widened by the search radius.
    ends = np.array([p0 - half_length_m * t0, p0 + half_length_m * t0])
    ends[:, 2] = np.maximum(ends[:, 2], 0.02)
    uv = camera.project(ends)
    pad = search_m * max(camera.fx, camera.fy) / max(min(ends[:, 2].min(), p0[2]), 0.02)
    u0, v0 = np.floor(uv.min(axis=0) - pad).astype(int)
    u1, v1 = np.ceil(uv.max(axis=0) + pad).astype(int)
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, camera.width - 1), min(v1, camera.height - 1)
    if u1 < u0 or v1 < v0:
        return None
    vv, uu = np.mgrid[v0:v1 + 1, u0:u1 + 1]
    z = z_img[v0:v1 + 1, u0:u1 + 1]
    ok = np.isfinite(z) & (z > 0)
    if np.count_nonzero(ok) < min_points:
        return None
    P = camera.backproject(uu[ok], vv[ok], z[ok])
    rel = P - p0
    along = rel @ t0
    across = rel - along[:, None] * t0
    near = (np.abs(along) <= half_length_m) & (np.linalg.norm(across, axis=1) <= search_m)
    if np.count_nonzero(near) < min_points:
        return None
    P, across = P[near], across[near]
    # The densest blob across the estimated tangent.
    e1 = np.cross(t0, [0.0, 0.0, 1.0]) if abs(t0[2]) < 0.9 else np.cross(t0, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(t0, e1)
    xy = np.column_stack([across @ e1, across @ e2])
    n = int(np.ceil(search_m / _CELL_M))
    edges = np.linspace(-n * _CELL_M, n * _CELL_M, 2 * n + 1)
    hist, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=[edges, edges])
    smooth = np.zeros_like(hist)
    padded = np.pad(hist, 1)
    for di in range(3):
        for dj in range(3):
            smooth += padded[di:di + hist.shape[0], dj:dj + hist.shape[1]]
    centres = 0.5 * (edges[:-1] + edges[1:])
    cx, cy = np.meshgrid(centres, centres, indexing="ij")
    score = smooth * np.exp(-(cx**2 + cy**2) / (2 * prior_m**2))
    i, j = np.unravel_index(int(np.argmax(score)), score.shape)
    if smooth[i, j] < min_points:
        return None
    radius = 0.5 * float(diameter_m)
    keep = np.hypot(xy[:, 0] - centres[i], xy[:, 1] - centres[j]) <= max(2.0 * radius, 0.003)
    if np.count_nonzero(keep) < min_points:
        return None
    Q = P[keep]
    c = Q.mean(axis=0)
    t = t0
    if np.count_nonzero(keep) >= 2 * min_points:
        _, s, vt = np.linalg.svd(Q - c, full_matrices=False)
        cand = vt[0] * np.sign(vt[0] @ t0 or 1.0)
        if s[0] > 2.0 * s[1] and np.arccos(np.clip(cand @ t0, -1.0, 1.0)) <= max_turn_rad:
            t = cand
    c = c + (np.pi / 4) * radius * c / np.linalg.norm(c)  # from the visible surface to the axis
    d = Q - c
    rms = float(np.sqrt(np.mean(np.sum((d - (d @ t)[:, None] * t) ** 2, axis=1))))
    foot = c + ((p0 - c) @ t) * t
    return LocalisedBranch(point=foot, tangent=t, n_points=int(np.count_nonzero(keep)), rms_m=rms)
