"""The 3D replay (``--rerun FILE.rrd``): recordings read back with rerun-sdk, checked against the run's own report.

Short runs: a vision episode with one survey view and one cut (images, depth, mask, plant model), a one-cut
ground-truth ``rosebot cut`` (the jaw centre at closing) and a two-episode evaluation (one recording each).
"""

import json
import sys
from collections import defaultdict

import numpy as np
import pytest

from rosebot.sim.cli import main
from rosebot.sim.episodes.replay import REPLAY_FILE, TIMELINE, require_rerun
from rosebot.sim.errors import SimError
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.plant_skeleton import DETACHED, plant_pose

rr_chunk = pytest.importorskip("rerun.chunk", reason="rerun-sdk is installed by make test (the rerun extra)")

#: Entities every recorded episode has (vision), as Rerun names them (leading slash).
EPISODE_ENTITIES = {
    "/world/arm/links", "/world/arm/joints", "/world/arm/camera_left", "/world/arm/camera_right",
    "/world/arm/camera_left/image", "/world/arm/camera_right/image", "/world/arm/camera_left/depth",
    "/world/arm/camera_left/segmentation", "/world/plant/truth", "/world/plant/model", "/world/plant/view",
    "/world/cuts/1/target", "/report/cuts_planned", "/report/cuts_within_tolerance", "/episode/log",
}


def _read(path):
    """Return {recording id: {entity: list of (sim_time s, row as a dict)}} of an .rrd file, static rows at None."""
    reader = rr_chunk.RrdReader(path)
    out = {}
    for store in reader.recordings():
        rows = defaultdict(list)
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            cols = [n for n in batch.schema.names if not n.startswith("rerun.") and n not in ("log_time", TIMELINE)]
            times = (batch.column(TIMELINE).cast("int64").to_pylist() if TIMELINE in batch.schema.names
                     else [None] * batch.num_rows)
            values = {c: batch.column(c).to_pylist() for c in cols}
            for i, t in enumerate(times):
                rows[chunk.entity_path].append((None if t is None else t / 1e9, {c: values[c][i] for c in cols}))
        out[store.recording_id] = {e: sorted(r, key=lambda x: -1.0 if x[0] is None else x[0]) for e, r in rows.items()}
    return out


def _time_range(entities):
    times = [t for rows in entities.values() for t, _ in rows if t is not None]
    return min(times), max(times)


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("replay")
    rrd = tmp / "episode.rrd"
    rc = main(["episode", "--seed", "0", "--survey-views", "1", "--max-cuts", "1", "--no-video", "--out",
               str(tmp / "ep"), "--rerun", str(rrd)])
    return rc, rrd, json.loads((tmp / "ep" / "report.json").read_text())


def test_episode_recording_has_its_entities_over_the_episodes_sim_time(episode):
    rc, rrd, report = episode
    assert rc in (0, 3) and not report["problems"]
    assert not rrd.with_name(rrd.name + ".part").exists()
    recordings = _read(rrd)
    assert list(recordings) == ["episode-seed0"]
    entities = recordings["episode-seed0"]
    assert EPISODE_ENTITIES <= set(entities)
    t0, t1 = _time_range(entities)
    assert t0 == 0.0 and t1 == pytest.approx(report["summary"]["sim_s"], abs=1e-6)
    arm = [t for t, _ in entities["/world/arm/links"]]
    assert arm[-1] > report["summary"]["sim_s"] - 0.06 and max(np.diff(arm)) < 0.06 + 1e-9  # every 50 ms (20 Hz)
    # One look per survey view and per close look: the stereo pair, depth and mask at each.
    looks = {e: [t for t, _ in entities[f"/world/arm/{e}"] if t is not None]
             for e in ("camera_left/image", "camera_right/image", "camera_left/depth", "camera_left/segmentation")}
    assert len({tuple(t) for t in looks.values()}) == 1 and len(looks["camera_left/image"]) >= 2
    depth = entities["/world/arm/camera_left/depth"][0][1]
    assert depth["DepthImage:meter"] == [1000.0] and depth["DepthImage:format"][0]["width"] == 720
    # The first ground truth recorded is the bush the seed grows, moved into the world frame.
    skeleton = generate_plant(run_seeds(0).rng("plant"))
    geometry = plant_geometry(skeleton)
    T = plant_pose(geometry.position, geometry.yaw)
    strips = entities["/world/plant/truth"][0][1]["LineStrips3D:strips"]
    living = [b for b in skeleton.branches if b.parent != DETACHED and len(b.points) >= 2]
    assert len(strips) == len(living)
    want = np.asarray(living[0].points) @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(np.asarray(strips[0]), want, atol=1e-5)
    # The plant model of the round: what the survey view reconstructed (one strip per branch of at least 2 points).
    model = entities["/world/plant/model"][0][1]["LineStrips3D:strips"]
    assert len(model) >= 1


