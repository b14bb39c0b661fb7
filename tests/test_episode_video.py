"""The episode video explains the episode: its overlays sit where the scene is, it lasts as long as the simulation.

The projection the overlays use is checked against MuJoCo's own render (segmentation of the free camera); the
narration names the ground-truth branch a cut aims at; an oracle episode's mp4 is decoded and its duration,
stills, banner, phases and target highlight are checked against the episode's log and a plain render.
"""

import json

import imageio.v3 as iio
import numpy as np
import pytest

from rosebot.pruning import Cut
from rosebot.sim.episodes.episode import Episode, EpisodeConfig
from rosebot.sim.episodes.observers import Narration
from rosebot.sim.episodes.overlays import free_camera_intrinsics, free_camera_pose, project_points
from rosebot.sim.episodes.video import BANNER_PX, PHASE_COLOURS, FollowCamera, frame_index
from rosebot.sim.render.renderer import Renderer
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.plant_skeleton import plant_pose
from rosebot.sim.world.scene import branch_geom_name, build_scene


def _bush(seed: int):
    seeds = run_seeds(seed)
    skeleton = generate_plant(seeds.rng("plant"))
    geometry = plant_geometry(skeleton)
    return skeleton, geometry, plant_pose(geometry.position, geometry.yaw), seeds


def test_free_camera_projection_lands_on_the_rendered_branches():
    skeleton, geometry, T_wp, seeds = _bush(5)
    scene = build_scene([geometry], env="garden", seed=seeds.rng("scene"))
    W, H = 720, 480
    with Renderer(scene, width=W, height=H, shadows=False) as r:
        cam = r.view_camera((*geometry.position[:2], 0.35), 0.9, 120.0, -20.0)
        ids = r.geom_ids(cam)
    T = free_camera_pose(cam.lookat, cam.distance, cam.azimuth, cam.elevation)
    K = free_camera_intrinsics(scene.model.vis.global_.fovy, W, H)

    def share_on_branch(offset):
        hits = total = 0
        for b in skeleton.branches:
            uv, front = project_points(np.asarray(b.points) @ T_wp[:3, :3].T + T_wp[:3, 3], T, K)
            uv = np.round(uv + offset).astype(int)
            ok = front & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            gid = scene.model.geom(branch_geom_name(0, b.id)).id
            hits += int(np.sum(ids[uv[ok, 1], uv[ok, 0]] == gid))
            total += int(ok.sum())
        return hits / max(total, 1)

    exact = share_on_branch(np.zeros(2))
    # Leaves hide some of the centreline; a few pixels off, the thin branches are missed far more often.
    assert exact > 0.3
    assert exact > 1.6 * max(share_on_branch(np.array([3.0, 0.0])), share_on_branch(np.array([0.0, 3.0])))


