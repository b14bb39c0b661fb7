"""3D reconstruction of the branches (paper section 3.6) and the :class:`Reconstruction` result.

Every branch pixel found by the branch search becomes a 3D point: depth ``z = fx * B / d`` (equation 1)
and back-projection ``X = z (u - cx) / fx, Y = z (v - cy) / fy`` (equation 2), in the **left camera's
optical frame** (x right, y down, z forward, metres). Each point also gets

* the branch width: the extent of the segmentation along the perpendicular of the local probabilistic
  Hough line of the skeleton (gap 3 px, threshold 10, minimum length 3 px), in pixels and metres;
* the dominant colour (RGB 0..255) of the branch pixels in the ``(2β+1)²`` window around it, by
  Orchard-Bouman binary-split colour quantisation.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from rosebot.vision.branches import BranchGraph
from rosebot.vision.camera import CameraModel
from rosebot.vision.errors import VisionError
from rosebot.vision.preprocess import check_mask, check_rgb

__all__ = [
    "MAX_SMOOTH_PX",
    "Branch3D",
    "Reconstruction",
    "branch_widths",
    "camera_size_error",
    "check_smooth_px",
    "dominant_colours",
    "hough_directions",
    "reconstruct_3d",
]

_FORMAT = "rosebot.reconstruction/1"
_FRAME = "left camera optical frame: x right, y down, z forward; metres"
#: The frame a reconstruction comes out of the pipeline in (``Reconstruction.frame``).
CAMERA_FRAME = _FRAME


@dataclass(frozen=True)
class Branch3D:
    """One reconstructed branch: a 3D polyline (N, 3) m with pixel ``uv`` (N, 2), width and colour per point."""

    id: int
    points: np.ndarray
    uv: np.ndarray
    width_m: np.ndarray
    width_px: np.ndarray
    colour: np.ndarray
    parent: int | None = None
    children: tuple[int, ...] = ()
    start_node: int | None = None
    end_node: int | None = None

    def __post_init__(self) -> None:
        n = len(self.points)
        shapes = {"points": (n, 3), "uv": (n, 2), "width_m": (n,), "width_px": (n,), "colour": (n, 3)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise VisionError(f"Branch3D.{name} must have shape {shape}, got {np.shape(getattr(self, name))}")

    @property
    def length_m(self) -> float:
        """Return the polyline length in metres."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum()) if len(self.points) > 1 else 0.0

    @property
    def radii(self) -> np.ndarray:
        """Return the branch radius at every point (N,) m: half the measured width."""
        return 0.5 * np.asarray(self.width_m, dtype=float)

    @property
    def colours(self) -> np.ndarray:
        """Return the dominant colour at every point, (N, 3) RGB in [0, 1]."""
        return np.asarray(self.colour, dtype=float) / 255.0


