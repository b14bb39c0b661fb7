"""``rosebot view`` and the trajectory it replays: recording, the file, bad input, and the viewer under Xvfb.

The viewer tests start their own Xvfb on a free display (``-displayfd``) and skip when Xvfb is not installed
(Debian: ``apt-get install xvfb``; ``make install-dev`` installs it when it can).
"""

import json
import os
import re
import select
import shutil
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from rosebot.sim.cli import main
from rosebot.sim.episodes.episode import EpisodeConfig, episode_scene
from rosebot.sim.episodes.trajectory import TRAJECTORY_FORMAT, Trajectory, TrajectoryRecorder, load_trajectory
from rosebot.sim.errors import SimError
from rosebot.sim.world.scene import build_scene

CLI = [sys.executable, "-m", "rosebot.sim.cli"]


def test_the_recorder_samples_at_its_rate_and_catches_a_base_move():
    scene = build_scene()
    rec = TrajectoryRecorder(scene, seed=0, env=scene.env, rate_hz=50.0)
    steps = round(0.1 / scene.model.opt.timestep)
    for _ in range(steps):
        mujoco.mj_step(scene.model, scene.data)
        rec(scene, float(scene.data.time))
    traj = rec.trajectory()
    assert np.allclose(traj.t_s, [0.0, 0.02, 0.04, 0.06, 0.08, 0.10], atol=1e-9)
    assert np.array_equal(traj.q_rad[-1], scene.data.qpos[scene.arm_qpos_adr])
    assert traj.jaw_rad[-1] == scene.data.qpos[scene.jaw_qpos_adr]
    assert np.allclose(traj.base_xyyaw, 0.0, atol=1e-12)
    scene.move_base(0.1, -0.2, 0.3)  # recompiles; the next step is sampled at once, 2 ms after the last sample
    mujoco.mj_step(scene.model, scene.data)
    rec(scene, float(scene.data.time))
    traj = rec.trajectory()
    assert len(traj.t_s) == 7 and np.allclose(traj.base_xyyaw[-1], [0.1, -0.2, 0.3])
    assert traj.t_s[-1] - traj.t_s[-2] == pytest.approx(scene.model.opt.timestep)


def test_a_trajectory_interpolates_joints_and_holds_the_base():
    traj = Trajectory(np.array([0.0, 1.0]), np.array([np.zeros(6), np.ones(6)]), np.array([0.0, 0.4]),
                      np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5]]), seed=3, env="garden")
    q, jaw, base = traj.at(0.25)
    assert np.allclose(q, 0.25) and jaw == pytest.approx(0.1) and np.array_equal(base, [0.0, 0.0, 0.0])
    q, jaw, base = traj.at(7.0)  # held after the end
    assert np.allclose(q, 1.0) and jaw == pytest.approx(0.4) and np.array_equal(base, [1.0, 2.0, 0.5])
    with pytest.raises(SimError, match="q_rad"):
        Trajectory(np.zeros(2), np.zeros((2, 5)), np.zeros(2), np.zeros((2, 3)), 0, "garden")
    with pytest.raises(SimError, match="decrease"):
        Trajectory(np.array([1.0, 0.0]), np.zeros((2, 6)), np.zeros(2), np.zeros((2, 3)), 0, "garden")


