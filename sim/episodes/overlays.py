"""Drawing on video frames: where world points fall in a camera's image, and lines, markers and text on it.

Images are RGB uint8 (H, W, 3), drawn in place with OpenCV; colours are RGB tuples. Camera poses are the
optical frame (x right, y down, z forward) in the world (4x4, m); intrinsics are 3x3 pixel matrices with the
pixel-centre convention of :class:`rosebot.vision.camera.CameraModel` (a pixel centre at integer u, v).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["FONT", "ascii_text", "draw_marker", "draw_polyline", "draw_text", "fit_text", "free_camera_intrinsics",
           "free_camera_pose", "project_points", "text_width"]

FONT = cv2.FONT_HERSHEY_SIMPLEX
#: Points nearer the camera than this (m, along its z) are not drawn.
NEAR_M = 0.02
# Words OpenCV's Hershey fonts cannot draw, in ASCII.
_ASCII = {"\u2014": "-", "\u2013": "-", "\u2212": "-", "\u00b0": " deg", "\u00d7": "x", "\u2019": "'", "\u2018": "'",
          "\u201c": '"', "\u201d": '"', "\u2026": "...", "\u00b1": "+-", "\u2264": "<=", "\u2265": ">=", "\u2248": "~"}


def free_camera_pose(lookat, distance: float, azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Return the optical-frame world pose (4x4, m) of MuJoCo's free camera at these parameters (degrees).

    MuJoCo puts the free camera ``distance`` behind ``lookat`` along its forward axis
    (cos el cos az, cos el sin az, sin el), with its up axis in the vertical plane through it.
    """
    a, e = np.deg2rad(float(azimuth_deg)), np.deg2rad(float(elevation_deg))
    forward = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    up = np.array([-np.sin(e) * np.cos(a), -np.sin(e) * np.sin(a), np.cos(e)])
    T = np.eye(4)
    T[:3, :3] = np.stack([np.cross(forward, up), -up, forward], axis=1)
    T[:3, 3] = np.asarray(lookat, dtype=float) - float(distance) * forward
    return T


def free_camera_intrinsics(fovy_deg: float, width: int, height: int) -> np.ndarray:
    """Return the 3x3 intrinsics (px) of a free camera with vertical field of view ``fovy_deg`` in a W x H image."""
    f = 0.5 * height / np.tan(np.deg2rad(float(fovy_deg)) / 2.0)
    return np.array([[f, 0.0, width / 2.0 - 0.5], [0.0, f, height / 2.0 - 0.5], [0.0, 0.0, 1.0]])


