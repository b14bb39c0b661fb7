"""The closed-loop pruning episode: its report contract, the oracle's exact cuts, vision's loop, evaluate.

Short runs (one or two cuts) on seeded bushes; every judgement is against the simulator's ground truth.
"""

import json

import imageio.v3 as iio
import numpy as np
import pytest

from rosebot.sim.cli import main
from rosebot.sim.episodes.episode import EpisodeConfig, run_episode
from rosebot.sim.episodes.evaluate import aggregate, evaluate
from rosebot.sim.episodes.plant_models import MATCH_ALONG_M, rule_agreement
from rosebot.sim.episodes.report import SUMMARY_KEYS, EpisodeReport
from rosebot.sim.episodes.standoff import MAX_BEARING_RAD, alternative_standoffs, seeded_standoff
from rosebot.sim.errors import SimError
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_generator import generate_plant

CUT_KEYS = ("rule", "reason", "branch_id", "target_m", "lateral_error_m", "along_error_m", "within_tolerance",
            "severed_branch_id")


@pytest.fixture(scope="module")
def oracle(tmp_path_factory):
    out = tmp_path_factory.mktemp("oracle")
    rc = main(["episode", "--seed", "1", "--oracle-vision", "--max-cuts", "2", "--out", str(out)])
    return rc, out, json.loads((out / "report.json").read_text())


def test_oracle_episode_writes_the_contract(oracle):
    rc, out, report = oracle
    assert rc == 0 and report["ok"] and report["kind"] == "oracle_episode"
    assert tuple(report["summary"]) == SUMMARY_KEYS
    for c in report["cuts"]:
        assert tuple(c)[:8] == CUT_KEYS
    assert EpisodeReport.from_dict(report).to_dict() == report
    frames = iio.imread(out / "episode.mp4")
    # outside and wrist views side by side under the banner, above the outcome strip
    from rosebot.sim.episodes.video import explained_frame_size

    config = EpisodeConfig()
    assert frames.ndim == 4 and frames.shape[1:3][::-1] == explained_frame_size(config.video_width, config.video_height)
    assert (out / "plant.png").stat().st_size > 10_000
    log = json.loads((out / "episode_log.json").read_text())
    assert log["rule_agreement"]["precision"] == 1.0 and log["rule_agreement"]["recall"] == 1.0


def test_the_oracle_cuts_every_attempted_cut_within_tolerance(oracle):
    _, _, report = oracle
    attempted = [c for c in report["cuts"] if c["attempted"]]
    assert attempted, "no cut was attempted"
    for c in attempted:
        assert c["within_tolerance"] and c["severed_branch_id"] == c["branch_id"], c
        assert c["lateral_error_m"] < 0.001
    s = report["summary"]
    assert s["cuts_within_tolerance"] == s["cuts_attempted"] and s["physics_instabilities"] == 0
    assert s["rule_precision"] == 1.0 and s["rule_recall"] == 1.0


def test_same_seed_same_report():
    a = run_episode(EpisodeConfig(seed=5, oracle_vision=True, max_cuts=1, video=False), None, log=lambda *x: None)
    b = run_episode(EpisodeConfig(seed=5, oracle_vision=True, max_cuts=1, video=False), None, log=lambda *x: None)
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        d["summary"].pop("wall_s")
    assert da == db


def test_vision_episode_looks_fuses_and_is_judged_against_the_truth(tmp_path):
    report = run_episode(EpisodeConfig(seed=2, max_cuts=1, survey_views=2, video=False), tmp_path,
                         log=lambda *x: None)
    log = json.loads((tmp_path / "episode_log.json").read_text())
    surveys = [v for v in log["views"] if v["purpose"].startswith("survey")]
    assert len(surveys) == 2 and all(v["fk_vs_render_m"] < 1e-5 for v in surveys)  # FK pose = rendered pose
    # The survey's share of the true centreline in view: at least each view's own share, at most all of it.
    assert max(v["truth_in_view"] for v in surveys) <= log["survey_coverage"] <= 1.0
    assert log["survey_coverage"] > 0.5
    assert report.kind == "episode" and report.summary.cuts_planned == len(report.cuts) <= 1
    assert 0.0 <= report.summary.rule_precision <= 1.0 and 0.0 <= report.summary.rule_recall <= 1.0
    for c in report.cuts:
        if c.attempted and c.within_tolerance:
            assert c.severed_branch_id == c.aimed_branch_id


def test_standoffs_are_seeded_and_stay_on_the_clear_side():
    a = seeded_standoff(run_seeds(3).rng("standoff"), (0.55, 0.0))
    b = seeded_standoff(run_seeds(3).rng("standoff"), (0.55, 0.0))
    assert a == b and abs(a.bearing_rad) <= MAX_BEARING_RAD and a.x < 0.55
    alts = alternative_standoffs(a, (0.55, 0.0), target_xy=(0.6, 0.2))
    assert alts and all(abs(s.bearing_rad) <= MAX_BEARING_RAD + 1e-12 and s.x < 0.55 for s in alts)
    assert a not in alts


