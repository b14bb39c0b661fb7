"""The pinhole stereo camera model shared by the simulator and the vision pipeline.

Conventions
-----------
* Image coordinates are pixel indices: ``u`` is the column, ``v`` the row, and the centre of
  pixel ``(v=0, u=0)`` is at ``(u, v) = (0, 0)``.
* The camera frame is the *optical* frame of the **left** camera: x right, y down, z forward,
  in metres. The right camera sits at ``+baseline`` along x of the left camera, same rotation
  (rectified, parallel pair).
* Disparity ``d = u_left - u_right = fx * baseline / z`` (pixels).
"""

from __future__ import annotations

import base64
import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from rosebot.vision.errors import VisionError

__all__ = ["NEAREST_DEPTH_M", "CameraModel", "StereoFrame", "load_camera_json", "save_camera_json"]

#: The nearest depth (m) stereo matching must reach: the cutter's jaws close 0.15-0.16 m in front of the
#: wrist camera, and a branch there is the one being cut.
NEAREST_DEPTH_M = 0.15


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of both rectified cameras (identical) and the stereo baseline."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
                raise VisionError(f"CameraModel.{name} must be a positive integer (pixels), got {v!r}")
        for name in ("fx", "fy", "cx", "cy", "baseline"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise VisionError(f"CameraModel.{name} must be a number, got {v!r}")
        for name in ("fx", "fy", "baseline"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise VisionError(f"CameraModel.{name} must be positive and finite, got {v!r}")
        for name in ("cx", "cy"):
            if not np.isfinite(getattr(self, name)):
                raise VisionError(f"CameraModel.{name} must be finite, got {getattr(self, name)!r}")

    @property
    def K(self) -> np.ndarray:
        """Return the 3x3 intrinsic matrix (pixels)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """Return the image shape ``(height, width)`` in pixels."""
        return (self.height, self.width)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Return the (N, 2) pixel coordinates ``(u, v)`` of (N, 3) points in the left optical frame (m)."""
        p = _as_points(points_cam, "points_cam")
        z = p[:, 2]
        if np.any(z <= 0):
            raise VisionError("points_cam must lie in front of the camera (z > 0)")
        return np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1)

    def backproject(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Return (N, 3) points in the left optical frame (m) from pixel coordinates and depth z (m)."""
        u, v, z = (np.asarray(a, dtype=np.float64).ravel() for a in (u, v, z))
        if not (u.shape == v.shape == z.shape):
            raise VisionError(f"u, v and z must have the same length, got {u.shape}, {v.shape}, {z.shape}")
        return np.stack([z * (u - self.cx) / self.fx, z * (v - self.cy) / self.fy, z], axis=1)

    def depth_to_disparity(self, depth: np.ndarray) -> np.ndarray:
        """Return disparity in pixels (``fx*B/z``) for depth in metres; NaN where depth is not positive."""
        depth = np.asarray(depth, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = self.fx * self.baseline / depth
        d[~(depth > 0) | ~np.isfinite(depth)] = np.nan
        return d

    def disparity_to_depth(self, disparity: np.ndarray) -> np.ndarray:
        """Return depth in metres (``fx*B/d``) for disparity in pixels; NaN where disparity is not positive."""
        disparity = np.asarray(disparity, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = self.fx * self.baseline / disparity
        z[~(disparity > 0) | ~np.isfinite(disparity)] = np.nan
        return z

    def min_depth(self, num_disparities: int) -> float:
        """Return the nearest depth (m) a matcher searching ``num_disparities`` pixels can see."""
        return self.fx * self.baseline / float(num_disparities)

    def num_disparities(self, nearest_depth_m: float = NEAREST_DEPTH_M) -> int:
        """Return the disparity search range (px): the smallest multiple of 16 that reaches ``nearest_depth_m``.

        At f = 600 px and B = 0.03 m the jaws' 0.15 m needs 120 px: 128. (The paper's 64 suits its camera,
        f ~ 300 px at this baseline.)
        """
        if not (np.isfinite(nearest_depth_m) and nearest_depth_m > 0):
            raise VisionError(f"nearest_depth_m must be a positive depth (m), got {nearest_depth_m!r}")
        return 16 * max(1, int(np.ceil(self.fx * self.baseline / nearest_depth_m / 16.0 - 1e-9)))

    def scaled(self, width: int, height: int) -> CameraModel:
        """Return this model resampled to an image of ``width`` x ``height`` pixels (same field of view)."""
        if width <= 0 or height <= 0:
            raise VisionError(f"width and height must be positive, got {width}x{height}")
        sx, sy = width / self.width, height / self.height
        # Pixel-centre convention: a pixel centre u maps to (u + 0.5) * s - 0.5.
        return CameraModel(
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            baseline=self.baseline,
        )

    def to_dict(self) -> dict:
        """Return the model as a JSON-ready dict (pixels and metres)."""
        return {k: (float(v) if isinstance(v, float) else int(v)) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> CameraModel:
        """Return a CameraModel from a dict with width, height (integers, px), fx, fy, cx, cy (px), baseline (m).

        Every value must be a number (not a string, null or bool); width and height whole numbers.
        """
        if not isinstance(d, dict):
            raise VisionError(f"camera must be a JSON object (dict) with width, height, fx, fy, cx, cy and baseline, "
                              f"got {type(d).__name__}")
        missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy", "baseline") if k not in d]
        if missing:
            raise VisionError(f"camera dict is missing keys {missing}; got keys {sorted(d)}")
        values: dict = {}
        for key in ("width", "height", "fx", "fy", "cx", "cy", "baseline"):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise VisionError(f"camera key {key!r} must be a number, got {v!r}")
            if key in ("width", "height"):
                if not (np.isfinite(v) and float(v).is_integer()):
                    raise VisionError(f"camera key {key!r} must be a whole number of pixels, got {v!r}")
                v = int(v)
            values[key] = v if key in ("width", "height") else float(v)
        return cls(**values)


@dataclass(frozen=True)
class StereoFrame:
    """One rectified stereo capture with its ground truth.

    ``T_world_cam`` is the 4x4 pose of the left camera's optical frame in the world frame (m).
    ``depth`` is the left camera's z-depth in metres (inf where nothing was hit), and
    ``segmentation`` maps every left pixel to a branch id (0 = not a branch).
    """

    left: np.ndarray
    right: np.ndarray
    camera: CameraModel
    T_world_cam: np.ndarray
    depth: np.ndarray | None = None
    segmentation: np.ndarray | None = None

    def __post_init__(self) -> None:
        h, w = self.camera.shape
        for name in ("left", "right"):
            img = getattr(self, name)
            if not isinstance(img, np.ndarray) or img.shape != (h, w, 3) or img.dtype != np.uint8:
                got = getattr(img, "shape", type(img).__name__), getattr(img, "dtype", None)
                raise VisionError(f"StereoFrame.{name} must be a ({h}, {w}, 3) uint8 RGB image, got {got}")
        for name in ("depth", "segmentation"):
            img = getattr(self, name)
            if img is not None and img.shape != (h, w):
                raise VisionError(f"StereoFrame.{name} must have shape ({h}, {w}), got {img.shape}")
        T = np.asarray(self.T_world_cam)
        if T.shape != (4, 4):
            raise VisionError(f"StereoFrame.T_world_cam must be a 4x4 pose, got shape {T.shape}")

    @property
    def disparity(self) -> np.ndarray:
        """Return the ground-truth disparity (pixels, NaN where there is no surface) from the depth."""
        if self.depth is None:
            raise VisionError("this StereoFrame has no depth; render it with depth=True")
        return self.camera.depth_to_disparity(self.depth)

    @property
    def T_world_right(self) -> np.ndarray:
        """Return the 4x4 pose of the right camera's optical frame in the world frame (m)."""
        offset = np.eye(4)
        offset[0, 3] = self.camera.baseline
        return np.asarray(self.T_world_cam) @ offset

    def to_dict(self) -> dict:
        """Return the capture as a JSON-ready dict: camera, pose (m), lossless PNG / .npy arrays in base64."""
        return {"format": _FRAME_FORMAT, "camera": self.camera.to_dict(),
                "T_world_cam": np.asarray(self.T_world_cam, dtype=float).tolist(),
                "left_png": _png_b64(self.left), "right_png": _png_b64(self.right),
                "depth_npy": None if self.depth is None else _npy_b64(np.asarray(self.depth, np.float32)),
                "segmentation_npy": None if self.segmentation is None else _npy_b64(np.asarray(self.segmentation))}

    @classmethod
    def from_dict(cls, d: dict) -> StereoFrame:
        """Return the StereoFrame of :meth:`to_dict`'s dict (images and arrays bit for bit)."""
        if not isinstance(d, dict) or d.get("format") != _FRAME_FORMAT:
            raise VisionError(f"not a {_FRAME_FORMAT} dict (format {d.get('format') if isinstance(d, dict) else d!r})")
        return cls(left=_png_from_b64(d["left_png"]), right=_png_from_b64(d["right_png"]),
                   camera=CameraModel.from_dict(d["camera"]), T_world_cam=np.asarray(d["T_world_cam"], dtype=float),
                   depth=None if d.get("depth_npy") is None else _npy_from_b64(d["depth_npy"]),
                   segmentation=None if d.get("segmentation_npy") is None else _npy_from_b64(d["segmentation_npy"]))


_FRAME_FORMAT = "rosebot.stereo_frame/1"


def _png_b64(rgb: np.ndarray) -> str:
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise VisionError("could not encode an image as PNG")
    return base64.b64encode(buf.tobytes()).decode("ascii")


def _png_from_b64(text: str) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(base64.b64decode(text), np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise VisionError("an image of the stereo frame dict is not a PNG")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _npy_b64(a: np.ndarray) -> str:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _npy_from_b64(text: str) -> np.ndarray:
    return np.load(io.BytesIO(base64.b64decode(text)), allow_pickle=False)


def save_camera_json(path: str | Path, camera: CameraModel, T_world_cam: np.ndarray | None = None) -> None:
    """Write ``camera.json``: intrinsics (px), baseline (m) and optionally the left camera pose in world."""
    d = {
        "format": "rosebot.camera/1",
        "frame": "left camera optical frame: x right, y down, z forward; metres",
        **camera.to_dict(),
    }
    if T_world_cam is not None:
        T = np.asarray(T_world_cam, dtype=float)
        offset = np.eye(4)
        offset[0, 3] = camera.baseline
        d["T_world_left"] = T.tolist()
        d["T_world_right"] = (T @ offset).tolist()
    Path(path).write_text(json.dumps(d, indent=2))


def load_camera_json(path: str | Path) -> tuple[CameraModel, np.ndarray | None]:
    """Return the CameraModel and the left camera's 4x4 world pose (or None) stored in ``camera.json``.

    Raises VisionError naming the file (and the key) for a missing, non-JSON or malformed file.
    """
    p = Path(path)
    if not p.is_file():
        raise VisionError(f"camera file {str(p)!r} does not exist" + (" (it is a folder)" if p.is_dir() else ""))
    try:
        d = json.loads(p.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise VisionError(f"camera file {str(p)!r} is not a JSON text file (binary content; an image?)") from None
    except json.JSONDecodeError as e:
        raise VisionError(f"camera file {str(p)!r} is not valid JSON: {e}") from None
    if not isinstance(d, dict):
        raise VisionError(f"camera file {str(p)!r} must hold a JSON object with the camera keys, got a "
                          f"{type(d).__name__}")
    try:
        camera = CameraModel.from_dict(d)
    except VisionError as e:
        raise VisionError(f"camera file {str(p)!r}: {e}") from None
    T = d.get("T_world_left")
    return camera, (None if T is None else _pose(T, f"camera file {str(p)!r}: key 'T_world_left'"))


def _pose(value: object, what: str) -> np.ndarray:
    """Return ``value`` as a finite 4x4 float pose, or raise VisionError starting with ``what``."""
    try:
        T = np.asarray(value)
    except ValueError:  # ragged nested lists
        raise VisionError(f"{what} must be a 4x4 array of numbers, got {value!r}") from None
    if T.dtype.kind not in "iuf":
        raise VisionError(f"{what} must be a 4x4 array of numbers, got {value!r}")
    if T.shape != (4, 4):
        raise VisionError(f"{what} must be a 4x4 array of numbers, got shape {T.shape}")
    T = T.astype(float)
    if not np.isfinite(T).all():
        raise VisionError(f"{what} must hold finite numbers, got {T.tolist()}")
    return T


def _as_points(points: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1 and p.shape[0] == 3:
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 3:
        raise VisionError(f"{name} must have shape (N, 3), got {p.shape}")
    return p