def project_points(points_world: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (uv (N, 2) px, in_front (N,) bool) of world points (N x 3, m) in the camera at ``T_world_cam``."""
    p = np.asarray(points_world, dtype=float).reshape(-1, 3)
    pc = (p - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
    front = pc[:, 2] > NEAR_M
    z = np.where(front, pc[:, 2], 1.0)
    uv = np.stack([K[0, 0] * pc[:, 0] / z + K[0, 2], K[1, 1] * pc[:, 1] / z + K[1, 2]], axis=1)
    return uv, front


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Return the [start, stop) index ranges of consecutive True entries of ``mask``."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        elif not m and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(mask)))
    return out


def draw_polyline(img: np.ndarray, uv: np.ndarray, valid: np.ndarray, colour, thickness: int = 2,
                  outline=(0, 0, 0), alpha: float = 1.0) -> int:
    """Return the number of line segments drawn: the polyline through ``uv`` (px) where ``valid``, on ``img``.

    Points far outside the image (more than one image size away) are left out; ``outline`` (None: none) is a
    darker line beneath, two pixels wider, so the line stands out on any background; ``alpha`` (0-1) blends the
    lines with the image, so what they mark still shows through.
    """
    h, w = img.shape[:2]
    uv = np.asarray(uv, dtype=float)
    ok = np.asarray(valid, bool) & np.all(np.isfinite(uv), axis=1)
    ok &= (uv[:, 0] > -w) & (uv[:, 0] < 2 * w) & (uv[:, 1] > -h) & (uv[:, 1] < 2 * h)
    lines = [np.round(uv[a:b] * 16).astype(np.int32) for a, b in _runs(ok) if b - a >= 2]
    if not lines:
        return 0
    layer = img if alpha >= 1.0 else img.copy()
    if outline is not None:
        cv2.polylines(layer, lines, False, outline, thickness + 2, cv2.LINE_AA, shift=4)
    cv2.polylines(layer, lines, False, colour, thickness, cv2.LINE_AA, shift=4)
    if layer is not img:
        cv2.addWeighted(layer, float(alpha), img, 1.0 - float(alpha), 0.0, dst=img)
    return sum(len(x) - 1 for x in lines)


def draw_marker(img: np.ndarray, uv, colour, radius: int = 9) -> bool:
    """Return True after drawing a ring with a cross at ``uv`` (px) on ``img``; False when it is off the image."""
    h, w = img.shape[:2]
    u, v = float(uv[0]), float(uv[1])
    if not (np.isfinite(u) and np.isfinite(v) and -radius <= u < w + radius and -radius <= v < h + radius):
        return False
    c = (int(round(u)), int(round(v)))
    cv2.circle(img, c, radius, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.circle(img, c, radius, colour, 2, cv2.LINE_AA)
    for du, dv in ((1, 0), (0, 1)):
        a = (c[0] - du * (radius + 5), c[1] - dv * (radius + 5))
        b = (c[0] - du * (radius - 4), c[1] - dv * (radius - 4))
        cv2.line(img, a, b, colour, 2, cv2.LINE_AA)
        cv2.line(img, (2 * c[0] - a[0], 2 * c[1] - a[1]), (2 * c[0] - b[0], 2 * c[1] - b[1]), colour, 2, cv2.LINE_AA)
    return True


def ascii_text(text: str) -> str:
    """Return ``text`` in the ASCII the Hershey fonts draw (dashes, degrees and quotes spelt out, others '?')."""
    s = "".join(_ASCII.get(ch, ch) for ch in str(text))
    return s.encode("ascii", "replace").decode("ascii")


def text_width(text: str, scale: float, thickness: int = 1) -> int:
    """Return the width (px) of ``text`` drawn at ``scale`` in FONT."""
    return int(cv2.getTextSize(ascii_text(text), FONT, scale, thickness)[0][0])


def fit_text(text: str, max_width: int, scale: float, thickness: int = 1) -> str:
    """Return ``text`` (ASCII), cut short with '...' so it is at most ``max_width`` px wide at ``scale``."""
    s = ascii_text(text)
    if text_width(s, scale, thickness) <= max_width:
        return s
    lo, hi = 0, len(s)
    while lo < hi:  # the longest prefix that fits with the ellipsis
        mid = (lo + hi + 1) // 2
        if text_width(s[:mid].rstrip() + "...", scale, thickness) <= max_width:
            lo = mid
        else:
            hi = mid - 1
    return s[:lo].rstrip() + "..."


def draw_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.6, colour=(255, 255, 255),
              thickness: int = 1, box=None, pad: int = 4) -> int:
    """Return the x (px) just right of ``text`` drawn with its baseline's left end at ``org`` on ``img``.

    ``box`` (an RGB colour, None: none) fills the text's rectangle first, ``pad`` px around it.
    """
    s = ascii_text(text)
    (tw, th), base = cv2.getTextSize(s, FONT, scale, thickness)
    x, y = int(org[0]), int(org[1])
    if box is not None:
        cv2.rectangle(img, (x - pad, y - th - pad), (x + tw + pad, y + base + pad // 2), box, -1)
    cv2.putText(img, s, (x, y), FONT, scale, colour, thickness, cv2.LINE_AA)
    return x + tw
