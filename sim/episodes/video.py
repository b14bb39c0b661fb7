"""A video of a run: a step hook that renders the scene every 1/fps s of simulated time into an mp4.

Frames follow the scene's simulated time (``data.time``): frame k shows the scene at the first physics step at
or after k/fps s, and the mp4 plays at ``fps``, so its sim-time frames last as long as the simulation did.
After a recompile (a cut, a base move) the renderer is rebuilt on the new model.

Two kinds of video:

* **plain** (``rosebot cut``): a fixed outside view (a free camera) and, with ``wrist=True``, the left wrist
  camera beside it, no text.
* **explained** (``rosebot episode``; give the episode's :class:`~rosebot.sim.episodes.observers.Narration`):
  the recorder is also an episode observer. An outside view that follows the cutter (:class:`FollowCamera`)
  beside the left wrist camera, each ``width`` x ``height`` px, under a banner with the sim clock, the phase,
  the cut (number, rule, target branch) and its reason, above a strip with every cut's outcome. The aimed
  ground-truth branch is drawn in both views (yellow), the cut point as a ring, and the centreline the close
  look localised in the wrist view (cyan). Stills that take no sim time are inserted: the outcome of every cut
  (``OUTCOME_HOLD_S``) and, after every round of the rules, the plant model over the ground truth
  (``MODEL_STILL_S``; :mod:`.model_still`). ``frames`` counts all frames written, ``still_frames`` the stills
  among them, so ``(frames - still_frames) / fps`` is the simulated time (to within a frame).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rosebot.sim.episodes.observers import EpisodeObserver
from rosebot.sim.episodes.overlays import free_camera_intrinsics, free_camera_pose
from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_skeleton import DETACHED
from rosebot.sim.world.scene import ARM_PREFIX, Scene

__all__ = ["BANNER_PX", "FOOTER_PX", "LOCALISED_COLOUR", "MODEL_STILL_S", "OUTCOME_HOLD_S", "PHASE_COLOURS",
           "TARGET_COLOUR", "FollowCamera", "VideoRecorder", "arm_hides", "explained_frame_size", "frame_index"]

#: Height (px) of the explained video's banner (clock, phase, cut) and of its outcome strip below the views.
BANNER_PX = 64
FOOTER_PX = 32
#: Seconds of video (not of sim time) the plant-model still of each round and each cut's outcome are shown.
MODEL_STILL_S = 1.5
OUTCOME_HOLD_S = 1.0
#: Colours (RGB) of the phase chips in the banner.
PHASE_COLOURS = {"survey": (70, 140, 255), "choose": (190, 110, 255), "look": (0, 200, 190),
                 "approach": (255, 165, 0), "cut": (235, 40, 40), "retreat": (90, 200, 70), "done": (170, 170, 170)}
#: The aimed ground-truth branch and the cut point (yellow), the localised centreline (cyan).
TARGET_COLOUR = (255, 230, 0)
LOCALISED_COLOUR = (0, 235, 255)
_OK, _BAD, _TEXT, _DIM, _BG = (90, 220, 90), (255, 90, 80), (245, 245, 245), (175, 175, 175), (24, 24, 28)
_CUT_POINT_SITE = ARM_PREFIX + "cut_point"
_WRIST_CAMERA = ARM_PREFIX + "left_camera"
_PHASE_WORDS = {"survey": "the wrist camera surveys the bush",
                "choose": "the rules choose the next cut on the plant model",
                "look": "close look: the wrist camera localises the branch", "approach": "jaws open, moving in",
                "cut": "the jaws close", "retreat": "backing out", "done": "episode over"}


def arm_hides(scene: Scene, points, eye: np.ndarray, clearance_m: float = 0.06) -> int:
    """Return how many of ``points`` (world, m) the arm hides from an eye at ``eye`` (world, m).

    A point is hidden when the segment from it to the eye passes through an arm geom other than the cutter's
    own (the jaws are at the cut point) further than ``clearance_m`` from the point; the plant is not counted.
    """
    import mujoco

    m, d = scene.model, scene.data
    arm_group = np.array([0, 0, 1, 0, 0, 0], dtype=np.uint8)  # the arm's geoms are group 2 (scene.py)
    own = {m.body(ARM_PREFIX + name).id for name in ("cutter", "moving_jaw")}
    geomid = np.zeros(1, dtype=np.int32)
    hidden = 0
    for p in points:
        v = np.asarray(eye, dtype=float) - np.asarray(p, dtype=float)
        length = float(np.linalg.norm(v))
        v /= length
        start, travelled = np.asarray(p, dtype=float).copy(), 0.0
        for _ in range(6):  # step past the cutter's own geoms
            hit = mujoco.mj_ray(m, d, start, v, arm_group, 1, -1, geomid)
            if hit < 0 or travelled + hit >= length:
                break
            if travelled + hit > clearance_m and int(m.geom_bodyid[geomid[0]]) not in own:
                hidden += 1
                break
            travelled += float(hit) + 1e-3
            start = start + (float(hit) + 1e-3) * v
    return hidden


def frame_index(sim_time_s: float, fps: float, stills=()) -> int:
    """Return the index of the video frame showing sim time ``sim_time_s`` (s), counting the ``stills`` before it.

    ``stills`` are the recorder's (or the episode log's ``video_stills``); each came after ``sim_frames_before``
    sim-time frames.
    """
    k = int(np.floor(float(sim_time_s) * float(fps) + 1e-6))
    return k + sum(int(s["frames"]) for s in stills if int(s["sim_frames_before"]) <= k)


def explained_frame_size(width: int, height: int) -> tuple[int, int]:
    """Return (width, height) px of an explained frame whose two views are ``width`` x ``height`` px each."""
    return 2 * int(width), BANNER_PX + int(height) + FOOTER_PX


class FollowCamera:
    """MuJoCo free-camera parameters that follow the cutter: exponentially smoothed on simulated time.

    It looks at the middle of the cutter's cut point and the focus (the cut's target, else the bush), from
    0.7 m (the two together) up to 1.2 m (far apart), on the robot's side of the bush: one of the ``views``
    (degrees round the bush from the robot's side, elevation), so the arm is seen from beside, not behind the
    bush. The view kept is the first one from which the arm hides neither the cut point nor the focus (the
    ``hidden`` callback counts them); it changes only when the arm hides more from it than from another, and at
    most once every ``hold_s`` s of sim time.
    """

    #: (degrees round the bush from the robot's side, elevation in degrees) of the views, preferred first.
    VIEWS = ((70.0, -25.0), (-70.0, -25.0), (40.0, -35.0), (-40.0, -35.0), (95.0, -12.0), (-95.0, -12.0))

    def __init__(self, tau_s: float = 0.7, distance_range_m: tuple[float, float] = (0.7, 1.2),
                 views=VIEWS, hold_s: float = 1.0) -> None:
        if not tau_s > 0:
            raise SimError(f"tau_s must be > 0 (s), got {tau_s!r}")
        if not views:
            raise SimError("views must name at least one (side, elevation) in degrees")
        self.tau_s, self.hold_s = float(tau_s), float(hold_s)
        self.views = tuple((float(a), float(e)) for a, e in views)
        self.distance_range_m = (float(distance_range_m[0]), float(distance_range_m[1]))
        self.view_index = 0
        self._switched = -np.inf
        self._t: float | None = None
        self.lookat = np.zeros(3)
        self.distance = self.distance_range_m[1]
        self.azimuth, self.elevation = 0.0, self.views[0][1]

    def aim(self, t: float, tool: np.ndarray, focus: np.ndarray, base_xy, plant_xy,
            hidden=None) -> tuple[np.ndarray, float, float, float]:
        """Return the wanted (lookat (world, m), distance (m), azimuth, elevation (deg)) with the cutter at ``tool``.

        ``hidden(lookat, distance, azimuth, elevation)``, when given, returns how many of the points that matter
        the arm hides from that camera; ``t`` is the sim time (s).
        """
        tool, focus = np.asarray(tool, dtype=float), np.asarray(focus, dtype=float)
        lookat = 0.5 * (tool + focus)
        lo, hi = self.distance_range_m
        distance = float(np.clip(lo + 0.9 * np.linalg.norm(tool - focus), lo, hi))
        to_base = np.asarray(base_xy, dtype=float) - np.asarray(plant_xy, dtype=float)
        bearing = np.degrees(np.arctan2(to_base[1], to_base[0]))  # the robot's side of the bush

        def params(k: int) -> tuple[float, float]:
            side, elevation = self.views[k]
            # MuJoCo's free camera stands at lookat - distance * forward: azimuth is where it looks, not where it is.
            return float(bearing + side - 180.0), elevation

        if hidden is not None and t - self._switched >= self.hold_s:
            counts = [int(hidden(lookat, distance, *params(k))) for k in range(len(self.views))]
            best = int(np.argmin(counts))  # the first of the least hidden
            if counts[best] < counts[self.view_index]:
                self.view_index, self._switched = best, float(t)
        return (lookat, distance, *params(self.view_index))

    def update(self, t: float, lookat: np.ndarray, distance: float, azimuth: float,
               elevation: float) -> tuple[np.ndarray, float, float, float]:
        """Return the camera's (lookat, distance, azimuth, elevation) at sim time ``t`` (s), eased toward these."""
        if self._t is None or t < self._t:
            self._t, self.lookat, self.distance = float(t), np.asarray(lookat, float), float(distance)
            self.azimuth, self.elevation = float(azimuth), float(elevation)
            return self.lookat.copy(), self.distance, self.azimuth, self.elevation
        a = 1.0 - np.exp(-(float(t) - self._t) / self.tau_s)
        self._t = float(t)
        self.lookat = self.lookat + a * (np.asarray(lookat, dtype=float) - self.lookat)
        self.distance += a * (float(distance) - self.distance)
        self.azimuth += a * ((float(azimuth) - self.azimuth + 180.0) % 360.0 - 180.0)  # the short way round
        self.elevation += a * (float(elevation) - self.elevation)
        return self.lookat.copy(), float(self.distance), float(self.azimuth), float(self.elevation)


#: x264's constant-rate factor for the episode videos (lower is better and bigger; x264's default is 23).
VIDEO_CRF = 28


class VideoRecorder(EpisodeObserver):
    """A step hook writing views of ``scene`` every 1/fps s of sim time to ``path`` (mp4); see the module docstring.

    Plain: the free camera ``lookat`` (world, m), ``distance`` (m), ``azimuth`` and ``elevation`` (deg), with the
    wrist view beside it when ``wrist``. Explained when ``narration`` is given (with the episode's ``cutter`` for
    the ground truth, and a ``title`` for the banner): then it is an episode observer too.
    """

    def __init__(self, path: Path, scene: Scene, width: int, height: int, fps: float, lookat=(0.4, 0.0, 0.4),
                 distance: float = 1.4, azimuth: float = 100.0, elevation: float = -12.0,
                 wrist: bool = False, shadows: bool = True, narration=None, cutter=None, title: str = "") -> None:
        import imageio.v2 as imageio

        from rosebot.sim.render.renderer import Renderer

        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 16 or v % 8:
                raise SimError(f"{name} must be a multiple of 8 px (>= 16), got {v!r}")
        dt = float(scene.model.opt.timestep)
        if not (np.isfinite(fps) and 0 < fps <= 1.0 / dt + 1e-9):
            raise SimError(f"fps must be in (0, {1.0 / dt:g}] (one frame per physics step at most), got {fps!r}")
        if narration is not None and cutter is None:
            raise SimError("cutter must be given with narration: the explained video draws the ground truth")
        self._Renderer = Renderer
        self.scene = scene
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.wrist = bool(wrist) or narration is not None
        self.narration, self.cutter, self.title = narration, cutter, str(title)
        self.fixed_view = dict(lookat=tuple(float(x) for x in lookat), distance=distance, azimuth=azimuth,
                               elevation=elevation)
        self.camera = FollowCamera()
        # x264 at constant quality 28: the rendered sensor noise makes every frame costly to code, and at
        # imageio's quality 7 the seed-0 demo (51 s) was 40 MB; at CRF 28 it is about a fifth, text still sharp.
        self._writer = imageio.get_writer(str(path), fps=self.fps, codec="libx264", quality=None,
                                          ffmpeg_params=["-crf", str(VIDEO_CRF), "-preset", "veryfast"],
                                          macro_block_size=8, ffmpeg_log_level="error")
        self._renderer = Renderer(scene, width=self.width, height=self.height, shadows=shadows)
        self._version = scene.version
        self.shadows = bool(shadows)
        #: Frames written (sim-time frames and stills), and the stills among them.
        self.frames = 0
        self.still_frames = 0
        #: The stills inserted: kind ("model" or "outcome"), round or cut number, first frame index, frames, the sim
        #: time (s) and the sim-time frames before it.
        self.stills: list[dict] = []
        #: The phase of every sim-time frame's first frame where it changed: (frame index, phase).
        self.phases: list[tuple[int, str]] = []
        self._sim_frames = 0
        self._raw = None  # the last sim-time frame's views and what they were drawn from (explained)
        self._cut_start = (0.0, 0)  # sim time (s) and cutter events when the current cut began
        self._pending = None  # the last round's plant model, until its still is shown
        self._closed = False

    # -- the step hook --------------------------------------------------------------------------------

    def __call__(self, scene: Scene, t: float) -> None:
        """Return None; as a step hook, append the frames due by the scene's sim time (1/fps s apart)."""
        due = int(np.floor(float(self.scene.data.time) * self.fps + 1e-6)) + 1 - self._sim_frames
        if due <= 0:
            return
        img = self.frame()
        for _ in range(due - 1):  # the sim clock jumped (never by a step hook's 2 ms): keep the durations equal
            self._append(img)
            self._sim_frames += 1

    def frame(self) -> np.ndarray:
        """Return the sim-time frame appended now (RGB uint8): the views (and, explained, their overlays)."""
        if self.scene.version != self._version:
            self._renderer.close()
            self._renderer = self._Renderer(self.scene, width=self.width, height=self.height, shadows=self.shadows)
            self._version = self.scene.version
        if self.narration is None:
            panels = [self._renderer.view(**self.fixed_view)]
            if self.wrist:
                panels.append(self._renderer.rgb(_WRIST_CAMERA))
            img = np.concatenate(panels, axis=1)
        else:
            self._raw = self._render_views()
            img = self.decorate(self._raw)
            phase = self._raw["phase"]
            if not self.phases or self.phases[-1][1] != phase:
                self.phases.append((self.frames, phase))
        self._append(img)
        self._sim_frames += 1
        return img

    def _append(self, img: np.ndarray) -> None:
        self._writer.append_data(img)
        self.frames += 1

    def _still(self, img: np.ndarray, seconds: float, **what) -> None:
        """Return None; append ``img`` for ``seconds`` of video that take no sim time, and log it."""
        n = max(1, int(round(seconds * self.fps)))
        self.stills.append({**what, "first_frame": self.frames, "frames": n, "sim_time_s": float(self.scene.data.time),
                            "sim_frames_before": self._sim_frames})
        for _ in range(n):
            self._append(img)
        self.still_frames += n

    # -- the explained video --------------------------------------------------------------------------

    def _focus(self) -> np.ndarray | None:
        """Return the current cut's point (world, m; refined once localised), or None when no cut is worked on."""
        n = self.narration
        if n.current is None:
            return None
        cut = n.localised_cut if n.localised_cut is not None else n.current.cut
        return np.asarray(cut.point, dtype=float)

    def _render_views(self) -> dict:
        """Return the outside and wrist images of now with the cameras, clock and phase they were taken at."""
        from rosebot.sim.render.renderer import camera_pose

        scene, n = self.scene, self.narration
        t = float(scene.data.time)
        T_wp = self.cutter.plant_pose(0)
        bush = np.array([T_wp[0, 3], T_wp[1, 3], 0.35])
        tool = scene.site_pose(_CUT_POINT_SITE)[:3, 3]
        focus = self._focus()
        points = [tool] + ([] if focus is None else [focus])
        wanted = self.camera.aim(t, tool, bush if focus is None else focus, scene.base_pose[:2], bush[:2],
                                 lambda *view: arm_hides(scene, points, free_camera_pose(*view)[:3, 3]))
        cam = self._renderer.view_camera(*self.camera.update(t, *wanted))
        outside = self._renderer.rgb(cam)
        wrist = self._renderer.rgb(_WRIST_CAMERA)
        return {"t": t, "phase": n.phase_at(t), "outside": outside, "wrist": wrist,
                "T_outside": free_camera_pose(cam.lookat, cam.distance, cam.azimuth, cam.elevation),
                "K_outside": free_camera_intrinsics(scene.model.vis.global_.fovy, self.width, self.height),
                "T_wrist": camera_pose(scene.data, _WRIST_CAMERA), "K_wrist": self._renderer.camera.K,
                "camera": (np.array(cam.lookat, dtype=float), float(cam.distance), float(cam.azimuth),
                           float(cam.elevation))}

    @property
    def last_camera(self) -> tuple[np.ndarray, float, float, float] | None:
        """Return the outside camera of the last sim-time frame: lookat (world, m), distance (m), azimuth, elevation
        (deg), as :meth:`rosebot.sim.render.renderer.Renderer.view` takes them; None before the first (or plain)."""
        return None if self._raw is None else self._raw["camera"]

    def _target_points(self) -> np.ndarray | None:
        """Return the aimed ground-truth branch's standing centreline (world, N x 3 m), or None."""
        cur = self.narration.current
        if cur is None or cur.target_branch_id is None:
            return None
        sk = self.cutter.skeletons[0]
        if cur.target_branch_id not in sk.ids:
            return None
        b = sk.branch(cur.target_branch_id)
        if b.parent == DETACHED:
            return None
        T = self.cutter.plant_pose(0)
        return np.asarray(b.points, dtype=float) @ T[:3, :3].T + T[:3, 3]

    def decorate(self, raw: dict, card: str | None = None, card_ok: bool | None = None) -> np.ndarray:
        """Return the explained frame (RGB uint8) of ``raw`` views: overlays, banner, outcome strip (and a ``card``)."""
        import cv2

        from rosebot.sim.episodes.overlays import draw_marker, draw_polyline, draw_text, project_points

        W, H = self.width, self.height
        outside, wrist = raw["outside"].copy(), raw["wrist"].copy()
        target, focus, n = self._target_points(), self._focus(), self.narration
        local = n.localised_points if n.localised_cut is not None else None
        for img, T, K, width in ((outside, raw["T_outside"], raw["K_outside"], 3),
                                 (wrist, raw["T_wrist"], raw["K_wrist"], 4)):
            if target is not None:
                draw_polyline(img, *project_points(target, T, K), TARGET_COLOUR, width, alpha=0.7)
            if focus is not None:
                uv, front = project_points(focus, T, K)
                if front[0]:
                    draw_marker(img, uv[0], TARGET_COLOUR, 10 if img is wrist else 8)
            if local is not None and img is wrist:  # on top: the few centimetres the close look saw, and its samples
                uv, front = project_points(local, T, K)
                draw_polyline(img, uv, front, LOCALISED_COLOUR, 3, alpha=0.9)
                for u, v in uv[front & (np.abs(uv[:, 0]) < 4 * W) & (np.abs(uv[:, 1]) < 4 * H)]:
                    cv2.circle(img, (int(round(u)), int(round(v))), 3, LOCALISED_COLOUR, -1, cv2.LINE_AA)
        self._legend(outside, "outside view, following the cutter", local_line=False)
        self._legend(wrist, "left wrist camera", local_line=local is not None)
        frame = np.empty((BANNER_PX + H + FOOTER_PX, 2 * W, 3), np.uint8)
        frame[:] = _BG
        frame[BANNER_PX:BANNER_PX + H, :W] = outside
        frame[BANNER_PX:BANNER_PX + H, W:] = wrist
        self._banner(frame, raw)
        self._footer(frame, raw["t"])
        if card is not None:
            colour = _OK if card_ok else _BAD
            draw_text(frame, card, (24, BANNER_PX + 76), 1.0, colour, 2, box=(0, 0, 0), pad=10)
        return frame

    def _legend(self, img: np.ndarray, caption: str, local_line: bool) -> None:
        """Return None; write the panel's caption (top left) and what its lines mean (bottom left) on ``img``."""
        import cv2

        from rosebot.sim.episodes.overlays import draw_text

        draw_text(img, caption, (10, 24), 0.6, _TEXT, 1, box=(0, 0, 0))
        items = [(TARGET_COLOUR, "target branch (ground truth)"), (TARGET_COLOUR, "cut point")]
        if local_line:
            items.append((LOCALISED_COLOUR, "localised centreline (vision)"))
        y = img.shape[0] - 12 - 22 * (len(items) - 1)
        for colour, words in items:
            cv2.rectangle(img, (6, y - 15), (250, y + 6), (0, 0, 0), -1)
            if words == "cut point":
                cv2.circle(img, (22, y - 4), 7, colour, 2, cv2.LINE_AA)
            else:
                cv2.line(img, (10, y - 4), (34, y - 4), colour, 3, cv2.LINE_AA)
            draw_text(img, words, (42, y), 0.45, _TEXT, 1)
            y += 22

    def _banner(self, frame: np.ndarray, raw: dict) -> None:
        """Return None; draw the clock, the phase chip, the cut and its reason across the top of ``frame``."""
        import cv2

        from rosebot.sim.episodes.overlays import draw_text, fit_text, text_width

        n, phase = self.narration, raw["phase"]
        W = frame.shape[1]
        x = draw_text(frame, f"t = {raw['t']:5.1f} s", (14, 28), 0.8, _TEXT, 2)
        chip = phase.upper()
        cw = text_width(chip, 0.7, 2) + 24
        cv2.rectangle(frame, (x + 20, 6), (x + 20 + cw, 36), PHASE_COLOURS.get(phase, _DIM), -1)
        draw_text(frame, chip, (x + 32, 29), 0.7, (0, 0, 0), 2)
        x += 20 + cw + 20
        if self.title:
            tw = text_width(self.title, 0.55)
            draw_text(frame, self.title, (W - tw - 14, 27), 0.55, _DIM, 1)
        else:
            tw = 0
        cur = n.current
        if cur is not None:
            words = f"cut {cur.index}: {cur.rule}"
            if cur.target_branch_id is None:
                words += " (no ground-truth branch)"
            elif cur.target_distance_m is not None and cur.target_distance_m > 0.01:  # vision put it beside a branch
                words += f", nearest branch {cur.target_branch_id} is {100 * cur.target_distance_m:.0f} cm away"
            else:
                words += f" on branch {cur.target_branch_id}"
            draw_text(frame, fit_text(words, W - x - tw - 40, 0.7, 2), (x, 29), 0.7, _TEXT, 2)
        note = _PHASE_WORDS.get(phase, "")
        if phase == "survey" and n.note:
            note = f"{n.note}: {note}"
        line = f"{note}" + (f"   |   why this cut: {cur.reason}" if cur is not None and phase != "survey" else "")
        draw_text(frame, fit_text(line, W - 28, 0.55), (14, 56), 0.55, _DIM, 1)

    def _footer(self, frame: np.ndarray, t: float) -> None:
        """Return None; draw every cut's outcome so far (and the jaws' closing, before it is judged) at the bottom."""
        from rosebot.sim.episodes.overlays import draw_text, fit_text

        n = self.narration
        y, x, W = frame.shape[0] - 10, 14, frame.shape[1]
        x = draw_text(frame, "outcomes:", (x, y), 0.55, _DIM, 1) + 12
        items = [(f"cut {k}: {words}", _OK if ok else _BAD) for k, words, ok in n.history]
        cur = n.current
        if cur is not None and all(k != cur.index for k, _, _ in n.history):
            t0, e0 = self._cut_start
            closing = [e for e in self.cutter.events[e0:] if e.time_s >= t0 - 1e-9]
            if closing:
                e = closing[0]
                what = f"severed branch {e.branch_id}" if e.outcome == "severed" else f"{e.outcome}"
                items.append((f"cut {cur.index}: jaws closed at {e.time_s:.1f} s, {what} (judging...)", _TEXT))
            elif n.last_outcome:
                items.append((f"cut {cur.index}: {n.last_outcome}", _OK if n.last_outcome_ok else _BAD))
            else:
                items.append((f"cut {cur.index}: under way", _DIM))
        if not items:
            draw_text(frame, "none yet", (x, y), 0.55, _DIM, 1)
        shown = []
        for words, colour in reversed(items):  # the latest first, as many as fit
            shown.insert(0, (words, colour))
            if sum(len(w) for w, _ in shown) * 10 > W - x - 40:
                shown.pop(0)
                break
        if len(shown) < len(items):
            x = draw_text(frame, "...", (x, y), 0.55, _DIM, 1) + 14
        for words, colour in shown:
            x = draw_text(frame, fit_text(words, W - x - 10, 0.55), (x, y), 0.55, colour, 1) + 22

    # -- observer events ------------------------------------------------------------------------------

    def phase(self, name, sim_time_s, cut_index=None, cut=None, note="") -> None:
        """Return None; show the last round's plant model (with the cut chosen, if one is); note a new cut's start."""
        self._model_still(cut_index, cut)
        if cut_index is not None and cut is not None:
            self._cut_start = (float(sim_time_s), len(self.cutter.events))

    def outcome(self, cut_index, outcome, sim_time_s) -> None:
        """Return None; hold the last frame with the cut's outcome on it for OUTCOME_HOLD_S s of video."""
        if self.narration is None or self._raw is None or self._closed:
            return
        words = f"cut {cut_index}: {self.narration.last_outcome}"
        self._still(self.decorate(self._raw, card=words, card_ok=bool(outcome.within_tolerance)), OUTCOME_HOLD_S,
                    kind="outcome", cut=int(cut_index))

    def model(self, model, sim_time_s, truth, T_world_plant, round_index) -> None:
        """Return None; keep the round's plant model for its still, shown when the next phase (a cut) begins."""
        if self.narration is not None and not self._closed:
            self._model_still()  # a round that no cut followed
            self._pending = (model, truth, np.asarray(T_world_plant, dtype=float), int(round_index))

    def _model_still(self, cut_index: int | None = None, cut=None) -> None:
        """Return None; show the pending round's plant model over the ground truth for MODEL_STILL_S s of video."""
        from rosebot.sim.episodes.model_still import model_still
        from rosebot.sim.episodes.plant_models import aim_at

        if self._pending is None:
            return
        model, truth, T_wp, round_index = self._pending
        self._pending = None
        W, H = explained_frame_size(self.width, self.height)
        note = "oracle vision: the plant model is the ground truth" if model is None else ""
        words = ""
        if cut is not None:
            aim = aim_at(truth, T_wp, np.asarray(cut.point, dtype=float)).branch_id
            words = f"cut {cut_index}, {cut.rule} on branch {aim}"
        img = model_still(W, H, model, truth, T_wp, round_index, T_wp[:2, 3] - np.asarray(self.scene.base_pose[:2]),
                          note, None if cut is None else cut.point, words)
        self._still(img, MODEL_STILL_S, kind="model", round=round_index)

    def close(self) -> None:
        """Return None; finish the mp4 and free the renderer (a second call does nothing)."""
        if self._closed:
            return
        if self.narration is not None:
            self._model_still()
        self._closed = True
        self._writer.close()
        self._renderer.close()