@pytest.fixture(scope="module")
def cut_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("replay_cut")
    rrd = tmp / "cut.rrd"
    rc = main(["cut", "--seed", "0", "--cuts", "1", "--no-video", "--out", str(tmp / "cut"), "--rerun", str(rrd)])
    return rc, rrd, json.loads((tmp / "cut" / "report.json").read_text())


def test_cut_recording_has_the_jaw_centre_and_lateral_error_of_the_report(cut_run):
    rc, rrd, report = cut_run
    assert rc == 0
    entities = _read(rrd)["cut-seed0"]
    assert {"/world/arm/links", "/world/plant/truth", "/world/cuts/1/target",
            "/world/cuts/1/jaw_centre", "/report/lateral_error_mm"} <= set(entities)
    assert _time_range(entities) == (0.0, pytest.approx(report["summary"]["sim_s"], abs=1e-6))
    cut = report["cuts"][0]
    (t, jaws), = entities["/world/cuts/1/jaw_centre"]
    assert t == pytest.approx(cut["sim_time_s"], abs=1e-6)
    np.testing.assert_allclose(jaws["Points3D:positions"][0], cut["jaw_centre_m"], atol=1e-6)
    (_, target), = entities["/world/cuts/1/target"]
    np.testing.assert_allclose(target["Points3D:positions"][0], cut["target_m"], atol=1e-6)
    (_, lateral), = [r for r in entities["/report/lateral_error_mm"] if r[0] is not None]
    assert lateral["Scalars:scalars"][0] == pytest.approx(cut["lateral_error_m"] * 1e3, rel=1e-6)
    # The truth after the cut ends the cut branch at the jaws: its strip is shorter, its tip where they closed.
    def strip(row):
        return np.asarray(row["LineStrips3D:strips"][row["LineStrips3D:labels"].index(f"branch {cut['branch_id']}")])

    truth = entities["/world/plant/truth"]
    before, after = strip(truth[0][1]), strip(truth[-1][1])
    assert truth[-1][0] >= cut["sim_time_s"] and len(after) < len(before)
    assert np.linalg.norm(after[-1] - np.asarray(cut["jaw_centre_m"])) <= cut["lateral_error_m"] + 1e-4


@pytest.mark.slow
def test_evaluate_merges_one_recording_per_episode(tmp_path):
    from rosebot.sim.episodes.episode import EpisodeConfig
    from rosebot.sim.episodes.evaluate import evaluate

    config = EpisodeConfig(seed=0, max_cuts=1, survey_views=1, video=False)
    rrd = tmp_path / "all.rrd"
    result = evaluate(config, 2, tmp_path / "runs", progress=False, rerun=rrd)
    assert result["rerun"] == {"file": str(rrd), "seeds": [0, 1], "seeds_without_replay": []}
    recordings = _read(rrd)
    assert sorted(recordings) == ["seed_0", "seed_1"]
    for e in result["episodes"]:
        entities = recordings[f"seed_{e['seed']}"]
        assert (tmp_path / "runs" / f"seed_{e['seed']}" / REPLAY_FILE).is_file()
        assert {"/world/arm/links", "/world/plant/truth", "/world/arm/camera_left/image"} <= set(entities)
        assert _time_range(entities) == (0.0, pytest.approx(e["summary"]["sim_s"], abs=1e-6))


def test_rerun_missing_is_one_line_before_any_output(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)  # what an install without the extra gives: ImportError
    with pytest.raises(SimError, match=r"--rerun needs pip install 'rosebot\[rerun\]'"):
        require_rerun()
    out = tmp_path / "ep"
    rc = main(["episode", "--seed", "0", "--oracle-vision", "--out", str(out), "--rerun", str(tmp_path / "x.rrd")])
    assert rc == 2 and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rosebot episode: error: --rerun needs pip install 'rosebot[rerun]'"]


def test_rerun_needs_an_rrd_file_name(tmp_path, capsys):
    rc = main(["cut", "--seed", "0", "--out", str(tmp_path / "cut"), "--rerun", str(tmp_path / "replay.mp4")])
    assert rc == 2 and "--rerun" in capsys.readouterr().err and not (tmp_path / "cut").exists()