def test_a_trajectory_file_round_trips_and_a_bad_one_is_one_error(tmp_path):
    traj = Trajectory(np.linspace(0, 1, 5), np.random.default_rng(0).normal(size=(5, 6)), np.linspace(0, 0.4, 5),
                      np.zeros((5, 3)), seed=7, env="fence")
    path = traj.save(tmp_path / "trajectory.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.npz"]  # no temporary left behind
    with np.load(path) as z:
        assert str(z["format"]) == TRAJECTORY_FORMAT
        assert {"t_s", "q_rad", "jaw_rad", "base_xyyaw"} <= set(z.files)
    back = load_trajectory(path)
    assert (back.seed, back.env) == (7, "fence")
    for name in ("t_s", "q_rad", "jaw_rad", "base_xyyaw"):
        assert np.array_equal(getattr(back, name), getattr(traj, name)), name
    np.savez_compressed(tmp_path / "other.npz", format=np.array("something/1"), t_s=np.zeros(1))
    with pytest.raises(SimError, match="not a rosebot trajectory"):
        load_trajectory(tmp_path / "other.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(SimError, match="text.npz"):
        load_trajectory(tmp_path / "text.npz")


def _one_line_error(capsys, needle: str) -> None:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rosebot view: error:") and needle in lines[0], lines


def test_view_refuses_bad_input_in_one_line(tmp_path, capsys, monkeypatch):
    assert main(["view", "--episode", str(tmp_path / "nowhere")]) == 2
    _one_line_error(capsys, "--episode")
    assert main(["view", "--episode", str(tmp_path)]) == 2
    _one_line_error(capsys, "trajectory.npz")
    assert main(["view", "--episode", str(tmp_path), "--seed", "1"]) == 2
    _one_line_error(capsys, "--episode")
    assert main(["view", "--env", "moon"]) == 2
    _one_line_error(capsys, "garden")
    if sys.platform.startswith("linux"):
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        assert main(["view", "--seed", "0", "--seconds", "1"]) == 2
        _one_line_error(capsys, "no display")


@pytest.fixture(scope="module")
def display():
    """Yield the DISPLAY of an Xvfb started for this module (skip where Xvfb is not installed)."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (Debian: apt-get install xvfb): the viewer needs a display")
    read, write = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(write), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
                            pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    text = b""
    while not text.endswith(b"\n") and select.select([read], [], [], 60.0)[0]:
        chunk = os.read(read, 64)
        if not chunk:
            break
        text += chunk
    number = text.decode().strip()
    try:
        if not number.isdigit():
            proc.kill()
            pytest.fail(f"Xvfb ({exe}) did not report a display number (exit code {proc.poll()})")
        yield f":{number}"
    finally:  # the pipe stays open while Xvfb runs: it dies of SIGPIPE when it writes to a closed one
        proc.terminate()
        proc.wait(timeout=30)
        os.close(read)


def _view_env(display: str, mujoco_gl: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")}
    env["DISPLAY"] = display
    if mujoco_gl is not None:
        env["MUJOCO_GL"] = mujoco_gl
    return env


def test_view_opens_the_seed_scene_with_mujoco_gl_unset(display):
    run = subprocess.run([*CLI, "view", "--seed", "0", "--seconds", "3"], capture_output=True, text=True,
                         env=_view_env(display, None), timeout=300)
    assert run.returncode == 0, run.stderr
    m = re.search(r"showed seed 0 for ([\d.]+) s \((\d+) frames synced\)", run.stdout)
    assert m, run.stdout
    assert float(m.group(1)) >= 3.0 and int(m.group(2)) >= 1


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """Return the --out folder of a short oracle episode (seed 5, one cut), run by the command."""
    out = tmp_path_factory.mktemp("view") / "ep"
    run = subprocess.run([*CLI, "episode", "--seed", "5", "--oracle-vision", "--max-cuts", "1", "--no-video",
                          "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode in (0, 3), run.stderr  # 3: did less than asked; the trajectory is written either way
    return out


@pytest.mark.slow
def test_an_episode_saves_the_trajectory_it_ran(episode):
    report = json.loads((episode / "report.json").read_text())
    traj = load_trajectory(episode / "trajectory.npz")
    assert (traj.seed, traj.env) == (5, report["env"])
    assert traj.t_s[0] == 0.0 and traj.duration_s == pytest.approx(report["summary"]["sim_s"], abs=1e-9)
    assert np.max(np.diff(traj.t_s)) <= 0.02 + 0.002 + 1e-9  # 50 Hz of sim time (and a step)
    # The recorded joints put MuJoCo's cut point where the jaws closed, as the report measured it.
    _, _, _, scene = episode_scene(EpisodeConfig(seed=traj.seed, env=traj.env, video=False))
    cuts = [c for c in report["cuts"] if c["attempted"] and c["jaw_centre_m"] is not None]
    assert cuts, "the episode closed the jaws on no cut"
    for cut in cuts:
        q, jaw, base = traj.at(cut["sim_time_s"])
        if not np.allclose(base, scene.base_pose):
            scene.move_base(*base)
        scene.data.qpos[scene.arm_qpos_adr], scene.data.qpos[scene.jaw_qpos_adr] = q, jaw
        mujoco.mj_forward(scene.model, scene.data)
        assert np.linalg.norm(scene.site_pose("arm/cut_point")[:3, 3] - cut["jaw_centre_m"]) < 1e-4


@pytest.mark.slow
def test_view_replays_a_finished_episode(display, episode):
    traj = load_trajectory(episode / "trajectory.npz")
    # As `make test` runs it (MUJOCO_GL=egl set), and fast enough to reach the end within its 3 s.
    run = subprocess.run([*CLI, "view", "--episode", str(episode), "--seconds", "3", "--speed", "50"],
                         capture_output=True, text=True, env=_view_env(display, "egl"), timeout=300)
    assert run.returncode == 0, run.stderr
    m = re.search(r"replayed ([\d.]+) s of ([\d.]+) s of sim time at 50x in (\d+) frames", run.stdout)
    assert m, run.stdout
    assert m.group(1) == m.group(2) == f"{traj.duration_s:.2f}" and int(m.group(3)) >= 1
