"""Ground truth of a view: the plant's skeleton in the camera frame and the 2D skeleton of its visible branches."""

from __future__ import annotations

import numpy as np

from rosebot.vision.camera import CameraModel

__all__ = ["skeleton_in_camera", "visible_skeleton"]

#: Tallest prickle or bud on a branch (m): a visible surface may be this much nearer than the tube's.
_PRICKLE = 0.008


def skeleton_in_camera(points_world: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Return the (N, 5) skeleton rows (x, y, z in the left optical frame m, radius m, id) from world rows."""
    T = np.linalg.inv(T_world_cam)
    cam = points_world[:, :3] @ T[:3, :3].T + T[:3, 3]
    return np.column_stack([cam, points_world[:, 3:]])


def visible_skeleton(skeleton_cam: np.ndarray, camera: CameraModel, labels: np.ndarray, depth: np.ndarray,
                     label_offset: int = 0) -> np.ndarray:
    """Return the uint8 {0, 255} image of the visible centrelines: projected, label and depth agreeing, thinned."""
    from skimage.morphology import skeletonize

    h, w = camera.shape
    out = np.zeros((h, w), dtype=bool)
    ids = skeleton_cam[:, 4].astype(np.int64)
    z = skeleton_cam[:, 2]
    # Every segment of one branch with both ends in front of the camera, all branches at once.
    seg = np.flatnonzero((ids[:-1] == ids[1:]) & (z[:-1] > 0.01) & (z[1:] > 0.01))
    if len(seg) == 0:
        return out.astype(np.uint8)
    a, b = skeleton_cam[seg], skeleton_cam[seg + 1]
    pa, pb = camera.project(a[:, :3]), camera.project(b[:, :3])
    steps = np.clip(np.ceil(np.linalg.norm(pb - pa, axis=1) / 0.4).astype(int), 1, 4000)
    starts = np.concatenate([[0], np.cumsum(steps)[:-1]])
    k = np.repeat(np.arange(len(seg)), steps)
    t = np.arange(int(steps.sum())) - np.repeat(starts, steps)
    t = t / np.repeat(steps, steps)
    p3 = a[k, :4] + t[:, None] * (b[k, :4] - a[k, :4])
    last = np.flatnonzero(np.append(ids[seg[1:]] != ids[seg[:-1]], True))  # each branch's last segment
    p3 = np.vstack([p3, b[last, :4]])
    bid = np.concatenate([ids[seg][k], ids[seg][last]])
    uv = camera.project(p3[:, :3])
    u, v = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    u, v, p3, bid = u[inside], v[inside], p3[inside], bid[inside]
    own = labels[v, u] == bid + label_offset
    d = depth[v, u]
    r = p3[:, 3]
    tol = np.maximum(0.003, 0.01 * p3[:, 2])
    agree = (d >= p3[:, 2] - 2 * r - _PRICKLE - tol) & (d <= p3[:, 2] + tol)
    keep = own & agree
    out[v[keep], u[keep]] = True
    return (skeletonize(out) * 255).astype(np.uint8)
