"""Off-screen rendering of the wrist stereo pair (RGB, metric depth, branch segmentation) and of views.

One GL context and one ``MjrContext`` per renderer. A stereo pair costs three passes: left RGB with its
depth buffer read from the same pass, right RGB, and a flat-shaded segmentation pass of the left camera.

Anti-aliasing is opt-in (``msaa``: 2, 4 or 8 samples a pixel), for datasets where thin branches must stay
whole: the RGB passes then draw into a second, multisampled ``MjrContext``, while depth and labels still come
from the single-sample one (read together from the segmentation pass), so they stay exact: a resolved
multisample buffer would blend the segment colours, and so the labels, at every edge.

Fork-safe with EGL: a process forked from one that rendered (multiprocessing's "fork" context, Gymnasium's
default for ``AsyncVectorEnv``) opens its own EGL display, and a renderer it inherited makes its GL context anew
there on first use (see "fork safety" below).
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import weakref

import mujoco
import numpy as np

from rosebot.control.frames import LEFT_CAMERA, RIGHT_CAMERA
from rosebot.sim.errors import SimError
from rosebot.sim.world.scene import ARM_PREFIX, Scene
from rosebot.vision.camera import CameraModel, StereoFrame

__all__ = ["MSAA_CHOICES", "Renderer", "camera_model", "camera_pose", "check_msaa"]

#: Multisamples a pixel a Renderer's RGB passes may take (0: no anti-aliasing).
MSAA_CHOICES = (0, 2, 4, 8)


def check_msaa(msaa: object) -> int:
    """Return ``msaa`` as an int sample count of MSAA_CHOICES; SimError naming the argument otherwise."""
    if isinstance(msaa, bool) or not isinstance(msaa, (int, np.integer)) or msaa not in MSAA_CHOICES:
        raise SimError(f"msaa must be one of {list(MSAA_CHOICES)} samples a pixel, got {msaa!r}")
    return int(msaa)

#: Scenery types an outside view's camera is kept in front of (walls, fences, hedges, shrubs).
_BLOCKERS = {int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)}
# Optical frame (x right, y down, z forward) from a MuJoCo camera frame (x right, y up, looking -z).
_MJ_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


def _gl_context(width: int, height: int):
    """Return an off-screen GL context of the backend MUJOCO_GL names (EGL when unset); SimError when none.

    The backend's context class is created here, not taken from ``mujoco.GLContext``: that one follows MUJOCO_GL
    as it was when ``mujoco`` was imported (GLFW, which needs a display, when unset). Nothing sets MUJOCO_GL for
    the process, so MuJoCo's interactive viewer (GLFW) works beside off-screen EGL rendering.
    """
    from rosebot.sim import check_gl_backend

    backend = check_gl_backend()
    if backend == "egl":
        _egl_display_of_this_process()
    hook = sys.unraisablehook
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.glfw import GLContext
        return GLContext(width, height)
    except Exception as e:  # noqa: BLE001 - each backend fails its own way when its library is missing
        failure = f"{type(e).__name__}: {e}"
        # The half-built context's __del__ fails too once the traceback is released: keep that off stderr.
        sys.unraisablehook = lambda _: None
    try:
        gc.collect()
    finally:
        sys.unraisablehook = hook
    raise SimError(f"MUJOCO_GL={backend!r}: could not create an off-screen OpenGL context ({failure}); install that "
                   "backend's library or use egl (Mesa's libEGL)")


# -- fork safety ----------------------------------------------------------------------------------------------
# Mesa's llvmpipe keeps worker threads per EGL display. A forked child (multiprocessing's default "fork" context:
# gymnasium's AsyncVectorEnv) inherits the parent's initialised display but none of its threads, so the first GL
# call there that needs them waits for ever (seen in mjr_uploadTexture). Mesa caches one display per platform and
# native display, and eglTerminate does not give a fresh one, so a child opens its display on a platform no
# ancestor opened: MuJoCo's device display first, then Mesa's surfaceless one (EGL_MESA_platform_surfaceless).

#: EGL_PLATFORM_SURFACELESS_MESA (EGL_MESA_platform_surfaceless).
_EGL_PLATFORM_SURFACELESS = 0x31DD
#: This process's EGL state: the platform of ``mujoco.egl.EGL_DISPLAY`` and the platforms an ancestor opened.
_EGL = {"platform": None, "inherited": frozenset()}
#: The renderers alive in this process (so that a forked child can set its inherited ones aside).
_LIVE: weakref.WeakSet = weakref.WeakSet()
#: What a forked child inherited: the renderers alive at the fork (until one is used there) and the GL objects the
#: used ones set aside. Kept alive and never freed there, not even at exit: their GL objects are the parent's, and
#: freeing them would call GL on a display without its threads, or delete the ids of the child's own contexts. The
#: list holds one reference nothing owns, so it is never freed.
_INHERITED: list = []
ctypes.pythonapi.Py_IncRef(ctypes.py_object(_INHERITED))


def _after_fork_in_child() -> None:
    """Return None; in a forked child, set the parent's EGL display and renderers aside (no GL call is made).

    A renderer the child then uses makes its GL context anew in the child (:meth:`Renderer._adopt`).
    """
    egl = sys.modules.get("mujoco.egl")
    if egl is not None and egl.EGL_DISPLAY is not None:
        _EGL["inherited"] = _EGL["inherited"] | {_EGL["platform"] or "device"}
        egl.EGL_DISPLAY = None
    _EGL["platform"] = None
    _INHERITED.extend(_LIVE)


os.register_at_fork(after_in_child=_after_fork_in_child)


def _egl_display_of_this_process() -> None:
    """Return None; make sure ``mujoco.egl.EGL_DISPLAY`` is one this process may render on (SimError if none is).

    In a process no ancestor of which rendered, MuJoCo opens its device display as usual. In a forked child of
    one that did, a display on a platform no ancestor opened is initialised here and handed to ``mujoco.egl``.
    """
    import mujoco.egl as egl

    if egl.EGL_DISPLAY is not None:
        return
    if not _EGL["inherited"]:
        _EGL["platform"] = "device"  # mujoco.egl.GLContext opens it
        return
    EGL = egl.EGL
    for platform in ("device", "surfaceless"):
        if platform in _EGL["inherited"]:
            continue
        if platform == "device":
            display = egl.create_initialized_egl_device_display()
        else:
            client = EGL.eglQueryString(EGL.EGL_NO_DISPLAY, EGL.EGL_EXTENSIONS) or b""
            if b"EGL_MESA_platform_surfaceless" not in client.split():
                continue
            display = EGL.eglGetPlatformDisplayEXT(_EGL_PLATFORM_SURFACELESS, EGL.EGL_DEFAULT_DISPLAY, None)
            if display == EGL.EGL_NO_DISPLAY or EGL.eglInitialize(display, None, None) != EGL.EGL_TRUE:
                continue
        if display != EGL.EGL_NO_DISPLAY:
            egl.EGL_DISPLAY = display  # mujoco's atexit hook, inherited, terminates this one
            _EGL["platform"] = platform
            return
    raise SimError(f"process {os.getpid()} was forked from processes that had already rendered on every EGL display "
                   f"Mesa offers here ({', '.join(sorted(_EGL['inherited']))}): start it with multiprocessing's "
                   "'spawn' or 'forkserver' method, or render in the parent only after forking")


def _camera_id(model: mujoco.MjModel, name: str) -> int:
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if cid < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise SimError(f"camera {name!r} does not exist; cameras are {names}")
    return cid


def camera_model(model: mujoco.MjModel, left: str = ARM_PREFIX + LEFT_CAMERA,
                 right: str = ARM_PREFIX + RIGHT_CAMERA) -> CameraModel:
    """Return the stereo CameraModel (pixels, metres) read from the MJCF cameras ``left`` and ``right``."""
    lid, rid = _camera_id(model, left), _camera_id(model, right)
    w, h = (int(x) for x in model.cam_resolution[lid])
    if not np.allclose(model.cam_intrinsic[lid], model.cam_intrinsic[rid]) or not np.array_equal(
        model.cam_resolution[lid], model.cam_resolution[rid]
    ):
        raise SimError(f"cameras {left!r} and {right!r} must have identical intrinsics for a rectified pair")
    fx_len, fy_len, px_len, py_len = model.cam_intrinsic[lid]
    sw, sh = model.cam_sensorsize[lid]
    if sw <= 0 or sh <= 0:
        # fovy-only camera: square pixels, principal point at the image centre.
        f = 0.5 * h / np.tan(np.deg2rad(model.cam_fovy[lid]) / 2)
        fx = fy = f
        cx, cy = w / 2 - 0.5, h / 2 - 0.5
    else:
        fx, fy = fx_len * w / sw, fy_len * h / sh
        cx = w / 2 - 0.5 + px_len * w / sw
        cy = h / 2 - 0.5 - py_len * h / sh
    # Baseline: distance between the two cameras along the left camera's x axis (body frame).
    offset = model.cam_pos[rid] - model.cam_pos[lid]
    if model.cam_bodyid[lid] != model.cam_bodyid[rid]:
        raise SimError(f"cameras {left!r} and {right!r} must be mounted on the same body")
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.cam_quat[lid])
    offset_cam = R.reshape(3, 3).T @ offset
    baseline = float(offset_cam[0])
    if baseline <= 0 or abs(offset_cam[1]) > 1e-9 or abs(offset_cam[2]) > 1e-9:
        raise SimError(f"cameras {left!r}/{right!r} are not a rectified pair along +x: offset {offset_cam}")
    return CameraModel(width=w, height=h, fx=float(fx), fy=float(fy), cx=float(cx), cy=float(cy),
                       baseline=baseline)


def camera_pose(data: mujoco.MjData, name: str = ARM_PREFIX + LEFT_CAMERA) -> np.ndarray:
    """Return the 4x4 world pose (m) of camera ``name``'s optical frame (x right, y down, z forward)."""
    cam = data.camera(name)
    T = np.eye(4)
    T[:3, :3] = cam.xmat.reshape(3, 3) @ _MJ_TO_OPTICAL
    T[:3, 3] = cam.xpos
    return T