@dataclass(frozen=True)
class Reconstruction:
    """Branches as 3D polylines (m), the junction nodes (M, 3) m, and the branch tree, in the frame ``frame``.

    The pipeline gives it in the left camera's optical frame (``CAMERA_FRAME``); :meth:`transformed` moves
    it into another frame (e.g. the world, z up), where it is a plant model the pruning rules read
    (``rosebot.pruning.PlantModel``: branches with ``points``, ``radii``, ``colours``, ``parent``).
    An empty reconstruction carries a ``reason`` saying why nothing was reconstructed.
    """

    branches: tuple[Branch3D, ...] = ()
    nodes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    roots: tuple[int, ...] = ()
    camera: CameraModel | None = None
    reason: str = ""
    frame: str = CAMERA_FRAME

    @property
    def z_up(self) -> bool:
        """Return True when the frame has z up (any frame but the camera's optical one, whose y is down)."""
        return self.frame != CAMERA_FRAME

    @property
    def features(self) -> frozenset[str]:
        """Return what vision knows beyond geometry: the branch tree (parents) and the observed colour."""
        return frozenset({"parent", "colour"})

    def transformed(self, T: np.ndarray, frame: str) -> Reconstruction:
        """Return this reconstruction in ``frame``: ``T`` (4x4) maps points of this frame into it (m)."""
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise VisionError(f"T must be a finite 4x4 transform, got shape {T.shape}")
        if not isinstance(frame, str) or not frame:
            raise VisionError(f"frame must name the new frame, got {frame!r}")
        R, t = T[:3, :3], T[:3, 3]
        branches = tuple(replace(b, points=np.asarray(b.points, float) @ R.T + t) for b in self.branches)
        nodes = np.asarray(self.nodes, float).reshape(-1, 3) @ R.T + t
        return replace(self, branches=branches, nodes=nodes, frame=frame)

    @classmethod
    def empty(cls, reason: str, camera: CameraModel | None = None) -> Reconstruction:
        """Return an empty Reconstruction that says why (``reason``)."""
        return cls(camera=camera, reason=reason)

    @property
    def is_empty(self) -> bool:
        """Return True when no branch point was reconstructed."""
        return self.n_points == 0

    @property
    def n_points(self) -> int:
        """Return the number of reconstructed points over all branches."""
        return int(sum(len(b.points) for b in self.branches))

    @property
    def points(self) -> np.ndarray:
        """Return all branch points stacked, (N, 3) metres in the left optical frame."""
        pts = [b.points for b in self.branches if len(b.points)]
        return np.concatenate(pts) if pts else np.zeros((0, 3))

    def to_dict(self) -> dict:
        """Return the reconstruction as a JSON-ready dict (metres, pixels, RGB 0..255)."""
        def opt(x):
            return None if x is None else int(x)

        return {
            "format": _FORMAT,
            "frame": self.frame,
            "units": {"points": "m", "width_m": "m", "width_px": "px", "uv": "px (u column, v row)",
                      "colour": "RGB 0..255"},
            "reason": self.reason,
            "camera": self.camera.to_dict() if self.camera is not None else None,
            "roots": [int(r) for r in self.roots],
            "nodes": [[None if not np.isfinite(c) else float(c) for c in n] for n in np.asarray(self.nodes)],
            "branches": [
                {
                    "id": int(b.id), "parent": opt(b.parent), "children": [int(c) for c in b.children],
                    "start_node": opt(b.start_node), "end_node": opt(b.end_node),
                    "points": np.round(b.points, 6).tolist(), "uv": np.round(b.uv, 3).tolist(),
                    "width_m": np.round(b.width_m, 6).tolist(), "width_px": np.round(b.width_px, 3).tolist(),
                    "colour": np.asarray(b.colour, int).tolist(),
                }
                for b in self.branches
            ],
        }

    @classmethod
    def from_dict(cls, d: dict) -> Reconstruction:
        """Return the Reconstruction described by a dict from :meth:`to_dict`."""
        if d.get("format") != _FORMAT:
            raise VisionError(f"not a {_FORMAT} document (format={d.get('format')!r})")
        branches = tuple(
            Branch3D(
                id=int(b["id"]), points=np.asarray(b["points"], float).reshape(-1, 3),
                uv=np.asarray(b["uv"], float).reshape(-1, 2), width_m=np.asarray(b["width_m"], float),
                width_px=np.asarray(b["width_px"], float), colour=np.asarray(b["colour"], np.uint8).reshape(-1, 3),
                parent=b["parent"], children=tuple(b["children"]), start_node=b["start_node"],
                end_node=b["end_node"],
            )
            for b in d["branches"]
        )
        nodes = np.array([[np.nan if c is None else c for c in n] for n in d["nodes"]], float).reshape(-1, 3)
        cam = CameraModel.from_dict(d["camera"]) if d.get("camera") else None
        return cls(branches=branches, nodes=nodes, roots=tuple(d["roots"]), camera=cam, reason=d.get("reason", ""),
                   frame=str(d.get("frame", CAMERA_FRAME)))

    def save_json(self, path: str | Path) -> None:
        """Write the reconstruction as JSON (``rosebot.reconstruction/1``) at ``path``; returns None."""
        Path(path).write_text(json.dumps(self.to_dict()))

    @classmethod
    def load_json(cls, path: str | Path) -> Reconstruction:
        """Return the Reconstruction stored as JSON at ``path``."""
        p = Path(path)
        if not p.is_file():
            raise VisionError(f"reconstruction file {str(p)!r} does not exist")
        return cls.from_dict(json.loads(p.read_text()))

    def save_ply(self, path: str | Path) -> None:
        """Write an ASCII PLY: one vertex per point (x, y, z m; RGB; width m; u, v px; branch) and polyline edges."""
        lines = ["ply", "format ascii 1.0", f"comment {_FORMAT}: {self.frame}"]
        if self.reason:
            lines.append("comment reason " + self.reason.replace("\n", " "))
        if self.camera is not None:
            lines.append("comment camera " + json.dumps(self.camera.to_dict(), separators=(",", ":")))
        lines.append("comment roots " + " ".join(str(r) for r in self.roots))
        for i, n in enumerate(np.asarray(self.nodes)):
            lines.append(f"comment node {i} " + " ".join(repr(float(c)) for c in n))

        def opt(x):
            return -1 if x is None else int(x)

        for b in self.branches:
            lines.append(f"comment branch {b.id} parent {opt(b.parent)} start {opt(b.start_node)} "
                         f"end {opt(b.end_node)} children " + " ".join(str(c) for c in b.children))
        n_v = self.n_points
        n_e = sum(max(len(b.points) - 1, 0) for b in self.branches)
        lines += [f"element vertex {n_v}", "property float x", "property float y", "property float z",
                  "property uchar red", "property uchar green", "property uchar blue", "property float width",
                  "property float width_px", "property float u", "property float v", "property int branch",
                  f"element edge {n_e}", "property int vertex1", "property int vertex2", "end_header"]
        body, edges, base = [], [], 0
        for b in self.branches:
            for k in range(len(b.points)):
                x, y, z = b.points[k]
                r, g, bl = (int(c) for c in b.colour[k])
                body.append(f"{x:.6f} {y:.6f} {z:.6f} {r} {g} {bl} {b.width_m[k]:.6f} {b.width_px[k]:.3f} "
                            f"{b.uv[k, 0]:.3f} {b.uv[k, 1]:.3f} {b.id}")
            edges += [f"{base + k} {base + k + 1}" for k in range(len(b.points) - 1)]
            base += len(b.points)
        Path(path).write_text("\n".join(lines + body + edges) + "\n")

    @classmethod
    def load_ply(cls, path: str | Path) -> Reconstruction:
        """Return the Reconstruction stored by :meth:`save_ply` at ``path``."""
        p = Path(path)
        if not p.is_file():
            raise VisionError(f"PLY file {str(p)!r} does not exist")
        text = p.read_text().splitlines()
        frames = [line[len(f"comment {_FORMAT}: "):] for line in text[:4] if line.startswith(f"comment {_FORMAT}: ")]
        if not text or text[0] != "ply" or not frames:
            raise VisionError(f"{str(p)!r} is not a rosebot reconstruction PLY")
        end = text.index("end_header")
        header, body = text[:end], text[end + 1 :]
        reason, camera, roots, nodes, meta, n_v = "", None, (), [], {}, 0
        for line in header:
            parts = line.split()
            if line.startswith("comment reason "):
                reason = line[len("comment reason ") :]
            elif line.startswith("comment camera "):
                camera = CameraModel.from_dict(json.loads(line[len("comment camera ") :]))
            elif line.startswith("comment roots"):
                roots = tuple(int(x) for x in parts[2:])
            elif line.startswith("comment node "):
                nodes.append([float(x) for x in parts[3:6]])
            elif line.startswith("comment branch "):
                def opt(x):
                    return None if int(x) < 0 else int(x)

                meta[int(parts[2])] = (opt(parts[4]), opt(parts[6]), opt(parts[8]), tuple(int(c) for c in parts[10:]))
            elif line.startswith("element vertex"):
                n_v = int(parts[2])
        rows = np.array([r.split() for r in body[:n_v]], float).reshape(-1, 11)
        branches = []
        for bid, (parent, start, endn, children) in meta.items():
            r = rows[rows[:, 10] == bid]
            branches.append(Branch3D(id=bid, points=r[:, 0:3], uv=r[:, 8:10], width_m=r[:, 6], width_px=r[:, 7],
                                     colour=r[:, 3:6].astype(np.uint8), parent=parent, children=children,
                                     start_node=start, end_node=endn))
        return cls(branches=tuple(branches), nodes=np.array(nodes, float).reshape(-1, 3), roots=roots,
                   camera=camera, reason=reason, frame=frames[0])


