"""``rosebot view``: MuJoCo's interactive viewer on an episode's scene, or replaying a finished episode in it.

``--seed S`` (with ``--env``) opens the scene an episode of that seed starts in, built the episode's own way
(:func:`rosebot.sim.episodes.episode.episode_scene`): the bush, the garden, the arm at home pose and the mower at
the seed's stand-off. Nothing is simulated; the viewer's camera is free (drag to turn, scroll to zoom).

``--episode DIR`` replays ``DIR/trajectory.npz`` (:mod:`rosebot.sim.episodes.trajectory`) in the scene of that
episode's seed and garden: every frame sets the arm's and the jaw's joint angles and the base pose for the sim
time ``--speed`` x the wall time since the start (interpolated between the 50 Hz samples), then
``viewer.sync()``; the last pose is held once the trajectory ends. Cuts are not replayed: the bush is shown as it
stood before the first cut.

The viewer needs a display (GLFW on X11 or Wayland; ``xvfb-run`` where there is none); ``MUJOCO_GL`` may be unset.
``--seconds N`` closes the window after N s of wall time (for scripts and tests). Exit 0 once the window is
closed or the time is up, 2 on bad input or when no window can be opened.
"""

from __future__ import annotations

import argparse
import os
import queue
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from rosebot.sim.cli.checks import positive_float, seed

__all__ = ["register"]

#: How long the viewer's window may take to open before the command gives up (s of wall time).
OPEN_TIMEOUT_S = 60.0
#: The states a second handed to the viewer (Hz of wall time).
SYNC_RATE_HZ = 60.0


def _check_display() -> None:
    """Return None when GLFW can open a window here; SimError saying why not (no display, no OpenGL on it)."""
    from rosebot.sim.errors import SimError

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise SimError("no display: rosebot view opens a window; set DISPLAY (an X server) or run it under "
                       "xvfb-run")
    try:
        import glfw
    except ImportError as e:
        raise SimError(f"the viewer needs the glfw package ({e}); pip install glfw") from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        window = None
        if glfw.init():
            glfw.window_hint(glfw.VISIBLE, 0)
            window = glfw.create_window(64, 64, "rosebot probe", None, None)
            glfw.default_window_hints()
            if window:
                glfw.destroy_window(window)
    if not window:
        why = "; ".join(str(w.message) for w in caught) or "glfw.init or glfw.create_window failed"
        display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        raise SimError(f"cannot open a window on display {display!r} ({why})")


def _launch(model, data):
    """Return the passive viewer's handle and its threads; SimError when its window does not open."""
    import mujoco.viewer

    from rosebot.sim.errors import SimError

    before = set(threading.enumerate())
    failures: list[str] = []
    kept_hook = threading.excepthook
    threading.excepthook = lambda a: failures.append(f"{a.exc_type.__name__}: {a.exc_value}")
    handles: queue.Queue = queue.Queue(1)
    # The right panel's joint sliders are left out: nothing is simulated, and a replay sets the joints itself.
    starter = threading.Thread(target=lambda: handles.put(mujoco.viewer.launch_passive(
        model, data, show_right_ui=False)), daemon=True)
    starter.start()
    deadline = time.monotonic() + OPEN_TIMEOUT_S
    try:
        while True:
            try:
                handle = handles.get(timeout=0.2)
                break
            except queue.Empty:
                if failures or not starter.is_alive() or time.monotonic() > deadline:
                    raise SimError("MuJoCo's viewer could not open its window (" + (
                        "; ".join(failures) or f"no window after {OPEN_TIMEOUT_S:.0f} s") + ")") from None
    finally:
        threading.excepthook = kept_hook
    threads = [t for t in threading.enumerate() if t not in before and t is not starter]
    return handle, threads


def _camera(viewer, base_xy, plant_xy) -> None:
    """Return None; aim the viewer's free camera at the arm and the bush from their side (world m, degrees)."""
    base, plant = np.asarray(base_xy, float), np.asarray(plant_xy, float)
    d = plant - base
    with viewer.lock():
        viewer.cam.lookat[:] = [*(0.5 * (base + plant)), 0.5]
        viewer.cam.distance = 2.2
        viewer.cam.azimuth = float(np.rad2deg(np.arctan2(d[1], d[0]))) + 90.0
        viewer.cam.elevation = -20.0