class Renderer:
    """An off-screen renderer for one Scene's model at a fixed image size (default: the camera's own)."""

    def __init__(self, scene: Scene, width: int | None = None, height: int | None = None,
                 max_geom: int = 20000, shadows: bool = True, msaa: int = 0) -> None:
        msaa = check_msaa(msaa)
        self.scene = scene
        #: Draw the lights' shadows (each costs a depth pass per light and image: ~3x slower).
        self.shadows = bool(shadows)
        #: Multisamples a pixel of the RGB passes (0: none); depth and labels are single-sample, exact.
        self.msaa = msaa
        model = scene.model
        self.camera = camera_model(model)
        width = self.camera.width if width is None else width
        height = self.camera.height if height is None else height
        if not (isinstance(width, (int, np.integer)) and isinstance(height, (int, np.integer))) or (
            width <= 0 or height <= 0
        ):
            raise SimError(f"width and height must be positive integers (px), got {width}x{height}")
        ow, oh = model.vis.global_.offwidth, model.vis.global_.offheight
        if width > ow or height > oh:
            raise SimError(f"image size {width}x{height} exceeds the scene's off-screen buffer {ow}x{oh}")
        self.width, self.height = int(width), int(height)
        if (self.width, self.height) != (self.camera.width, self.camera.height):
            self.camera = self.camera.scaled(self.width, self.height)
        self._open_gl(model)
        _LIVE.add(self)
        self._scn = mujoco.MjvScene(model, maxgeom=max_geom)
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[:] = 1
        # Not drawn: group 3 (the invisible contact capsules of falling pieces) and 5 (geoms a rig hides, such as
        # the robot of the dataset rig): transparent geoms cost two blended passes and mask the labels.
        self._opt.geomgroup[3] = 0
        self._opt.geomgroup[5] = 0
        self._opt.sitegroup[:] = 0
        self._cam = mujoco.MjvCamera()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._depth = np.empty((self.height, self.width), dtype=np.float32)
        extent = model.stat.extent
        self._near = float(np.float32(model.vis.map.znear * extent))
        self._far = float(np.float32(model.vis.map.zfar * extent))
        self._left = _camera_id(model, ARM_PREFIX + LEFT_CAMERA)
        self._right = _camera_id(model, ARM_PREFIX + RIGHT_CAMERA)

    def _open_gl(self, model: mujoco.MjModel) -> None:
        """Return None; make this process's GL context and MjrContexts for ``model`` (at the off-screen size)."""
        self._gl = _gl_context(model.vis.global_.offwidth, model.vis.global_.offheight)
        self._pid = os.getpid()
        self._gl.make_current()
        self._ctx = self._context(model, 0)
        # The RGB passes' context: the same one, or a multisampled one (``offsamples`` is read when it is made).
        self._rgb_ctx = self._ctx if self.msaa == 0 else self._context(model, self.msaa)

    def _adopt(self) -> None:
        """Return None; in a forked child, set the parent's GL objects aside (never freed) and make this process's."""
        _INHERITED.append((self._gl, self._ctx, self._rgb_ctx))
        for i, r in enumerate(_INHERITED):
            if r is self:
                del _INHERITED[i]
                break
        self._gl = self._ctx = self._rgb_ctx = None
        self._open_gl(self.scene.model)

    @staticmethod
    def _context(model: mujoco.MjModel, samples: int) -> mujoco.MjrContext:
        """Return an off-screen MjrContext with ``samples`` multisamples a pixel (the model is left as it was)."""
        kept = int(model.vis.quality.offsamples)
        model.vis.quality.offsamples = samples
        try:
            ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)  # no text is drawn: the smallest font
        finally:
            model.vis.quality.offsamples = kept
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        return ctx

    def close(self) -> None:
        """Return None; free the GL resources (not in a forked child: they are the parent's, kept alive there)."""
        if getattr(self, "_pid", os.getpid()) != os.getpid():
            return
        if getattr(self, "_gl", None) is not None:
            # GL object ids are per context: freeing ours while another renderer's context is current would
            # delete that renderer's framebuffers and textures (its later images come back stale).
            self._gl.make_current()
        rgb_ctx = getattr(self, "_rgb_ctx", None)
        if rgb_ctx is not None and rgb_ctx is not getattr(self, "_ctx", None):
            rgb_ctx.free()
        self._rgb_ctx = None
        if getattr(self, "_ctx", None) is not None:
            self._ctx.free()
            self._ctx = None
        if getattr(self, "_gl", None) is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    # -- passes ---------------------------------------------------------------------------------------

    def _update(self, camera: int | mujoco.MjvCamera, segmentation: bool = False) -> None:
        if isinstance(camera, mujoco.MjvCamera):
            cam = camera
        else:
            cam = self._cam
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = camera
        if self._pid != os.getpid():  # made before this process was forked from its maker
            self._adopt()
        self._gl.make_current()
        mujoco.mjv_updateScene(self.scene.model, self.scene.data, self._opt, None, cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segmentation
        self._scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segmentation
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows and not segmentation

    def _linear_depth(self, buf: np.ndarray) -> np.ndarray:
        # Reverse-Z perspective depth buffer (1 at near, 0 at far) to metric z, as mujoco.Renderer does.
        zfar, znear = np.float32(self._far), np.float32(self._near)
        c = -(zfar + znear) / (zfar - znear)
        d = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c = np.float32(-0.5) * c - np.float32(0.5)
        d = np.float32(-0.5) * d
        z = d / (buf.astype(np.float64) + c)
        z[buf <= 0.0] = np.inf
        return z.astype(np.float32)

    def rgb(self, camera: int | str | mujoco.MjvCamera, depth: bool = False):
        """Return the RGB uint8 image (H, W, 3) of ``camera``; with ``depth`` also its z-depth (m, inf = none)."""
        if isinstance(camera, str):
            camera = _camera_id(self.scene.model, camera)
        self._update(camera)
        ctx = self._rgb_ctx
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        mujoco.mjr_render(self._rect, self._scn, ctx)
        same_pass = depth and ctx is self._ctx
        mujoco.mjr_readPixels(self._rgb, self._depth if same_pass else None, self._rect, ctx)
        rgb = np.flipud(self._rgb).copy()
        if not depth:
            return rgb
        if not same_pass:  # multisampled: depth from a single-sample pass, exact at every pixel centre
            self._update(camera, segmentation=True)
            self._render_single(depth=True)
        return rgb, self._linear_depth(np.flipud(self._depth))

    def _render_single(self, depth: bool) -> None:
        """Draw the updated scene into the single-sample context; read its pixels (and depth) into the buffers."""
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        mujoco.mjr_render(self._rect, self._scn, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._depth if depth else None, self._rect, self._ctx)

    def _segids(self, camera: int | str | mujoco.MjvCamera, depth: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Return (segid + 1 image (H, W), model geom id of every segid + 1: -1 for none) of a flat-colour pass.

        With ``depth`` the pass's depth buffer is read into the renderer's depth buffer too.
        """
        if isinstance(camera, str):
            camera = _camera_id(self.scene.model, camera)
        self._update(camera, segmentation=True)
        self._render_single(depth)
        img = np.flipud(self._rgb).astype(np.int32)
        segid = img[..., 0] + (img[..., 1] << 8) + (img[..., 2] << 16)
        geom = np.full(self._scn.ngeom + 2, -1, dtype=np.int32)
        for i in range(self._scn.ngeom):
            g = self._scn.geoms[i]
            if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                geom[g.segid + 1] = g.objid
        return np.clip(segid, 0, len(geom) - 1), geom

    def geom_ids(self, camera: int | str | mujoco.MjvCamera = ARM_PREFIX + LEFT_CAMERA) -> np.ndarray:
        """Return the (H, W) int32 image of the model geom seen at every pixel of ``camera`` (-1: none, the sky)."""
        segid, geom = self._segids(camera)
        return geom[segid]

    def segmentation(self, camera: int | str | mujoco.MjvCamera = ARM_PREFIX + LEFT_CAMERA) -> np.ndarray:
        """Return the (H, W) int32 branch label image of ``camera`` (0 = not a branch)."""
        return self._labels(*self._segids(camera))

    def _labels(self, segid: np.ndarray, geom: np.ndarray) -> np.ndarray:
        lut = np.where(geom >= 0, self.scene.geom_label[np.maximum(geom, 0)], 0).astype(np.int32)
        return lut[segid]

    def stereo(self, depth: bool = True, segmentation: bool = True) -> StereoFrame:
        """Return the StereoFrame of the wrist pair at the current state (left pose in the world frame)."""
        z = seg = None
        if self.msaa and segmentation:  # depth and labels from one single-sample pass, RGB multisampled
            left = self.rgb(self._left)
            seg = self._labels(*self._segids(self._left, depth=depth))
            if depth:
                z = self._linear_depth(np.flipud(self._depth))
        elif depth:
            left, z = self.rgb(self._left, depth=True)
        else:
            left = self.rgb(self._left)
        right = self.rgb(self._right)
        if segmentation and seg is None:
            seg = self.segmentation(self._left)
        return StereoFrame(left=left, right=right, camera=self.camera,
                           T_world_cam=camera_pose(self.scene.data), depth=z, segmentation=seg)

    def clear_distance(self, lookat, distance: float, azimuth: float, elevation: float) -> float:
        """Return the free camera's distance (m) from ``lookat``, shortened so no wall, fence or hedge is between.

        Rays from round ``lookat`` toward the camera (MuJoCo's free camera: azimuth/elevation in degrees) are
        cast against the scenery that hides a garden (``env/`` planes, boxes and ellipsoids: walls, fences,
        hedges, shrubs; not thin rods, the robot or the plants); the camera stops 5 cm before the nearest hit
        (at least 0.2 m).
        """
        a, e = np.deg2rad(float(azimuth)), np.deg2rad(float(elevation))
        back = -np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        side = np.cross(back, [0.0, 0.0, 1.0])
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
        up = np.cross(side, back)
        m, d = self.scene.model, self.scene.data
        groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
        geomid = np.zeros(1, dtype=np.int32)
        nearest = float(distance)
        for off in (np.zeros(3), 0.06 * side, -0.06 * side, 0.06 * up, -0.06 * up):
            start, travelled = np.asarray(lookat, dtype=float) + off, 0.0
            for _ in range(8):  # step past anything that is not scenery (the arm, the mower)
                hit = mujoco.mj_ray(m, d, start, back, groups, 1, -1, geomid)
                if hit < 0 or travelled + hit >= nearest:
                    break
                g = int(geomid[0])
                if m.geom(g).name.startswith("env/") and int(m.geom_type[g]) in _BLOCKERS:
                    nearest = travelled + float(hit)
                    break
                travelled += float(hit) + 1e-3
                start = start + (float(hit) + 1e-3) * back
        return float(distance) if nearest >= distance else max(0.2, nearest - 0.05)

    def view(self, lookat=(0.5, 0.0, 0.4), distance: float = 1.7, azimuth: float = 60.0,
             elevation: float = -22.0) -> np.ndarray:
        """Return an RGB image from a free camera around ``lookat`` (world m; azimuth/elevation in degrees).

        The default looks at the bush and the arm from the side; a camera that would stand behind a wall,
        fence or hedge is moved in front of it (:meth:`clear_distance`), so every environment's view shows the plant.
        """
        return self.rgb(self.view_camera(lookat, distance, azimuth, elevation))

    def view_camera(self, lookat=(0.5, 0.0, 0.4), distance: float = 1.7, azimuth: float = 60.0,
                    elevation: float = -22.0) -> mujoco.MjvCamera:
        """Return the free camera :meth:`view` renders from (world m, degrees; in front of any wall or fence)."""
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = lookat
        cam.distance = self.clear_distance(lookat, distance, azimuth, elevation)
        cam.azimuth = azimuth
        cam.elevation = elevation
        return cam
