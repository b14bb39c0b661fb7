"""The 3D replay: an episode recorded over simulated time into a Rerun ``.rrd`` file (``--rerun FILE.rrd``).

:class:`ReplayRecorder` is an :class:`~rosebot.sim.episodes.observers.EpisodeObserver` and a step hook: the
episode tells it what happens (phases, looks, plant models, cuts, outcomes) and every simulation step passes
it the scene, whose arm it samples every ``1 / rate_hz`` s of sim time. Everything is stamped on the timeline
``sim_time`` (seconds of simulated time, ``data.time``). Open a recording with ``rerun FILE.rrd`` (the viewer
comes with ``pip install 'rosebot[rerun]'``); rerun-sdk is imported only when a recorder is made.

Entities (everything under ``world/`` is in the world frame: z up, metres):

- ``world/arm/links``, ``world/arm/joints``: the arm's link frames' origins (base, shoulder, ..., cutter, then
  the jaw centre ``cut_point``) as one line strip and points, sampled from the scene's body positions;
- ``world/arm/camera_left``, ``world/arm/camera_right``: the wrist pair's optical frames (Transform3D, x right,
  y down, z forward) with their Pinhole (the frustums); at each look ``camera_left/image`` and
  ``camera_right/image`` (the stereo pair, JPEG), ``camera_left/depth`` (the pipeline's disparity as depth,
  ``fx B / d``, mm, up to ``MAX_DEPTH_M``) and ``camera_left/segmentation`` (the pipeline's branch mask, class 1);
- ``world/plant/truth``: the ground-truth centrelines on the plant (what the cuts left standing), with radii and
  labels ``branch <id>``, each round; ``world/plant/model``: the plant model the rules read, each round (none with
  the oracle, whose model is the truth); ``world/plant/view``: the reconstruction of the latest look (left out of
  the default 3D view; add it in the viewer);
- ``world/cuts/<k>/target`` (the cut the rules chose), ``localised`` and ``seen`` (the close look's cut point and
  the centreline it saw), ``jaw_centre`` (at the jaws' closing): cut ``k`` as numbered in the report;
- ``report/*``: the report's numbers as scalars, one sample per cut: its lateral error, tolerance and tracking
  error (mm), and the summary of the cuts so far as report.json counts them (chosen, attempted, within tolerance,
  success rate, with collisions);
- ``episode/log``: the phases and the plan segments as they start, and each cut's outcome, in words.

The file is written as ``FILE.part`` and moved to ``FILE`` when the episode closes, so a ``.rrd`` is whole.
:func:`merge_recordings` joins several episodes' files into one (each stays its own recording, named by its seed:
``rosebot evaluate --rerun``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from rosebot.sim.episodes.observers import EpisodeObserver, phase_of_segment
from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_skeleton import DETACHED
from rosebot.sim.world.scene import ARM_PREFIX

__all__ = ["ARM_CHAIN", "LOOK_HEIGHT_M", "MAX_DEPTH_M", "REPLAY_FILE", "TIMELINE", "ReplayRecorder", "merge_recordings",
           "require_rerun"]

#: The recording's timeline: simulated seconds.
TIMELINE = "sim_time"
#: An episode's recording inside its folder (``rosebot evaluate --rerun``).
REPLAY_FILE = "replay.rrd"
#: The arm's bodies from the base to the cutter, whose origins the link strip joins (then the jaw centre site).
ARM_CHAIN = ("base", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
             "wrist_3_link", "cutter")
_JAW_SITE = ARM_PREFIX + "cut_point"
_CAMERAS = {"camera_left": ARM_PREFIX + "left_camera", "camera_right": ARM_PREFIX + "right_camera"}
_TRUTH_RGB = (60, 170, 70)
_MODEL_RGB = (255, 140, 0)
_VIEW_RGB = (80, 160, 255)
_INSTALL = "--rerun needs pip install 'rosebot[rerun]'"
#: The report's summary numbers recorded after each cut (report.json's summary keys).
_COUNTS = ("cuts_planned", "cuts_attempted", "cuts_within_tolerance", "cut_success_rate", "collisions")
#: Depth beyond this (m) is left out of the recorded depth image: the garden behind the bush, not what is pruned.
MAX_DEPTH_M = 2.0
#: The 3D view looks at the bush's axis this high above its crown (m).
LOOK_HEIGHT_M = 0.35


def require_rerun():
    """Return the ``rerun`` module; raise SimError saying how to install it when rerun-sdk is missing."""
    try:
        import rerun
    except ImportError:
        raise SimError(_INSTALL) from None
    return rerun


def _part(path: Path) -> Path:
    return path.with_name(path.name + ".part")


class ReplayRecorder(EpisodeObserver):
    """Records an episode into the Rerun file ``path`` (see the module docstring); also a step hook for the arm.

    ``recording_id`` and ``name`` identify the recording (a merged file holds one per episode); ``rate_hz`` is how
    often the arm is sampled (per simulated second); ``images`` keeps the looks' images (stereo pair, depth,
    segmentation); ``jpeg_quality`` compresses the stereo pair.
    """

    def __init__(self, path: str | Path, recording_id: str, name: str, rate_hz: float = 20.0, images: bool = True,
                 jpeg_quality: int = 85) -> None:
        rr = require_rerun()
        import rerun.blueprint as rrb

        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise SimError(f"rate_hz must be > 0 (samples per simulated second), got {rate_hz!r}")
        self.rr = rr
        self.path = Path(path)
        self.rate_hz, self.images, self.jpeg_quality = float(rate_hz), bool(images), int(jpeg_quality)
        self.rec = rr.RecordingStream("rosebot", recording_id=str(recording_id))
        self.rec.send_recording_name(str(name))
        self._rrb = rrb
        self.rec.save(_part(self.path), default_blueprint=self._blueprint(None))
        self._static()
        self._t_last = -np.inf
        self._version = None
        self._ids: tuple = ()
        self._pinholes = False
        self._aimed = False
        self.samples = 0
        self._outcomes: list = []
        self._closed = False

    def _blueprint(self, look_at: np.ndarray | None):
        """Return the viewer's layout: the 3D world (looking at ``look_at``, world m, when known), the left camera
        with its mask, its depth, the report's numbers (mm, then counts) and the episode's log."""
        rrb = self._rrb
        eye = None
        if look_at is not None:
            c = np.asarray(look_at, dtype=float)
            eye = rrb.EyeControls3D(position=c + np.array([1.1, -1.1, 0.7]), look_target=c, eye_up=[0.0, 0.0, 1.0])
        return rrb.Blueprint(
            rrb.Horizontal(
                # Depth has its own panel, and the latest view's reconstruction is there to show when asked.
                rrb.Spatial3DView(name="world", origin="world", eye_controls=eye,
                                  contents=["+ $origin/**", "- $origin/arm/camera_left/depth", "- $origin/plant/view"]),
                rrb.Vertical(
                    rrb.Spatial2DView(name="left camera and mask", origin="world/arm/camera_left",
                                      contents=["$origin/image", "$origin/segmentation"]),
                    rrb.Spatial2DView(name="depth (mm)", origin="world/arm/camera_left", contents="$origin/depth"),
                    rrb.TimeSeriesView(name="per cut (mm)", origin="report",
                                       contents=["$origin/lateral_error_mm", "$origin/tolerance_mm",
                                                 "$origin/tracking_max_error_mm"]),
                    rrb.TimeSeriesView(name="so far (counts)", origin="report",
                                       contents=[f"$origin/{k}" for k in _COUNTS]),
                    rrb.TextLogView(name="episode", origin="episode"),
                    row_shares=[3, 3, 2, 2, 3]),
                column_shares=[3, 2]),
            collapse_panels=True)

    def _static(self) -> None:
        rr = self.rr
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log("world/arm/camera_left/segmentation", rr.AnnotationContext(
            [(0, "background", (0, 0, 0, 0)), (1, "branch", (255, 60, 200, 160))]), static=True)
        self.rec.log("report/lateral_error_mm", rr.SeriesPoints(markers="circle", marker_sizes=4.0), static=True)
        self.rec.log("report/tolerance_mm", rr.SeriesPoints(markers="cross", marker_sizes=4.0), static=True)

    def _at(self, sim_time_s: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(sim_time_s))

    def _text(self, sim_time_s: float, text: str, level: str = "INFO") -> None:
        self._at(sim_time_s)
        self.rec.log("episode/log", self.rr.TextLog(text, level=level))

    # -- the step hook: the arm over time -------------------------------------------------------------------

    def __call__(self, scene, t: float) -> None:
        """Return None; as a step hook, log the arm's pose when ``1 / rate_hz`` s of sim time have passed."""
        if float(scene.data.time) - self._t_last < 1.0 / self.rate_hz - 1e-9:
            return
        self.sample(scene)

    def sample(self, scene) -> None:
        """Return None; log the arm's link origins and camera poses (world) now, stamped at their sim time (s)."""
        from rosebot.sim.render.renderer import camera_model, camera_pose

        rr, m, d = self.rr, scene.model, scene.data
        self._t_last = float(d.time)
        if self._version != scene.version:  # the body ids, looked up again after a recompile (a cut, a base move)
            self._ids = tuple(m.body(ARM_PREFIX + b).id for b in ARM_CHAIN)
            self._version = scene.version
        if not self._pinholes:
            self._log_pinholes(camera_model(m))
        # After a step, body and site positions are those of the step before (MuJoCo computes them in mj_step1).
        self._at(max(float(d.time) - float(m.opt.timestep), 0.0))
        chain = np.vstack([d.xpos[list(self._ids)], d.site(_JAW_SITE).xpos[None]])
        self.rec.log("world/arm/links", rr.LineStrips3D([chain], radii=0.02, colors=(200, 200, 210)))
        self.rec.log("world/arm/joints", rr.Points3D(chain, radii=0.028, colors=(90, 90, 110)))
        for entity, name in _CAMERAS.items():
            self._pose(f"world/arm/{entity}", camera_pose(d, name))
        self.samples += 1

    def _log_pinholes(self, cam) -> None:
        for entity in _CAMERAS:
            self.rec.log(f"world/arm/{entity}", self.rr.Pinhole(
                image_from_camera=cam.K, resolution=[cam.width, cam.height], image_plane_distance=0.08), static=True)
        self._pinholes = True

    def _pose(self, entity: str, T: np.ndarray) -> None:
        T = np.asarray(T, dtype=float)
        self.rec.log(entity, self.rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))

    # -- the episode's events --------------------------------------------------------------------------------

    def phase(self, name, sim_time_s, cut_index=None, cut=None, note="") -> None:
        """Return None; log the phase in words and, with a cut, its target (world)."""
        words = name + (f": cut {cut_index}" if cut_index is not None else "") + (f" ({note})" if note else "")
        self._text(sim_time_s, words)
        if cut_index is not None and cut is not None:
            self.rec.log(f"world/cuts/{cut_index}/target", self.rr.Points3D(
                [np.asarray(cut.point, dtype=float)], radii=0.006, colors=(255, 220, 0),
                labels=[f"cut {cut_index}: {cut.rule} on branch {cut.branch_id}"]))

    def executing(self, plan, t0_s, looking) -> None:
        """Return None; log each segment of ``plan`` (with its phase) at the sim time it starts (s)."""
        starts = plan.starts
        for seg, s in zip(plan.segments, starts, strict=False):
            self._text(t0_s + float(s), f"  {phase_of_segment(seg.name, looking)}: {seg.name}", level="DEBUG")

    def _log_pair(self, sim_time_s: float, frame, T_world_cam: np.ndarray, depth_m: np.ndarray,
                  mask: np.ndarray) -> None:
        """Return None; log a stereo pair at its camera poses (world), with the left eye's depth (m; 0 where none)
        and branch mask."""
        rr = self.rr
        self._at(sim_time_s)
        cam = frame.camera
        if not self._pinholes:
            self._log_pinholes(cam)
        T_right = np.asarray(T_world_cam, dtype=float) @ np.array(
            [[1, 0, 0, cam.baseline], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
        self._pose("world/arm/camera_left", T_world_cam)
        self._pose("world/arm/camera_right", T_right)
        if self.images:
            self.rec.log("world/arm/camera_left/image", rr.Image(frame.left).compress(jpeg_quality=self.jpeg_quality))
            self.rec.log("world/arm/camera_right/image",
                         rr.Image(frame.right).compress(jpeg_quality=self.jpeg_quality))
            depth_mm = np.round(depth_m * 1e3).astype(np.uint16)
            self.rec.log("world/arm/camera_left/depth", rr.DepthImage(depth_mm, meter=1000.0))
            self.rec.log("world/arm/camera_left/segmentation", rr.SegmentationImage(np.asarray(mask, np.uint8)))

    def view(self, purpose, sim_time_s, frame, result, T_world_cam, reconstruction) -> None:
        """Return None; log the look: the stereo pair, depth and mask at the camera pose, and what it reconstructed."""
        depth = frame.camera.disparity_to_depth(result.disparity)
        depth[~(depth <= MAX_DEPTH_M)] = 0.0  # none (NaN) or the garden behind the bush: not drawn
        self._log_pair(sim_time_s, frame, T_world_cam, depth, result.mask)
        self._strips("world/plant/view", reconstruction.branches, _VIEW_RGB)
        self._text(sim_time_s, f"look ({purpose}): {len(reconstruction.branches)} branches")

    def close_view(self, role, sim_time_s, frame, T_world_cam, view, result) -> None:
        """Return None; log a close-look view: the stereo pair and the network's mask at the camera pose (no depth:
        the close look computes none), and the axis localised so far."""
        self._log_pair(sim_time_s, frame, T_world_cam, np.zeros(frame.camera.shape), view.left_prob > view.threshold)
        if result.found:
            axis = result.point + np.outer(np.linspace(-0.01, 0.01, 5), result.tangent)
            self.rec.log("world/plant/close_look", self.rr.LineStrips3D([axis], radii=0.5 * result.diameter_m,
                                                                        colors=(0, 200, 255)))
        self._text(sim_time_s, f"close look ({role}): " + ("axis found" if result.found else result.reason))

    def _strips(self, entity: str, branches, rgb, T: np.ndarray | None = None) -> None:
        strips, radii, labels = [], [], []
        for b in branches:
            p = np.asarray(b.points, dtype=float)
            if len(p) < 2:
                continue
            if T is not None:
                p = p @ T[:3, :3].T + T[:3, 3]
            strips.append(p)
            r = np.nan_to_num(np.asarray(b.radii, dtype=float), nan=0.002)
            radii.append(float(np.median(r)))  # one radius per strip: Rerun gives a strip one width
            labels.append(f"branch {b.id}")
        if strips:
            self.rec.log(entity, self.rr.LineStrips3D(strips, radii=radii, colors=rgb, labels=labels,
                                                      show_labels=False))
        else:
            self.rec.log(entity, self.rr.Clear(recursive=False))

    def model(self, model, sim_time_s, truth, T_world_plant, round_index) -> None:
        """Return None; log the ground truth (moved into the world) and the plant model of round ``round_index``."""
        self._at(sim_time_s)
        T = np.asarray(T_world_plant, dtype=float)
        if not self._aimed:  # the 3D view looks at the bush once its place is known
            self.rec.send_blueprint(self._blueprint(T[:3, 3] + [0.0, 0.0, LOOK_HEIGHT_M]))
            self._aimed = True
        self._strips("world/plant/truth", [b for b in truth.branches if b.parent != DETACHED], _TRUTH_RGB, T)
        if model is not None:
            self._strips("world/plant/model", model.branches, _MODEL_RGB)
        n = "the ground truth" if model is None else f"{len(model.branches)} branches"
        self._text(sim_time_s, f"round {round_index}: plant model of {n}")

    def localised(self, cut_index, cut, points_world, sim_time_s) -> None:
        """Return None; log the close look's cut point and the centreline it saw (world), or that it saw none."""
        self._at(sim_time_s)
        if cut is None:
            self._text(sim_time_s, f"cut {cut_index}: lost from view", level="WARN")
            return
        self.rec.log(f"world/cuts/{cut_index}/localised", self.rr.Points3D(
            [np.asarray(cut.point, dtype=float)], radii=0.005, colors=(0, 200, 255)))
        if points_world is not None and len(points_world) >= 2:
            self.rec.log(f"world/cuts/{cut_index}/seen", self.rr.LineStrips3D(
                [np.asarray(points_world, dtype=float)], radii=0.003, colors=(0, 200, 255)))

    def outcome(self, cut_index, outcome, sim_time_s) -> None:
        """Return None; log the jaw centre at closing (world) and the report's numbers so far (mm, counts)."""
        from rosebot.control.accuracy import cut_tolerance
        from rosebot.sim.episodes.report import EpisodeSummary

        rr = self.rr
        if outcome.jaw_centre_m is not None:
            self._at(outcome.sim_time_s if outcome.sim_time_s is not None else sim_time_s)
            colour = (40, 220, 40) if outcome.within_tolerance else (230, 40, 40)
            self.rec.log(f"world/cuts/{cut_index}/jaw_centre", rr.Points3D(
                [np.asarray(outcome.jaw_centre_m, dtype=float)], radii=0.005, colors=colour))
        self._outcomes.append(outcome)
        # The report's own summary of the cuts so far (the counts of report.json's "summary"; ik_failures aside).
        s = EpisodeSummary.of(self._outcomes, 0, 0.0, float(sim_time_s))
        scalars = {k: getattr(s, k) for k in _COUNTS}
        scalars["tolerance_mm"] = cut_tolerance(outcome.cut.diameter_m) * 1e3
        if outcome.lateral_error_m is not None:
            scalars["lateral_error_mm"] = outcome.lateral_error_m * 1e3
        if outcome.attempted and outcome.tracking_max_error_m is not None:
            scalars["tracking_max_error_mm"] = outcome.tracking_max_error_m * 1e3
        self._at(sim_time_s)
        for key, v in scalars.items():
            self.rec.log(f"report/{key}", rr.Scalars(float(v)))
        if outcome.within_tolerance:
            words = f"within tolerance ({outcome.lateral_error_m * 1e3:.2f} mm)"
        elif outcome.attempted:
            lat = "" if outcome.lateral_error_m is None else f" ({outcome.lateral_error_m * 1e3:.2f} mm)"
            words = f"missed{lat}" + (f": {outcome.failure_kind}" if outcome.failure_kind else "")
        else:
            words = f"not attempted: {outcome.failure_kind}"
        if outcome.collisions:
            words += f"; {len(outcome.collisions)} contacts"
        if getattr(outcome, "repeat_of", None) is not None:
            words += f"; branch cut again (cut {outcome.repeat_of} had severed it)"
        self._text(sim_time_s, f"cut {cut_index}: {words}", level="INFO" if outcome.within_tolerance else "WARN")

    def close(self) -> None:
        """Return None; finish the file: flush, close it and move ``FILE.part`` to ``FILE``."""
        if self._closed:
            return
        self._closed = True
        self.rec.flush()
        self.rec.disconnect()
        os.replace(_part(self.path), self.path)

    def discard(self) -> None:
        """Return None; drop an unfinished recording (its ``FILE.part``) when the run failed before it closed."""
        if self._closed:
            return
        self._closed = True
        self.rec.disconnect()
        _part(self.path).unlink(missing_ok=True)


def merge_recordings(paths: list[Path], out: str | Path) -> Path:
    """Return ``out`` after merging the ``.rrd`` files ``paths`` into it (``rerun rrd merge``; each stays a recording).

    Written as ``out.part`` and moved into place; a failure raises SimError with rerun's last line.
    """
    require_rerun()
    out = Path(out)
    if not paths:
        raise SimError("merge_recordings needs at least one .rrd file")
    part = _part(out)
    cmd = [sys.executable, "-m", "rerun", "rrd", "merge", *map(str, paths), "-o", str(part)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0 or not part.is_file():
        lines = (done.stderr or done.stdout or "no output").strip().splitlines()
        part.unlink(missing_ok=True)
        raise SimError(f"rerun rrd merge into {str(out)!r} failed: {lines[-1] if lines else 'no output'}")
    os.replace(part, out)
    return out