def hough_directions(skeleton: np.ndarray, pixels: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Return unit directions (N, 2) ``(du, dv)`` of the local probabilistic Hough line at skeleton pixels.

    ``pixels`` are (N, 2) ``(v, u)``; points no Hough segment covers (within 1 px) take ``fallback`` (N, 2).
    """
    sk = skeleton.astype(np.uint8) * 255
    lines = cv2.HoughLinesP(sk, rho=1, theta=np.pi / 180, threshold=10, minLineLength=3, maxLineGap=3)
    out = np.array(fallback, dtype=np.float64, copy=True)
    if lines is None or len(pixels) == 0:
        return out
    segs = np.asarray(lines).reshape(-1, 4).astype(np.float64)
    # Rasterise segments (3 px wide) into an index image; longer segments drawn last win.
    order = np.argsort(np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]))
    idx = np.full(sk.shape, -1, np.int32)
    for i in order:
        x0, y0, x1, y1 = (int(c) for c in segs[i])
        cv2.line(idx, (x0, y0), (x1, y1), int(i), thickness=3)
    hit = idx[pixels[:, 0], pixels[:, 1]]
    ok = hit >= 0
    d = segs[hit[ok]]
    vec = np.column_stack([d[:, 2] - d[:, 0], d[:, 3] - d[:, 1]])
    out[ok] = vec / np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-9)
    return out


def _polyline_directions_grouped(pixels: np.ndarray, starts: np.ndarray, counts: np.ndarray, k: int = 3):
    """Return unit directions (N, 2) ``(du, dv)`` along each branch polyline (chord over ±k points, same branch)."""
    n = len(pixels)
    if n == 0:
        return np.zeros((0, 2))
    first = np.repeat(starts, counts)
    last = first + np.repeat(counts, counts) - 1
    i = np.arange(n)
    a, b = pixels[np.maximum(i - k, first)], pixels[np.minimum(i + k, last)]
    vec = np.column_stack([b[:, 1] - a[:, 1], b[:, 0] - a[:, 0]]).astype(float)
    norm = np.linalg.norm(vec, axis=1, keepdims=True)
    vec[norm[:, 0] < 1e-9] = (1.0, 0.0)  # a one-pixel branch has no direction of its own: take +u
    return vec / np.where(norm < 1e-9, 1.0, norm)


def branch_widths(mask: np.ndarray, pixels: np.ndarray, directions: np.ndarray, max_px: float = 60.0,
                  step: float = 0.5) -> np.ndarray:
    """Return the width (N,) in px of ``mask`` across ``directions`` (N, 2) ``(du, dv)`` at pixels (N, 2) ``(v, u)``.

    The width is the length of the perpendicular line through the pixel between the mask boundaries; a
    boundary is where the bilinearly interpolated mask crosses 1/2 (half-way between pixel centres).
    """
    if len(pixels) == 0:
        return np.zeros(0)
    m = mask.astype(np.float32)
    normal = np.column_stack([-directions[:, 1], directions[:, 0]])  # (du, dv) rotated by 90 degrees
    t = np.arange(0.0, max_px / 2 + step, step, dtype=np.float32)
    extent = []
    for sgn in (1.0, -1.0):
        mx = (pixels[:, 1, None] + sgn * t[None] * normal[:, 0, None]).astype(np.float32)
        my = (pixels[:, 0, None] + sgn * t[None] * normal[:, 1, None]).astype(np.float32)
        val = cv2.remap(m, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        below = val < 0.5
        k = np.where(below.any(1), np.argmax(below, axis=1), len(t) - 1)
        k = np.maximum(k, 1)
        rows = np.arange(len(k))
        v0, v1 = val[rows, k - 1], val[rows, k]
        frac = np.clip((v0 - 0.5) / np.maximum(v0 - v1, 1e-6), 0.0, 1.0)
        extent.append(t[k - 1] + frac * step)
    return extent[0] + extent[1]


def dominant_colours(windows: np.ndarray, valid: np.ndarray, n_colours: int = 4) -> np.ndarray:
    """Return the dominant RGB colour (N, 3) uint8 of each pixel window (N, M, 3) over its ``valid`` (N, M) pixels.

    Orchard-Bouman binary splitting: the cluster with the largest colour-covariance eigenvalue is split
    through its mean along its principal axis until ``n_colours`` clusters; the largest cluster's mean wins.
    """
    if n_colours < 1:
        raise VisionError(f"n_colours must be >= 1, got {n_colours}")
    x = windows.astype(np.float64)
    n, m, _ = x.shape
    xx = (x[..., :, None] * x[..., None, :]).reshape(n, m, 9)
    labels = np.where(valid, 0, -1)
    rows = np.arange(n)
    for k in range(1, n_colours):
        onehot = (labels[:, None, :] == np.arange(k)[None, :, None]).astype(np.float64)  # (N, k, M)
        cnt = onehot.sum(2)  # (N, k)
        mean = (onehot @ x) / np.maximum(cnt, 1)[..., None]  # (N, k, 3)
        cov = (onehot @ xx).reshape(n, k, 3, 3) - cnt[..., None, None] * mean[..., :, None] * mean[..., None, :]
        c = _largest_spread(cov, cnt)  # cluster to split, per window (-1: none can be split)
        cs = np.maximum(c, 0)
        e = _principal_axis(cov[rows, cs])  # (N, 3)
        proj = np.einsum("nmc,nc->nm", x - mean[rows, cs][:, None, :], e)
        move = (labels == c[:, None]) & (proj > 0) & (c[:, None] >= 0)
        labels = np.where(move, k, labels)
    onehot = (labels[:, None, :] == np.arange(n_colours)[None, :, None]).astype(np.float64)
    cnt = onehot.sum(2)
    best = cnt.argmax(1)
    w = onehot[rows, best]  # (N, M)
    col = np.einsum("nm,nmc->nc", w, x) / np.maximum(w.sum(1), 1)[:, None]
    return np.clip(np.rint(col), 0, 255).astype(np.uint8)


def _principal_axis(cov: np.ndarray, iterations: int = 12) -> np.ndarray:
    """Return the unit principal eigenvector (N, 3) of symmetric PSD 3x3 matrices (N, 3, 3), by power iteration."""
    v = np.broadcast_to(np.array([0.58, 0.57, 0.59]), cov.shape[:-1]).copy()
    for _ in range(iterations):
        v = np.einsum("ncd,nd->nc", cov, v)
        v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    return v


def _largest_spread(cov: np.ndarray, cnt: np.ndarray) -> np.ndarray:
    """Return per window the cluster with the largest principal variance (the trace bounds it), -1 if none."""
    e = _principal_axis(cov.reshape(-1, 3, 3)).reshape(cov.shape[:-1])
    lam = np.einsum("nkc,nkcd,nkd->nk", e, cov, e)
    lam = np.where(cnt >= 2, lam, -1.0)
    c = lam.argmax(1)
    return np.where(lam[np.arange(len(c)), c] > 1e-9, c, -1)


def _windows(img: np.ndarray, mask: np.ndarray, pixels: np.ndarray, beta: int):
    pad = beta
    ip = np.pad(img, ((pad, pad), (pad, pad), (0, 0)), mode="edge")
    mp = np.pad(mask, pad, mode="constant")
    dv, du = np.mgrid[-beta : beta + 1, -beta : beta + 1]
    vv = pixels[:, 0, None] + pad + dv.ravel()[None]
    uu = pixels[:, 1, None] + pad + du.ravel()[None]
    return ip[vv, uu], mp[vv, uu]


#: The largest ``smooth_px`` (px along a branch, each side) :func:`reconstruct_3d` accepts: a ±50 px median
#: already spans 101 skeleton pixels, longer than most branches seen at the working range; larger windows
#: only cost time (the filter is O(n * smooth_px) per branch).
MAX_SMOOTH_PX = 50


def check_smooth_px(smooth_px: object) -> int:
    """Return ``smooth_px`` (px) if it is an integer in 0..MAX_SMOOTH_PX; raise VisionError otherwise."""
    if isinstance(smooth_px, bool) or not isinstance(smooth_px, (int, np.integer)) or not (
            0 <= smooth_px <= MAX_SMOOTH_PX):
        raise VisionError(f"smooth_px must be an integer in 0..{MAX_SMOOTH_PX} (px along the branch, each side), "
                          f"got {smooth_px!r}")
    return int(smooth_px)


def camera_size_error(name: str, image: np.ndarray, camera: CameraModel) -> VisionError:
    """Return the VisionError for an image whose size is not the camera model's, saying what to do about it."""
    h, w = image.shape[:2]
    return VisionError(f"{name} is {w}x{h} px but the camera model is {camera.width}x{camera.height} px; give a "
                       f"camera.json for this image size (in Python: camera.scaled({w}, {h}))")


def _nan_median_filter(x: np.ndarray, half: int) -> np.ndarray:
    if half <= 0 or len(x) < 2:
        return x
    n = len(x)
    idx = np.clip(np.arange(n)[:, None] + np.arange(-half, half + 1)[None], 0, n - 1)
    win = x[idx]
    out = np.full(n, np.nan)
    ok = np.isfinite(win).any(1)
    out[ok] = np.nanmedian(win[ok], axis=1)
    return np.where(np.isfinite(x), out, np.nan)


def reconstruct_3d(
    left: np.ndarray,
    mask: np.ndarray,
    disparity: np.ndarray,
    graph: BranchGraph,
    camera: CameraModel,
    beta: int = 3,
    n_colours: int = 3,
    smooth_px: int = 0,
    to_axis: bool = False,
) -> Reconstruction:
    """Return the Reconstruction (left optical frame, m) of the branches of ``graph`` from S', D' and the image.

    ``disparity`` is D' in px (NaN = none); points without disparity are left out. ``smooth_px`` > 0
    replaces each point's disparity by the median over ``±smooth_px`` neighbours along its branch
    (0..:data:`MAX_SMOOTH_PX`).
    Stereo sees the near surface of a branch; ``to_axis=True`` moves each point half its measured width
    further along its viewing ray, onto the branch axis (what a 3D skeleton is).
    """
    left = check_rgb(left, "left")
    if not isinstance(camera, CameraModel):
        raise VisionError(f"camera must be a CameraModel, got {type(camera).__name__}")
    if left.shape[:2] != camera.shape:
        raise camera_size_error("left", left, camera)
    smooth_px = check_smooth_px(smooth_px)
    m = check_mask(mask, "mask", camera.shape)
    if not isinstance(disparity, np.ndarray) or disparity.shape != camera.shape:
        raise VisionError(f"disparity must have shape {camera.shape}, got {getattr(disparity, 'shape', None)}")
    if graph.shape != camera.shape:
        raise VisionError(f"graph is for images of shape {graph.shape}, camera has {camera.shape}")
    if beta < 0:
        raise VisionError(f"beta must be >= 0 px, got {beta}")
    if not graph.branches:
        return Reconstruction.empty("branch search found no branch longer than the minimum length", camera)
    all_px = np.concatenate([b.pixels for b in graph.branches]).astype(int)
    counts = np.array([len(b.pixels) for b in graph.branches])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fallback = _polyline_directions_grouped(all_px, starts, counts)
    skel = np.zeros(camera.shape, bool)
    skel[all_px[:, 0], all_px[:, 1]] = True
    dirs = hough_directions(skel, all_px, fallback)
    width_px = branch_widths(m, all_px, dirs)
    # Neighbouring colour windows nearly coincide: quantise every 2β-th point of a branch; each other
    # point takes the colour of the nearest quantised point of its branch (at most β px away).
    stride = max(2 * beta, 1)
    first = np.repeat(starts, counts)
    local = np.arange(len(all_px)) - first
    last_sample = np.repeat((counts - 1) // stride * stride, counts)
    nearest = np.minimum(np.rint(local / stride).astype(int) * stride, last_sample)
    sample = np.flatnonzero(local % stride == 0)
    win, val = _windows(left, m, all_px[sample], beta)
    colours = dominant_colours(win, val, n_colours)[np.searchsorted(sample, first + nearest)]
    d_all = disparity[all_px[:, 0], all_px[:, 1]].astype(np.float64)
    if smooth_px > 0:
        d_all = np.concatenate([_nan_median_filter(d_all[a : a + n], smooth_px)
                                for a, n in zip(starts, counts, strict=True)])
    ok = np.isfinite(d_all) & (d_all > 0)
    z = np.zeros(len(all_px))
    z[ok] = camera.fx * camera.baseline / d_all[ok]
    pts = camera.backproject(all_px[ok, 1], all_px[ok, 0], z[ok])
    width_m = width_px[ok] * z[ok] / (0.5 * (camera.fx + camera.fy))
    if to_axis:
        rng = np.linalg.norm(pts, axis=1)
        pts = pts * ((rng + 0.5 * width_m) / rng)[:, None]
    uv = np.column_stack([all_px[ok, 1], all_px[ok, 0]]).astype(float)
    kept = np.bincount(np.repeat(np.arange(len(counts)), counts)[ok], minlength=len(counts))
    cuts = np.cumsum(kept)[:-1]
    parts = [np.split(a, cuts) for a in (pts, uv, width_m, width_px[ok], colours[ok])]
    branches = [
        Branch3D(id=b.id, points=p, uv=q, width_m=wm, width_px=wp, colour=c, parent=b.parent, children=b.children,
                 start_node=b.start_node, end_node=b.end_node)
        for b, p, q, wm, wp, c in zip(graph.branches, *parts, strict=True)
    ]
    nodes = _node_positions(graph, disparity, camera)
    rec = Reconstruction(branches=tuple(branches), nodes=nodes, roots=graph.roots, camera=camera)
    if rec.is_empty:
        return Reconstruction.empty("no branch pixel has a valid disparity", camera)
    return rec


def _node_positions(graph: BranchGraph, disparity: np.ndarray, camera: CameraModel) -> np.ndarray:
    """Return node positions (M, 3) m: the median valid disparity of the 5x5 window at each node; NaN without."""
    out = np.full((len(graph.nodes), 3), np.nan)
    if not len(graph.nodes):
        return out
    h, w = camera.shape
    nodes = np.asarray(graph.nodes, float).reshape(-1, 2)
    vu = np.rint(nodes).astype(int)
    off = np.arange(-2, 3)
    rv = vu[:, 0, None, None] + off[None, :, None]  # (M, 5, 1) window rows
    ru = vu[:, 1, None, None] + off[None, None, :]  # (M, 1, 5) window columns
    # Clipped indices repeat border pixels; mark them so a window counts each pixel once, as a slice would.
    inside = (rv >= 0) & (rv < h) & (ru >= 0) & (ru < w)
    vv, uu = np.clip(rv, 0, h - 1), np.clip(ru, 0, w - 1)
    win = np.where(inside, disparity[vv, uu], np.nan).reshape(len(vu), -1).astype(np.float64)
    win[~(win > 0)] = np.nan
    ok = np.isfinite(win).any(1)
    if ok.any():
        z = camera.fx * camera.baseline / np.nanmedian(win[ok], axis=1)
        out[ok] = camera.backproject(nodes[ok, 1], nodes[ok, 0], z)
    return out