def test_rule_agreement_matches_cuts_on_the_same_branch_within_3_cm():
    from rosebot.pruning import Cut
    from rosebot.sim.world.plant_skeleton import plant_pose

    sk = generate_plant(np.random.default_rng(4))
    T = plant_pose((0.55, 0.0, 0.0), 0.0)
    b = max(sk.branches, key=lambda x: x.length)
    def cut_at(s):
        p, r = b.point_at(s)
        return Cut(b.id, p + [0.55, 0, 0], b.tangent_at(s), 2 * r, "x", "y", "world", s)
    truth = [cut_at(0.10)]
    assert rule_agreement([cut_at(0.10 + 0.8 * MATCH_ALONG_M)], truth, sk, T)["f1"] == 1.0
    far = rule_agreement([cut_at(0.10 + 1.5 * MATCH_ALONG_M)], truth, sk, T)
    assert far["precision"] == 0.0 and far["recall"] == 0.0
    twice = rule_agreement([cut_at(0.10), cut_at(0.11)], truth, sk, T)  # one match each way at most
    assert twice["precision"] == 0.5 and twice["recall"] == 1.0
    assert rule_agreement([], [], sk, T)["f1"] == 1.0


def test_bad_episode_input_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[[rule]]\nname = "no_such_rule"\n')
    assert main(["episode", "--rules", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "no_such_rule" in err and "bad.toml:3" in err and not (tmp_path / "o").exists()
    with pytest.raises(SimError, match="survey_views"):
        EpisodeConfig(survey_views=9)
    with pytest.raises(SimError, match="rules"):
        EpisodeConfig(rules=str(tmp_path / "missing.toml"))


def test_evaluate_runs_in_parallel_resumes_and_refuses_another_evaluation(tmp_path):
    config = EpisodeConfig(seed=5, oracle_vision=True, max_cuts=1, video=False)
    runs = tmp_path / "runs"
    first = evaluate(config, 2, runs, workers=2, progress=False)
    assert [e["seed"] for e in first["episodes"]] == [5, 6]
    assert set(SUMMARY_KEYS) <= set(first["summary"]) and first["summary"]["episodes"] == 2
    mtimes = {p: p.stat().st_mtime_ns for p in runs.glob("seed_*/report.json")}
    again = evaluate(config, 3, runs, workers=1, progress=False)  # 2 kept, 1 more run
    assert [e["seed"] for e in again["episodes"]] == [5, 6, 7]
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())
    with pytest.raises(SimError, match="other settings"):
        evaluate(EpisodeConfig(seed=5, oracle_vision=True, max_cuts=2, video=False), 1, runs, progress=False)
    reports = [json.loads(p.read_text()) for p in sorted(runs.glob("seed_*/report.json"))]
    agg = aggregate(reports)
    assert agg["cuts_attempted"] == sum(r["summary"]["cuts_attempted"] for r in reports)


def test_evaluate_command_writes_json_and_plot(tmp_path):
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--episodes", "1", "--seed", "5", "--oracle-vision", "--max-cuts", "1", "--json",
                 str(out), "--quiet"]) == 0
    result = json.loads(out.read_text())
    assert len(result["episodes"]) == 1 and out.with_suffix(".png").stat().st_size > 5_000


def test_the_planner_ignores_seen_fragments_shorter_than_the_minimum():
    from types import SimpleNamespace

    from rosebot.sim.episodes.plant_models import model_obstacles

    def branch(i, length):
        pts = np.column_stack([np.zeros(5), np.zeros(5), np.linspace(0.0, length, 5)])
        return SimpleNamespace(id=i, points=pts, radii=np.full(5, 0.004))

    plant = SimpleNamespace(branches=(branch(1, 0.02), branch(2, 0.20)))
    every = model_obstacles(plant, np.eye(4), np.eye(4))
    long_only = model_obstacles(plant, np.eye(4), np.eye(4), min_length_m=0.05)
    assert {c.name for c in every} == {"model/branch1", "model/branch2"}
    assert long_only and {c.name for c in long_only} == {"model/branch2"}


def test_the_base_never_moves_where_the_folded_arm_would_touch_the_plant(monkeypatch):
    from rosebot.control.collision import Capsule, CollisionWorld
    from rosebot.control.ik import Unreachable
    from rosebot.sim.episodes.episode import Episode
    from rosebot.sim.world.scene import HOME_Q

    ep = Episode(EpisodeConfig(seed=0, oracle_vision=True, video=False), None, log=lambda *a: None)
    st = ep.state
    elbow = CollisionWorld(st.robot, []).link_placements(HOME_Q)["upper_arm_geom"][:3, 3]
    in_the_way = [Capsule("model/branch_in_the_way", elbow - [0, 0, 0.05], elbow + [0, 0, 0.05], 0.01)]
    judged = []

    def world_at(T_world_base, push_for=None):  # from every other stand-off a branch would pass through the arm
        judged.append(T_world_base)
        return CollisionWorld(st.robot, in_the_way)

    monkeypatch.setattr(st, "plan", lambda cut: Unreachable("blocked here", stage="plan"))
    monkeypatch.setattr(st, "world_at", world_at)
    monkeypatch.setattr(st, "reachable", lambda *a: True)
    cut = ep.choose()[0]
    plan, _ = st.plan_with_base_moves(cut)
    assert isinstance(plan, Unreachable) and judged
    assert st.base_moves == []


def test_centreline_in_view_is_the_frustum_of_the_camera():
    from types import SimpleNamespace

    from rosebot.sim.episodes.episode import centreline_in_view
    from rosebot.vision.camera import CameraModel

    cam = CameraModel(width=720, height=480, fx=600.0, fy=600.0, cx=359.5, cy=239.5, baseline=0.03)
    branch = SimpleNamespace(points=np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [0.0, 0.0, -0.5], [0.0, 0.05, 1.0]]))
    T_cam = np.eye(4)  # camera at the origin looking along world +z
    got = centreline_in_view(SimpleNamespace(branches=[branch]), np.eye(4), T_cam, cam)
    # ahead on the axis: in; 0.5 m aside at 0.5 m (45 deg, beyond the 31 deg half-width): out; behind: out
    assert got.tolist() == [True, False, False, True]
