"""Polyline helpers the rules share: arc length, points and tangents along a centreline, distances to samples.

Every point is in the plant model's frame (m). Cut errors against the ground truth are measured by the
control layer's one definition (``rosebot.control.accuracy``), not here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["arc_length", "point_at", "project_point", "resample", "tangent_at"]


def arc_length(points: np.ndarray) -> np.ndarray:
    """Return the (N,) cumulative arc length (m) of a polyline (N, 3) from its first point."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return np.zeros(len(p))
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def point_at(points: np.ndarray, radii: np.ndarray, s: float) -> tuple[np.ndarray, float]:
    """Return the centreline point (m) and radius (m) at arc length ``s`` (clamped to the polyline)."""
    p = np.asarray(points, dtype=float)
    arc = arc_length(p)
    s = float(np.clip(s, 0.0, arc[-1]))
    return np.array([np.interp(s, arc, p[:, k]) for k in range(3)]), float(np.interp(s, arc, radii))


def tangent_at(points: np.ndarray, s: float) -> np.ndarray:
    """Return the unit tangent at arc length ``s`` (the direction of growth, from base to tip)."""
    p = np.asarray(points, dtype=float)
    arc = arc_length(p)
    seg = np.diff(p, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    ok = np.flatnonzero(lengths > 1e-12)
    if ok.size == 0:
        return np.array([0.0, 0.0, 1.0])
    i = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1))
    i = int(ok[np.argmin(np.abs(ok - i))])
    return seg[i] / lengths[i]


def resample(points: np.ndarray, radii: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (points (K, 3), radii (K,)) every ``step_m`` (m) of arc along a polyline, both ends included."""
    p = np.asarray(points, dtype=float)
    arc = arc_length(p)
    if len(p) < 2 or arc[-1] <= 0:
        return p[:1].copy(), np.asarray(radii, dtype=float)[:1].copy()
    s = np.linspace(0.0, arc[-1], max(2, int(np.ceil(arc[-1] / step_m)) + 1))
    out = np.column_stack([np.interp(s, arc, p[:, k]) for k in range(3)])
    return out, np.interp(s, arc, np.asarray(radii, dtype=float))


def project_point(points: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """Return (arc length s (m), distance (m)) of the point of a polyline (N, 3) nearest to ``q`` (same frame)."""
    p = np.asarray(points, dtype=float)
    q = np.asarray(q, dtype=float)
    if len(p) < 2:
        return 0.0, float(np.linalg.norm(p[0] - q)) if len(p) else float("inf")
    a, seg = p[:-1], np.diff(p, axis=0)
    ll = np.einsum("ij,ij->i", seg, seg)
    t = np.clip(np.einsum("ij,ij->i", q - a, seg) / np.where(ll > 0, ll, 1.0), 0.0, 1.0)
    d = np.linalg.norm(a + t[:, None] * seg - q, axis=1)
    k = int(np.argmin(d))
    return float(arc_length(p)[k] + t[k] * np.sqrt(ll[k])), float(d[k])