def test_narration_names_the_ground_truth_branch_aimed_at():
    skeleton, geometry, T_wp, _ = _bush(5)
    b = skeleton.branches[7]
    point = T_wp[:3, :3] @ b.points[len(b.points) // 2] + T_wp[:3, 3]
    n = Narration()
    n.model(None, 0.0, skeleton, T_wp, 0)
    # A plant-model cut (vision): its branch id is the reconstruction's, not the ground truth's.
    n.phase("look", 0.0, 1, Cut(9999, point + [0.0, 0.0, 0.004], [0.0, 0.0, 1.0], 0.005, "r", "why", "world"))
    assert n.current.target_branch_id == b.id and n.current.model_branch_id == 9999
    assert n.current.target_distance_m == pytest.approx(0.004, abs=0.002)


def test_follow_camera_eases_on_sim_time():
    cam = FollowCamera(tau_s=0.5)
    a = cam.update(0.0, np.zeros(3), 1.0, 10.0, -20.0)
    assert np.allclose(a[0], 0.0) and a[1] == 1.0
    b = cam.update(0.5, np.array([1.0, 0.0, 0.0]), 1.0, 200.0, -20.0)  # one time constant later
    assert b[0][0] == pytest.approx(1.0 - np.exp(-1.0))
    assert b[2] == pytest.approx(10.0 - 170.0 * (1.0 - np.exp(-1.0)))  # the short way round, through 0 deg


def _near(img: np.ndarray, colour, tol: float) -> np.ndarray:
    return np.linalg.norm(img.astype(float) - np.asarray(colour, float), axis=-1) < tol


def _yellow(img: np.ndarray) -> int:
    """Return the pixels that look like the target line (blended over the scene, after h264)."""
    x = img.astype(int)
    return int(np.sum((x[..., 0] > 150) & (x[..., 1] > 140) & (x[..., 2] < 90) & (np.abs(x[..., 0] - x[..., 1]) < 60)))


@pytest.mark.slow
def test_the_episode_video_lasts_the_sim_time_and_draws_its_overlays(tmp_path):
    config = EpisodeConfig(seed=5, oracle_vision=True, max_cuts=1)
    episode = Episode(config, tmp_path, log=lambda *a: None)
    episode.begin()
    while not episode.done and episode.candidates:
        episode.cut(episode.candidates[0])
    report = episode.finish()
    ep, rec = episode.state, episode.state.recorder
    assert report.summary.cuts_attempted == 1

    frames = iio.imread(tmp_path / "episode.mp4")
    fps = iio.immeta(tmp_path / "episode.mp4")["fps"]
    log = json.loads((tmp_path / "episode_log.json").read_text())
    W, H = config.video_width, config.video_height
    assert fps == config.fps and frames.shape[1:] == (576, 2 * W, 3)
    # Duration: every frame decoded; the sim-time frames last the simulated time (to a frame), the stills apart.
    assert len(frames) == log["video_frames"] == rec.frames
    assert log["video_still_frames"] == rec.still_frames == sum(s["frames"] for s in log["video_stills"]) > 0
    sim_frames = len(frames) - rec.still_frames
    assert 0.0 <= sim_frames / fps - report.summary.sim_s <= 1.0 / fps + 1e-9
    # A plant-model still after each round of the rules, an outcome held after each cut.
    kinds = [s["kind"] for s in log["video_stills"]]
    assert kinds.count("model") == len(log["rounds"]) and kinds.count("outcome") == len(report.cuts)
    still = np.zeros(len(frames), bool)
    for s in log["video_stills"]:
        still[s["first_frame"]:s["first_frame"] + s["frames"]] = True
        if s["kind"] == "model":  # the matplotlib figure: a white page with blue and grey lines
            page = frames[s["first_frame"] + s["frames"] // 2]
            assert page.mean() > 200 and _near(page, (31, 89, 217), 60).sum() > 500
        else:  # the outcome in large green letters (within tolerance)
            card = frames[s["first_frame"] + s["frames"] // 2, BANNER_PX:BANNER_PX + H, :W]
            assert _near(card, (90, 220, 90), 50).sum() > 800
    sim = frames[~still]
    # The banner: dark, with text; its phase chip names the phases in the order the narration had them.
    banner = sim[:, :BANNER_PX]
    assert np.median(banner) < 50 and all((f.min(axis=-1) > 200).sum() > 150 for f in banner)
    shown = []
    for f in banner[:, 6:36]:
        counts = {p: int(_near(f, c, 45).sum()) for p, c in PHASE_COLOURS.items() if p != "done"}
        p = max(counts, key=counts.get)
        if counts[p] > 1000 and (not shown or shown[-1] != p):
            shown.append(p)
    assert shown == [p for _, p in rec.phases]
    assert [p for p in shown if p in ("approach", "cut", "retreat")] == ["approach", "cut", "retreat"]
    # The frame of the jaws' closing (the report's sim time) shows the cut phase.
    closing = frames[frame_index(report.cuts[0].sim_time_s, fps, log["video_stills"])]
    assert _near(closing[6:36], PHASE_COLOURS["cut"], 45).sum() > 1000
    # The target branch is drawn in both views: the last frame against a plain render of the same cameras now.
    lookat, distance, azimuth, elevation = rec.last_camera
    with Renderer(ep.scene, width=W, height=H, shadows=False) as r:
        plain_outside = r.view(lookat, distance, azimuth, elevation)
        plain_wrist = r.rgb("arm/left_camera")
    last = sim[-1, BANNER_PX:BANNER_PX + H]
    assert _yellow(last[:, :W]) > _yellow(plain_outside) + 150
    assert _yellow(last[:, W:]) > _yellow(plain_wrist) + 150
