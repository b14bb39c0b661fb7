"""The close look's vision: localise one branch segment from a few posed stereo views of it (pure numpy).

Each view is a stereo pair's branch probabilities (left and right, from the segmenter or the true labels) with
the left camera's world pose, which a robot knows from forward kinematics of its measured joint angles. The
estimate (the survey's cut point, tangent and diameter, with a search radius from the survey's own
uncertainty) is the only prior. The stages, each separable (``stages``) so that its gain can be measured:

1. **find** (the first ``find`` view that shows it): the branch within ``estimate.radius_m`` of the estimate.
   The left image is searched, at the estimate and a segment's length either side along it (a leaf may hide
   the branch at the point itself), for straight bands of wood within ``FIND_ANGLE_RAD`` of the estimate's
   image direction, scored by their centre-surround response (a box of the expected width against its
   flanks); each band is matched in the right image along the epipolar lines within the depths the radius
   allows (the stereo depth near the predicted point); the band whose 3-D axis passes nearest the estimate,
   along its tangent and not much wider than it, wins.
2. **lines** (every view, both eyes): along the branch's projected segment (``HALF_LENGTH_M`` either side of
   where it was seen), the straight band with the strongest centre-surround response is the branch; each pixel
   row across it gives the response's peak at sub-pixel precision (a parabola; whole pixels with ``subpixel``
   off), and the peaks are fitted by a robust line. An image line and its eye's centre span a plane that
   holds the branch axis.
3. **triangulate**: the axis is the least-squares intersection of all planes, each weighted by its expected
   variance (the line's pixel error times its depth over f): the two eyes of one pair are the stereo depth,
   views from other poses widen the baseline. Its direction is the planes' common one with the estimate's
   tangent as a prior (``TANGENT_PRIOR_RAD``). Planes more than 3 sigma off are dropped and the rest refitted.
4. **fit**: the cut point is the axis point nearest the estimate's point (no further along the branch than
   the segment seen), the tangent the axis direction, the diameter the median of the lines' mask widths times
   depth over f; the uncertainty (m) is two standard deviations across the axis, from the normal equations,
   floored by the planes' rms residual. :func:`give_up_reason` says when that is not sure enough to cut.

Frames: world (whatever frame the poses are in), metres; images: pixel (u column, v row).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.ndimage import map_coordinates

from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError

__all__ = ["FIND_ANGLE_RAD", "HALF_LENGTH_M", "MIN_LINES", "STAGES", "BranchEstimate", "ImageLine",
           "LocalisedSegment", "LookView", "find_branch", "give_up_reason", "localise_segment", "measure_line",
           "triangulate_axis"]

#: The separable stages (see the module docstring); ``localise_segment`` runs those named in ``stages``.
#: ``stereo``: the right eye's lines; ``sweep``/``close``: the views of those roles; ``subpixel``: edge
#: interpolation; ``find_radius``: search within the estimate's radius (off: a fixed 2.5 cm, the old close look).
STAGES = frozenset({"stereo", "sweep", "close", "subpixel", "find_radius"})
#: The branch's image direction is searched within this angle of the estimate's (rad).
FIND_ANGLE_RAD = np.deg2rad(35.0)
_FIND_STEP_RAD = np.deg2rad(5.0)
#: Half the length of branch (m) each view's line is fitted on, either side of the estimate.
HALF_LENGTH_M = 0.008
#: The search radius (m) when ``find_radius`` is off.
FIXED_RADIUS_M = 0.025
#: A band is wood where at least this share of its rows is on the mask.
MIN_SUPPORT = 0.4
#: A line needs at least this share of its rows with two clean edges.
MIN_ROWS = 0.4
#: The standard deviation (rad) of the estimate's tangent as a prior on the axis direction.
TANGENT_PRIOR_RAD = np.deg2rad(20.0)
#: A line whose edge midpoints scatter more than this (px rms) about it, or that turns more than this from the
#: prior's image direction (rad), is not the branch.
MAX_RMS_PX = 1.5
MAX_TURN_RAD = np.deg2rad(12.0)
REFINED_TURN_RAD = np.deg2rad(6.0)
#: The least centre-surround response (probability) of wood against its flanks.
MIN_RESPONSE = 0.15
#: Floor of a line's direction error (rad): a mask's edges bend where leaves, buds and neighbours touch them.
DIR_FLOOR_RAD = float(np.deg2rad(2.0))
#: Floor of a line's pixel error (px): the mask's own edge error, whatever the fit's residual.
PX_FLOOR = 0.25
ROLES = ("find", "sweep", "close")


@dataclass(frozen=True)
class LookView:
    """One posed stereo view: branch probabilities (H, W) in [0, 1] of both eyes, camera, left pose (world, 4x4).

    ``role`` is the close look's reason for the view (``find``, ``sweep``, ``close``). ``right_prob`` may be
    None (the right eye's lines are then not used). Wood is where the probability exceeds ``threshold``.
    """

    left_prob: np.ndarray
    right_prob: np.ndarray | None
    camera: CameraModel
    T_world_cam: np.ndarray
    role: str = "find"
    threshold: float = 0.5

    def __post_init__(self) -> None:
        if not (0.0 < self.threshold < 1.0):
            raise VisionError(f"LookView.threshold must be in (0, 1), got {self.threshold!r}")
        if not isinstance(self.camera, CameraModel):
            raise VisionError(f"LookView.camera must be a CameraModel, got {type(self.camera).__name__}")
        for name in ("left_prob", "right_prob"):
            a = getattr(self, name)
            if a is None and name == "right_prob":
                continue
            a = np.asarray(a, dtype=np.float32)
            if a.shape != self.camera.shape:
                raise VisionError(f"LookView.{name} must have the camera's shape {self.camera.shape}, got {a.shape}")
            object.__setattr__(self, name, a)
        T = np.asarray(self.T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise VisionError(f"LookView.T_world_cam must be a finite 4x4 pose, got shape {T.shape}")
        object.__setattr__(self, "T_world_cam", T)
        if self.role not in ROLES:
            raise VisionError(f"LookView.role={self.role!r} is not valid; expected one of {ROLES}")

    def eye_pose(self, eye: str) -> np.ndarray:
        """Return the 4x4 world pose of ``eye``'s optical frame ('left' or 'right'; the right is +baseline on x)."""
        if eye == "left":
            return self.T_world_cam
        offset = np.eye(4)
        offset[0, 3] = self.camera.baseline
        return self.T_world_cam @ offset


@dataclass(frozen=True)
class BranchEstimate:
    """A prior on a branch segment (world frame): point (m), unit tangent, diameter (m), search radius (m)."""

    point: np.ndarray
    tangent: np.ndarray
    diameter_m: float
    radius_m: float

    def __post_init__(self) -> None:
        p = np.asarray(self.point, dtype=float).reshape(-1)
        t = np.asarray(self.tangent, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise VisionError(f"BranchEstimate.point must be a finite 3-vector (m), got {self.point!r}")
        if t.shape != (3,) or not np.all(np.isfinite(t)) or np.linalg.norm(t) < 1e-9:
            raise VisionError(f"BranchEstimate.tangent must be a non-zero 3-vector, got {self.tangent!r}")
        for name in ("diameter_m", "radius_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise VisionError(f"BranchEstimate.{name} must be positive (m), got {v!r}")
        object.__setattr__(self, "point", p)
        object.__setattr__(self, "tangent", t / np.linalg.norm(t))


@dataclass(frozen=True)
class ImageLine:
    """A branch's centreline seen by one eye: a point and unit direction (px), width (px), its plane (world).

    The plane holds the eye's centre and the line: ``normal . X = offset`` (unit normal, m). ``sigma_m`` is the
    plane's expected positional error at the branch (the line's pixel error times depth over f).
    """

    view: int
    eye: str
    point_px: np.ndarray
    direction_px: np.ndarray
    width_px: float
    rows: int
    rms_px: float
    depth_m: float
    normal: np.ndarray
    offset: float
    sigma_m: float
    sigma_dir_rad: float = float(np.deg2rad(2.0))


@dataclass(frozen=True)
class LocalisedSegment:
    """The close look's result (world frame): found or not, cut point (m), unit tangent, diameter (m), and why.

    ``uncertainty_m`` is two standard deviations of the axis position across the branch; ``lines`` the image
    lines used, ``views_used`` the views that gave any; ``reason`` says why a branch was not found.
    """

    found: bool
    point: np.ndarray | None = None
    tangent: np.ndarray | None = None
    diameter_m: float | None = None
    uncertainty_m: float | None = None
    rms_m: float | None = None
    lines: tuple[ImageLine, ...] = ()
    views_used: tuple[int, ...] = ()
    reason: str = ""
    stages: frozenset = field(default_factory=lambda: STAGES)

    def to_dict(self) -> dict:
        """Return the result as a JSON-ready dict (world frame, m)."""
        def vec(v):
            return None if v is None else [float(x) for x in v]
        return {"found": self.found, "point_m": vec(self.point), "tangent": vec(self.tangent),
                "diameter_m": self.diameter_m, "uncertainty_m": self.uncertainty_m, "rms_m": self.rms_m,
                "lines": len(self.lines), "views_used": list(self.views_used), "reason": self.reason,
                "stages": sorted(self.stages)}


def _to_cam(T_world_cam: np.ndarray, p: np.ndarray) -> np.ndarray:
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    return R.T @ (np.asarray(p, float) - c)


def _project(camera: CameraModel, T_world_cam: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float]:
    q = _to_cam(T_world_cam, p)
    return np.array([camera.fx * q[0] / q[2] + camera.cx, camera.fy * q[1] / q[2] + camera.cy]), float(q[2])


def _plane(camera: CameraModel, T_world_eye: np.ndarray, m: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, float]:
    """Return (unit normal, offset) in the world of the plane through the eye's centre and the image line."""
    Kinv = np.linalg.inv(camera.K)
    r1 = Kinv @ np.array([m[0], m[1], 1.0])
    r2 = Kinv @ np.array([m[0] + 20.0 * a[0], m[1] + 20.0 * a[1], 1.0])
    n = np.cross(r1, r2)
    n = T_world_eye[:3, :3] @ (n / np.linalg.norm(n))
    return n, float(n @ T_world_eye[:3, 3])


def _sample(prob: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return map_coordinates(prob, [v.ravel(), u.ravel()], order=1, mode="constant", cval=0.0).reshape(u.shape)


def _edges(profile: np.ndarray, w: np.ndarray, subpixel: bool, threshold: float = 0.5) -> tuple[float, float] | None:
    """Return the (low, high) edges (same units as ``w``) of the run over ``threshold`` nearest w = 0, or None."""
    on = profile > threshold
    if not on.any():
        return None
    idx = np.flatnonzero(on)
    k = idx[np.argmin(np.abs(w[idx]))]
    lo = k
    while lo > 0 and on[lo - 1]:
        lo -= 1
    hi = k
    while hi < len(on) - 1 and on[hi + 1]:
        hi += 1
    if lo == 0 or hi == len(on) - 1:
        return None  # the run leaves the band: merged with other wood, or too wide to judge
    if not subpixel:
        return float(w[lo]) - 0.5 * (w[1] - w[0]), float(w[hi]) + 0.5 * (w[1] - w[0])

    def cross(i0: int, i1: int) -> float:  # threshold crossing between samples i0 (off) and i1 (on)
        p0, p1 = profile[i0], profile[i1]
        f = (threshold - p0) / (p1 - p0) if p1 != p0 else 0.5
        return float(w[i0] + f * (w[i1] - w[i0]))

    return cross(lo - 1, lo), cross(hi + 1, hi)


def _box_response(P: np.ndarray, step: float, width_px: float) -> np.ndarray:
    """Return each row's centre-surround response (same shape as ``P``): the mean probability over a box of
    ``width_px`` centred on each sample less the mean over the two flanks of half that width beside it."""
    k = max(1, int(round(width_px / step / 2.0)))
    f = max(1, k // 2 + 1)
    c = np.concatenate([np.zeros((P.shape[0], 1)), np.cumsum(P, axis=1)], axis=1)
    n = P.shape[1]
    idx = np.arange(n)

    def box(lo, hi):  # mean of P[:, lo:hi] per row and sample, clipped to the band
        lo, hi = np.clip(lo, 0, n), np.clip(hi, 0, n)
        return (c[:, hi] - c[:, lo]) / np.maximum(hi - lo, 1)

    inner = box(idx - k, idx + k + 1)
    flanks = 0.5 * (box(idx - k - f, idx - k) + box(idx + k + 1, idx + k + 1 + f))
    return inner - flanks


def measure_line(view: LookView, eye: str, point: np.ndarray, tangent: np.ndarray, view_index: int = 0,
                 band_px: float | None = None, subpixel: bool = True,
                 half_length_m: float = HALF_LENGTH_M, max_turn_rad: float = MAX_TURN_RAD,
                 diameter_m: float | None = None) -> ImageLine | None:
    """Return the ImageLine of the branch along (``point``, ``tangent``) (world) in ``eye``'s image, or None.

    The straight band of wood within ``max_turn_rad`` of the prior's image direction with the strongest
    centre-surround response (a box of the expected width, ``diameter_m`` or 4 mm, against its flanks) is the
    branch; each pixel row across it then gives the response's peak (sub-pixel by a parabola with
    ``subpixel``, whole pixels without) and the mask's edges about it (the width); the peaks are fitted by a
    line, dropping rows more than 3 MADs off. None when too few rows respond, when the peaks scatter more
    than ``MAX_RMS_PX`` about the line, or when it turns more than ``max_turn_rad`` from the prior.
    """
    prob = view.left_prob if eye == "left" else view.right_prob
    if prob is None:
        return None
    cam, T = view.camera, view.eye_pose(eye)
    point, tangent = np.asarray(point, float), np.asarray(tangent, float)
    ends = [point - half_length_m * tangent, point + half_length_m * tangent]
    if min(_to_cam(T, e)[2] for e in ends) < 0.05:
        return None
    m, z = _project(cam, T, point)
    e0, _ = _project(cam, T, ends[0])
    e1, _ = _project(cam, T, ends[1])
    a0 = e1 - e0
    L = float(np.linalg.norm(a0)) / 2.0
    if L < 4.0:
        return None  # the branch runs along the line of sight: no edges to measure
    a0 /= 2.0 * L
    width_px = float(np.clip(cam.fx * (diameter_m or 0.004) / z, 3.0, 30.0))
    band = band_px if band_px is not None else max(8.0, 1.5 * width_px)
    s = np.arange(-np.floor(L), np.floor(L) + 1.0)
    step = 0.25
    w = np.arange(-(band + width_px), band + width_px + 1e-9, step)
    h, wd = prob.shape
    core = np.abs(w) <= band
    best = None
    for th in np.arange(-max_turn_rad, max_turn_rad + 1e-9, np.deg2rad(2.0)):
        c_, s_ = np.cos(th), np.sin(th)
        a = np.array([c_ * a0[0] - s_ * a0[1], s_ * a0[0] + c_ * a0[1]])
        n = np.array([-a[1], a[0]])
        U = m[0] + s[:, None] * a[0] + w[None, :] * n[0]
        V = m[1] + s[:, None] * a[1] + w[None, :] * n[1]
        inside = (U.min(axis=1) >= 0) & (U.max(axis=1) <= wd - 1) & (V.min(axis=1) >= 0) & (V.max(axis=1) <= h - 1)
        if inside.sum() < max(5, MIN_ROWS * len(s)):
            continue
        P = _sample(prob, U, V)
        Rsp = _box_response(P, step, width_px)
        col = np.where(core, Rsp[inside].mean(axis=0), -np.inf)
        k = int(np.argmax(col))
        if best is None or col[k] > best[0]:
            best = (float(col[k]), a, n, P, Rsp, inside, w[k])
    if best is None or best[0] < MIN_RESPONSE:
        return None
    _, a, n, P, Rsp, inside, c0 = best
    rows, centres, widths = [], [], []
    near = np.abs(w - c0) <= 0.5 * width_px + 1.0
    for i in np.flatnonzero(inside):
        r = np.where(near, Rsp[i], -np.inf)
        k = int(np.argmax(r))
        if r[k] < MIN_RESPONSE or k == 0 or k == len(w) - 1:
            continue
        centre = float(w[k])
        if subpixel and np.isfinite(r[k - 1]) and np.isfinite(r[k + 1]):
            den = r[k - 1] - 2.0 * r[k] + r[k + 1]
            if den < 0:
                centre += step * float(np.clip(0.5 * (r[k - 1] - r[k + 1]) / den, -0.5, 0.5))
        elif not subpixel:
            centre = float(np.round(centre))
        e = _edges(P[i], w - centre, True, view.threshold)
        rows.append(s[i])
        centres.append(centre)
        widths.append(np.nan if e is None else e[1] - e[0])
    if len(rows) < max(5, MIN_ROWS * len(s)):
        return None
    rows, centres, widths = np.array(rows), np.array(centres), np.array(widths)
    keep = np.ones(len(rows), bool)
    for _ in range(3):
        A = np.column_stack([np.ones(keep.sum()), rows[keep]])
        coef, *_ = np.linalg.lstsq(A, centres[keep], rcond=None)
        res = centres - (coef[0] + coef[1] * rows)
        mad = float(np.median(np.abs(res[keep]))) + 1e-3
        new = np.abs(res) <= max(3.0 * 1.4826 * mad, 0.5)
        if new.sum() < max(5, MIN_ROWS * len(s)) or np.array_equal(new, keep):
            break
        keep = new
    if keep.sum() < max(5, MIN_ROWS * len(s)):
        return None
    rms = float(np.sqrt(np.mean(res[keep] ** 2)))
    d_line = a + coef[1] * n
    d_line /= np.linalg.norm(d_line)
    turn = float(np.arccos(np.clip(abs(d_line @ a0), 0.0, 1.0)))
    if rms > MAX_RMS_PX or turn > max_turn_rad + np.deg2rad(1.0):
        return None  # not one straight band along the prior: clutter, or another branch
    p_line = m + coef[0] * n
    good = np.isfinite(widths[keep])
    width = (float(np.median(widths[keep][good])) / np.sqrt(1.0 + coef[1] ** 2) if good.sum() >= 3
             else float("nan"))
    normal, offset = _plane(cam, T, p_line, d_line)
    sigma_px = float(np.hypot(PX_FLOOR, rms / np.sqrt(keep.sum())))
    sigma_dir = max(float(np.hypot(PX_FLOOR, rms) / max(np.ptp(rows[keep]) / 2.0, 1.0)), DIR_FLOOR_RAD)
    return ImageLine(view_index, eye, p_line, d_line, width, int(keep.sum()), rms, z, normal, offset,
                     sigma_px * z / cam.fx, sigma_dir)


def triangulate_axis(lines: list[ImageLine], reference: np.ndarray, tangent_hint: np.ndarray | None = None,
                     hint_sigma_rad: float = TANGENT_PRIOR_RAD
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """Return (point, unit tangent, 3x3 covariance (m^2), rms residual (m)) of the axis the lines' planes share.

    The point is the axis point nearest ``reference`` (world, m); None when the planes do not fix a line
    (fewer than two, or all nearly the same plane). The direction is the planes' common direction, each plane
    weighted by its line's direction error, with the prior ``tangent_hint`` (a standard deviation of
    ``hint_sigma_rad``): two eyes 3 cm apart fix the axis's position well but its tilt in depth poorly, and the
    prior holds that tilt until wider views fix it.
    """
    if len(lines) < 2:
        return None
    N = np.array([ln.normal for ln in lines])
    d = np.array([ln.offset for ln in lines])
    wts = np.array([1.0 / ln.sigma_m ** 2 for ln in lines])
    M = (N * wts[:, None]).T @ N
    evals, evecs = np.linalg.eigh(M)
    if evals[1] < 1e-3 * evals[2]:
        return None  # the planes (nearly) coincide: the depth along them is unknown
    D = (N * np.array([1.0 / ln.sigma_dir_rad ** 2 for ln in lines])[:, None]).T @ N
    if tangent_hint is not None:
        h = np.asarray(tangent_hint, float) / np.linalg.norm(tangent_hint)
        D = D + (np.eye(3) - np.outer(h, h)) / hint_sigma_rad ** 2
    t = np.linalg.eigh(D)[1][:, 0]
    if tangent_hint is not None and np.dot(t, tangent_hint) < 0:
        t = -t
    lam = 1e-3 * evals[2]
    A = M + lam * np.outer(t, t)
    b = (N * wts[:, None]).T @ d + lam * t * float(t @ reference)
    point = np.linalg.solve(A, b)
    point = point + float(t @ (reference - point)) * t  # along the axis to the point nearest the reference
    cov = np.linalg.inv(A)
    res = N @ point - d
    rms = float(np.sqrt(np.average(res ** 2, weights=wts)))
    return point, t, cov, rms


def _robust_axis(lines: list[ImageLine], reference: np.ndarray, tangent_hint: np.ndarray):
    """Return (triangulation, lines kept): planes more than 3 sigma (and 1 mm) off are dropped, the rest refitted."""
    kept = list(lines)
    for _ in range(3):
        tri = triangulate_axis(kept, reference, tangent_hint)
        if tri is None:
            return None, kept
        point = tri[0]
        res = np.array([abs(ln.normal @ point - ln.offset) for ln in kept])
        bad = res > np.maximum(3.0 * np.array([ln.sigma_m for ln in kept]), 0.001)
        if not bad.any() or len(kept) - bad.sum() < 2:
            return tri, kept
        kept = [ln for ln, b in zip(kept, bad, strict=True) if not b]
    return triangulate_axis(kept, reference, tangent_hint), kept


def find_branch(view: LookView, estimate: BranchEstimate, radius_m: float | None = None, subpixel: bool = True
                ) -> tuple[np.ndarray, np.ndarray, list[ImageLine], np.ndarray] | None:
    """Return (axis point nearest the estimate, unit tangent, [left line, right line], axis point where the
    branch was seen) of the branch nearest ``estimate`` in ``view`` (world frame, m).

    Candidate bands come from the left image within the radius (``estimate.radius_m`` unless given) and the
    estimate's direction; each is matched in the right image over the depths the radius allows; the nearest
    3-D axis to the estimate within the radius, within ``FIND_ANGLE_RAD`` of its tangent, wins. None if none.
    """
    radius = estimate.radius_m if radius_m is None else float(radius_m)
    cam, T = view.camera, view.T_world_cam
    p, t = estimate.point, estimate.tangent
    m, z = _project(cam, T, p)
    if z < 0.05:
        return None
    e1, _ = _project(cam, T, p + 0.01 * t)
    a0 = e1 - m
    a0 = a0 / np.linalg.norm(a0) if np.linalg.norm(a0) > 1e-6 else np.array([0.0, 1.0])
    r_px = cam.fx * radius / max(z - radius, 0.05) + 3.0
    width_px = float(np.clip(cam.fx * estimate.diameter_m / z, 3.0, 30.0))
    L = cam.fx * HALF_LENGTH_M / z
    s = np.arange(-np.floor(L), np.floor(L) + 1.0)
    w = np.arange(-r_px, r_px + 1e-9, 0.5)
    candidates = []
    # Windows along the estimate's direction too: a leaf or a bud may hide the branch at the estimate itself.
    for shift in (0.0, -2.0 * L, 2.0 * L):
        centre = m + shift * a0
        for th in np.arange(-FIND_ANGLE_RAD, FIND_ANGLE_RAD + 1e-9, _FIND_STEP_RAD):
            c, sn = np.cos(th), np.sin(th)
            a = np.array([c * a0[0] - sn * a0[1], sn * a0[0] + c * a0[1]])
            n = np.array([-a[1], a[0]])
            U = centre[0] + s[:, None] * a[0] + w[None, :] * n[0]
            V = centre[1] + s[:, None] * a[1] + w[None, :] * n[1]
            P = _sample(view.left_prob, U, V)
            support = (P > view.threshold).mean(axis=0)
            response = _box_response(P, 0.5, width_px).mean(axis=0)
            for k in range(1, len(w) - 1):
                if (support[k] >= MIN_SUPPORT and response[k] >= MIN_RESPONSE and response[k] >= response[k - 1]
                        and response[k] > response[k + 1]):
                    candidates.append((float(response[k]) * (1.0 if shift == 0.0 else 0.8), centre + w[k] * n, a))
    if not candidates:
        return None
    # Strongest bands first; drop near-duplicates (same band at neighbouring angles/offsets).
    candidates.sort(key=lambda c: -c[0])
    bands: list[tuple[float, np.ndarray, np.ndarray]] = []
    for c in candidates:
        if all(abs(np.dot(c[1] - b[1], np.array([-b[2][1], b[2][0]]))) > 2.0
               or abs(np.dot(c[1] - b[1], b[2])) > L for b in bands):
            bands.append(c)
        if len(bands) >= 10:
            break
    best = None
    for support, pt, a in bands:
        ray = np.linalg.inv(cam.K) @ np.array([pt[0], pt[1], 1.0])
        # The band's 3-D line: its plane in the left eye and the right eye's match along the epipolar lines.
        for depth in _depths(view, pt, a, z, radius):
            anchor = T[:3, :3] @ (ray * depth) + T[:3, 3]
            dirn = _ray_dir(T, cam, pt, a, depth)
            left = measure_line(view, "left", anchor, dirn, 0, subpixel=subpixel, max_turn_rad=np.deg2rad(10.0),
                                diameter_m=estimate.diameter_m)
            right = measure_line(view, "right", anchor, dirn, 0, subpixel=subpixel, max_turn_rad=np.deg2rad(10.0),
                                 diameter_m=estimate.diameter_m)
            if left is None or right is None:
                continue
            tri = triangulate_axis([left, right], p, t)
            if tri is None:
                continue
            q, tq = tri[0], tri[1]
            dist = float(np.linalg.norm((q - p) - np.dot(q - p, tq) * tq))
            angle = float(np.arccos(min(1.0, abs(float(np.dot(tq, t))))))
            diam = left.width_px * left.depth_m / cam.fx
            if dist > radius or angle > FIND_ANGLE_RAD + _FIND_STEP_RAD or (
                    np.isfinite(diam) and diam > 3.0 * estimate.diameter_m + 0.002):
                continue  # (no lower bound on the width: a network's mask of a thin twig can be thinner still)
            score = dist / radius + 0.5 * angle / FIND_ANGLE_RAD - 0.2 * support
            if best is None or score < best[0]:
                best = (score, q, tq, [left, right], q + tq * float((anchor - q) @ tq))
    if best is None:
        return None
    return best[1], best[2], best[3], best[4]


def _ray_dir(T: np.ndarray, cam: CameraModel, pt: np.ndarray, a: np.ndarray, depth: float) -> np.ndarray:
    """Return the world direction of an image direction ``a`` at ``pt`` for a line at ``depth`` facing the eye."""
    Kinv = np.linalg.inv(cam.K)
    p0 = Kinv @ np.array([pt[0], pt[1], 1.0]) * depth
    p1 = Kinv @ np.array([pt[0] + a[0], pt[1] + a[1], 1.0]) * depth
    d = T[:3, :3] @ (p1 - p0)
    return d / np.linalg.norm(d)


def _depths(view: LookView, pt: np.ndarray, a: np.ndarray, z: float, radius: float) -> list[float]:
    """Return the depths (m) where the right image has the band ``pt``/``a`` (peaks of support along the epipolar)."""
    if view.right_prob is None:
        return [z]
    cam = view.camera
    fb = cam.fx * cam.baseline
    z_lo, z_hi = max(z - radius - 0.01, 0.08), z + radius + 0.01
    disp = np.arange(fb / z_hi, fb / z_lo + 1e-9, 0.5)
    L = cam.fx * HALF_LENGTH_M / z
    s = np.arange(-np.floor(L), np.floor(L) + 1.0)
    n = np.array([-a[1], a[0]])
    w = np.arange(-1.0, 1.01, 0.5)
    U = pt[0] + s[:, None, None] * a[0] + w[None, None, :] * n[0] - disp[None, :, None]
    V = pt[1] + s[:, None, None] * a[1] + w[None, None, :] * n[1] + 0.0 * disp[None, :, None]
    support = (_sample(view.right_prob, U, V) > view.threshold).any(axis=2).mean(axis=0)
    peaks = [k for k in range(len(disp)) if support[k] >= 0.3
             and (k == 0 or support[k] >= support[k - 1]) and (k == len(disp) - 1 or support[k] > support[k + 1])]
    peaks.sort(key=lambda k: -support[k])
    depths = [float(fb / disp[k]) for k in peaks[:2]]
    if all(abs(fb / d - fb / z) > 3.0 for d in depths):
        depths.append(float(z))  # the estimate's own depth: the right eye's line search spans the disparities near it
    return depths


def localise_segment(views: list[LookView], estimate: BranchEstimate, stages: frozenset = STAGES,
                     tangent_limit_rad: float = np.deg2rad(60.0), memo: dict | None = None) -> LocalisedSegment:
    """Return the LocalisedSegment of the branch near ``estimate`` (world) from ``views``.

    The branch is found in the first ``find`` view that shows it (a look again from elsewhere when the first
    did not); every view then adds its lines. Runs the stages named in ``stages`` (see the module docstring);
    views whose role is switched off are not used, nor right eyes without ``stereo``. ``memo`` (a dict kept
    between calls on a growing list of the same views, with the same stages) saves finding the branch and
    measuring its lines again in views already searched.
    """
    bad = set(stages) - STAGES
    if bad:
        raise VisionError(f"stages has unknown names {sorted(bad)}; expected some of {sorted(STAGES)}")
    if not views:
        return LocalisedSegment(False, reason="no view", stages=frozenset(stages))
    subpixel = "subpixel" in stages
    radius = None if "find_radius" in stages else FIXED_RADIUS_M
    found, first = None, 0
    for k, v in enumerate(views):  # the find views in turn, until one sees the branch
        if v.role != "find":
            continue
        key = (k, radius, subpixel)
        if memo is not None and key in memo:
            found = memo[key]
        else:
            found = find_branch(v, estimate, radius, subpixel)
            if memo is not None:
                memo[key] = found
        first = k
        if found is not None:
            break
    if found is None:
        r = estimate.radius_m if radius is None else radius
        n_find = sum(v.role == "find" for v in views)
        why = f"no branch within {1000 * r:.0f} mm of the estimate in the {n_find} find view{'s' * (n_find > 1)}"
        return LocalisedSegment(False, reason=why, stages=frozenset(stages))
    _, tangent, find_lines, seen = found
    use = [first] + [k for k, v in enumerate(views) if k != first and (v.role == "find" or v.role in stages)]
    eyes = ("left", "right") if "stereo" in stages else ("left",)
    lines: list[ImageLine] = []
    tri, kept = None, []
    for k in use:  # each view's lines are measured where the branch was seen, about the axis the views before gave
        for eye in eyes:
            key = ("line", k, eye, subpixel, first)
            if memo is not None and key in memo:  # measured when the view was new, about the axis known then
                ln = memo[key]
            else:
                turn = MAX_TURN_RAD if tri is None else REFINED_TURN_RAD  # an axis from two views: a few degrees
                ln = measure_line(views[k], eye, seen, tangent, k, subpixel=subpixel, diameter_m=estimate.diameter_m,
                                  max_turn_rad=turn)
                if memo is not None:
                    memo[key] = ln
            if ln is not None:
                lines.append(ln)
        if k == first and len(lines) < 2:  # the find's own lines, where it saw the branch
            lines = [replace(ln, view=first) for ln in find_lines if ln.eye in eyes]
        new, new_kept = _robust_axis(lines, estimate.point, estimate.tangent)
        if new is not None and np.arccos(min(1.0, abs(float(new[1] @ estimate.tangent)))) <= tangent_limit_rad:
            tri, kept = new, new_kept
            tangent = tri[1]
            seen = tri[0] + tangent * float((seen - tri[0]) @ tangent)
    if tri is None:
        return LocalisedSegment(False, reason="the branch's lines did not fix its axis (one eye, or all planes alike)",
                                stages=frozenset(stages), lines=tuple(lines))
    point, tangent, cov, rms = tri
    # The cut point: the axis point nearest the estimate's, but no further along the branch than the segment
    # seen (the straight axis is trusted where it was measured, not extrapolated along a curving branch).
    along = float(np.clip((estimate.point - seen) @ tangent, -HALF_LENGTH_M, HALF_LENGTH_M))
    point = seen + along * tangent
    P = np.eye(3) - np.outer(tangent, tangent)
    across = np.linalg.eigvalsh(P @ cov @ P)
    uncertainty = float(max(2.0 * np.sqrt(max(across[-1], 0.0)), rms))
    widths = [ln.width_px * ln.depth_m / views[ln.view].camera.fx for ln in kept if np.isfinite(ln.width_px)]
    diam = float(np.median(widths)) if widths else estimate.diameter_m
    return LocalisedSegment(True, point, tangent, diam, uncertainty, rms, tuple(kept),
                            tuple(sorted({ln.view for ln in kept})), stages=frozenset(stages))


#: A cut is made only on an axis fixed by at least this many image lines (two planes always meet: no check).
MIN_LINES = 3


def give_up_reason(result: LocalisedSegment, tolerance_m: float, last_view: int | None = None) -> str | None:
    """Return why a cut on ``result`` should not be made (not sure enough where the branch is), or None.

    Given up when its uncertainty exceeds ``tolerance_m`` (m), when fewer than ``MIN_LINES`` image lines fixed
    the axis (nothing checked them against each other), or when the view ``last_view`` (the check from the
    pre-cut pose) did not see the branch where the others put it.
    """
    if not result.found:
        return result.reason or "not found"
    if result.uncertainty_m > tolerance_m:
        return (f"localised to {1000 * result.uncertainty_m:.1f} mm (2 sigma), more than the {1000 * tolerance_m:.1f}"
                " mm tolerance")
    if len(result.lines) < MIN_LINES:
        return f"only {len(result.lines)} image lines fixed the axis (at least {MIN_LINES} are needed to check it)"
    if last_view is not None and last_view not in result.views_used:
        return "the check from the pre-cut pose did not see the branch where the other views put it"
    return None