def _show(scene, plant_xy, trajectory, seconds: float | None, speed: float) -> tuple[int, float, float]:
    """Return (states synced, sim time shown last s, wall s) of showing ``scene`` (replaying ``trajectory``)."""
    import mujoco

    from rosebot.sim.world.scene import BASE_BODY

    m, d = scene.model, scene.data
    arm, jaw_adr, base_id = scene.arm_qpos_adr, scene.jaw_qpos_adr, m.body(BASE_BODY).id
    viewer, threads = _launch(m, d)
    frames, shown = 0, 0.0
    start = time.monotonic()
    try:
        _camera(viewer, scene.base_pose[:2], plant_xy)
        while viewer.is_running():
            elapsed = time.monotonic() - start
            if trajectory is not None:
                shown = min(float(trajectory.t_s[0]) + speed * elapsed, trajectory.duration_s)
                q, jaw, (x, y, yaw) = trajectory.at(shown)
                with viewer.lock():
                    d.qpos[arm], d.qpos[jaw_adr], d.qvel[:] = q, jaw, 0.0
                    m.body_pos[base_id] = [x, y, 0.0]
                    m.body_quat[base_id] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
                    mujoco.mj_forward(m, d)
            viewer.sync()
            frames += 1
            if seconds is not None and elapsed >= seconds:
                break
            time.sleep(1.0 / SYNC_RATE_HZ)
    finally:
        viewer.close()
        for t in threads:  # the window's thread must be done before GLFW terminates at exit
            t.join(timeout=10.0)
    return frames, shown, time.monotonic() - start


def _cmd_view(args: argparse.Namespace) -> int:
    from rosebot.sim.episodes.episode import EpisodeConfig, episode_scene
    from rosebot.sim.episodes.trajectory import TRAJECTORY_FILE, load_trajectory
    from rosebot.sim.errors import SimError

    trajectory = None
    if args.episode is not None:
        if args.seed is not None or args.env is not None:
            raise SimError("--episode replays its own seed and garden: give --seed and --env only without it")
        folder = Path(args.episode)
        if not folder.is_dir():
            raise SimError(f"--episode {args.episode!r} is not a folder; give the --out folder of `rosebot episode`")
        if not (folder / TRAJECTORY_FILE).is_file():
            raise SimError(f"--episode {args.episode!r} has no {TRAJECTORY_FILE}; episodes write one when they finish")
        trajectory = load_trajectory(folder / TRAJECTORY_FILE)
        config = EpisodeConfig(seed=trajectory.seed, env=trajectory.env, video=False)
    else:
        config = EpisodeConfig(seed=0 if args.seed is None else args.seed, env=args.env, video=False)
    _check_display()
    _, geometry, _, scene = episode_scene(config)
    plant_xy = (float(geometry.position[0]), float(geometry.position[1]))
    what = (f"replaying {args.episode} ({trajectory.duration_s:.1f} s of sim time, {len(trajectory.t_s)} samples)"
            if trajectory is not None else "the episode's scene at its start")
    print(f"rosebot view: seed {config.seed}, {config.environment}: {what}; close the window to end", flush=True)
    frames, shown, wall = _show(scene, plant_xy, trajectory, args.seconds, args.speed)
    if trajectory is None:
        print(f"rosebot view: showed seed {config.seed} for {wall:.1f} s ({frames} frames synced)")
    else:
        print(f"rosebot view: replayed {shown:.2f} s of {trajectory.duration_s:.2f} s of sim time at {args.speed:g}x "
              f"in {frames} frames over {wall:.1f} s; the bush is shown as it stood before the first cut (cuts "
              "recompile the scene and are not in the trajectory)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``view`` sub-command to ``sub``."""
    from rosebot.sim.cli.choices import environment_names

    p = sub.add_parser("view", help="MuJoCo's interactive viewer on an episode's scene, or replaying a finished one",
                       description="Needs a display (xvfb-run where there is none). Exit codes: 0 the window was "
                                   "shown until closed or --seconds; 2 bad input or no window could be opened.")
    p.add_argument("--seed", type=seed, default=None,
                   help="show the scene an episode of this seed starts in (default 0)")
    p.add_argument("--env", default=None,
                   help=f"garden environment: {environment_names()} (default: the seed's turn of the four)")
    p.add_argument("--episode", default=None, metavar="DIR",
                   help="replay the arm's trajectory of a finished episode (DIR/trajectory.npz, `rosebot episode "
                        "--out DIR`) in its scene")
    p.add_argument("--seconds", type=positive_float, default=None,
                   help="close the window after this many seconds of wall time (default: when you close it)")
    p.add_argument("--speed", type=positive_float, default=1.0,
                   help="replay speed: seconds of sim time per second of wall time (default 1)")
    p.set_defaults(func=_cmd_view)
