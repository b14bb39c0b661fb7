"""How good the plant model is (rosebot.sim.episodes.model_quality) in rules checks, episodes and evaluations.

The phantom labels are checked against the scene's own geometry (a stake, a neighbouring bush, a leaf, empty
air); the quality blocks against the invariants they must hold (shares in [0, 1], the phantom split summing to
the phantom total, the aggregate of one plant being that plant's).
"""

import json

import numpy as np
import pytest

from rosebot.sim.cli import main
from rosebot.sim.episodes.episode import BUSH_RADIUS_M, BUSH_TOP_M, EpisodeConfig, episode_scene
from rosebot.sim.episodes.model_quality import (
    PHANTOM_LABELS,
    aggregate_quality,
    geom_category,
    phantom_labeller,
    plant_model_quality,
    scene_surfaces,
)
from rosebot.sim.errors import SimError
from rosebot.vision.model_metrics import PlainBranch, PlainPlant

SHARES = ("precision", "recall", "f1")


def _check_block(q: dict) -> None:
    """Assert the invariants of one quality block (or an aggregate)."""
    for k in SHARES:
        assert 0.0 <= q[k] <= 1.0, (k, q[k])
    assert q["parent_correctness"] is None or 0.0 <= q["parent_correctness"] <= 1.0
    for name in ("accuracy", "completeness"):
        assert list(q[name]) == ["5mm", "10mm", "20mm"]
        v = list(q[name].values())
        assert all(0.0 <= x <= 1.0 for x in v) and v == sorted(v), (name, v)  # shares grow with the tolerance
    assert q["diameter_error_m"] is None or 0.0 <= q["diameter_error_m"] < 0.05
    assert list(q["phantom_by_label"])[: len(PHANTOM_LABELS)] == list(PHANTOM_LABELS)
    assert sum(q["phantom_by_label"].values()) == pytest.approx(q["phantom_m"], rel=1e-9, abs=1e-12)
    assert 0.0 <= q["phantom_m"] <= q["model_length_m"] + 1e-9
    # Phantom wood is the model's length not within 1 cm of the truth: what accuracy at 1 cm leaves.
    assert q["phantom_m"] == pytest.approx((1.0 - q["accuracy"]["10mm"]) * q["model_length_m"], abs=1e-6)


@pytest.fixture(scope="module")
def fence_scene():
    """The scene of seed 3 (a rose bed: a stake, a hoop, plant labels, neighbouring bushes), and its surfaces."""
    skeleton, geometry, _, scene = episode_scene(EpisodeConfig(seed=3, video=False))
    surfaces = scene_surfaces(scene.model, scene.data.geom_xpos, scene.data.geom_xmat, geometry.position[:2],
                              BUSH_RADIUS_M, BUSH_TOP_M)
    return skeleton, geometry, scene, surfaces


def test_geom_names_map_to_phantom_labels():
    assert geom_category("plant0/branch12") == "bush" and geom_category("plant0/prickles") == "bush"
    assert geom_category("plant0/branch12.3") == "bush" and geom_category("plant0/wood/12.3") == "bush"
    assert geom_category("plant0/leaves3") == "foliage" and geom_category("plant0/flowers") == "foliage"
    # a compliant bush hangs its extras on the cable segments that carry them
    assert geom_category("plant0/branch12.3/leaves") == "foliage"
    assert geom_category("plant0/branch7.0/flowers") == "foliage"
    assert geom_category("plant0/branch12.3/prickles") == "bush"
    assert geom_category("env/neighbour1/wood") == "neighbour"
    assert geom_category("env/neighbour0/leaves2") == "neighbour"
    assert geom_category("env/stake0") == "distractor" and geom_category("env/stake_wire1") == "distractor"
    assert geom_category("env/vine_eye3_2") == "distractor" and geom_category("env/label_tag0") == "distractor"
    assert geom_category("env/wall") == "background" and geom_category("ground") == "background"
    assert geom_category("env/pot_soil0") == "background" and geom_category("arm/forearm") == "background"


def test_phantom_labels_are_what_the_scene_has_there(fence_scene):
    skeleton, geometry, scene, surfaces = fence_scene
    label = phantom_labeller(surfaces)
    m, d = scene.model, scene.data
    centre = np.asarray(geometry.position[:2], float)
    checked = set()
    for i in range(m.ngeom):
        name = m.geom(i).name
        cat = geom_category(name)
        if cat == "distractor" and int(m.geom_type[i]) == 5:  # a cylinder (a stake, hoop, label): along its axis
            R, p, h = d.geom_xmat[i].reshape(3, 3), d.geom_xpos[i], m.geom_size[i][1]
            if np.linalg.norm(p[:2] - centre) > BUSH_RADIUS_M:
                continue
            axis = p + np.outer(np.linspace(-0.8 * h, 0.8 * h, 9), R[:, 2])
            assert set(label(axis)) == {"distractor"}, name
            checked.add("distractor")
    # Triangles of each labelled part: their centres carry the part's label; 5 cm above the bush, nothing.
    for li, part in enumerate(PHANTOM_LABELS[:3]):
        tris = surfaces.triangles[surfaces.triangle_label == li]
        if len(tris):
            assert set(label(tris[:: max(1, len(tris) // 50)].mean(axis=1))) <= {part, "distractor"}, part
            checked.add(part)
    assert {"distractor", "foliage", "bush", "neighbour"} <= checked  # seed 3 has them all
    air = np.column_stack([np.full(5, centre[0]), np.full(5, centre[1]), np.linspace(1.0, 1.25, 5)])
    assert label(air) == ["background"] * 5


def test_a_model_on_the_truth_plus_a_stake_has_only_the_stake_as_phantom(fence_scene):
    skeleton, geometry, scene, surfaces = fence_scene
    from rosebot.sim.world.plant_skeleton import plant_pose

    T = plant_pose(geometry.position, geometry.yaw)
    world = [PlainBranch(b.id, np.asarray(b.points) @ T[:3, :3].T + T[:3, 3], np.asarray(b.radii),
                         None if b.parent == 0 else b.parent) for b in skeleton.branches]
    m, d = scene.model, scene.data
    stake = next(i for i in range(m.ngeom) if m.geom(i).name == "env/stake0")
    R, p, (_, h, _) = d.geom_xmat[stake].reshape(3, 3), d.geom_xpos[stake], m.geom_size[stake]
    z = p[2] + np.linspace(-h, h, 200) * R[2, 2]
    run = p + np.outer(np.linspace(-h, h, 200), R[:, 2])
    run = run[(z > 0.9) & (z < 1.1)]  # a piece of the stake above this bush (0.70 m tall)
    assert skeleton.height < 0.8 and len(run) > 10
    fake = PlainBranch(9999, run, np.full(len(run), 0.005), None)
    q = plant_model_quality(PlainPlant(tuple(world) + (fake,)), skeleton, T, None, surfaces)
    length = float(np.linalg.norm(run[-1] - run[0]))
    assert q["recall"] == 1.0 and q["correct_model_branches"] == len(world)
    assert q["phantom_m"] == pytest.approx(length, abs=0.003)
    assert q["phantom_by_label"]["distractor"] == pytest.approx(length, abs=0.003)
    _check_block(q)


def test_the_aggregate_sums_counts_and_weighs_shares_by_length():
    a = {"precision": 0.5, "recall": 1.0, "f1": 2 / 3, "truth_branches": 2, "found": 2, "model_branches": 4,
         "correct_model_branches": 2, "accuracy": {"5mm": 0.5, "10mm": 0.5, "20mm": 1.0},
         "completeness": {"5mm": 1.0, "10mm": 1.0, "20mm": 1.0}, "parent_correctness": 0.5, "parent_correct": 1,
         "diameter_error_m": 0.001, "model_length_m": 2.0, "visible_truth_length_m": 1.0, "phantom_m": 1.0,
         "phantom_by_label": {"foliage": 1.0, "bush": 0.0, "neighbour": 0.0, "distractor": 0.0, "background": 0.0}}
    b = {**a, "truth_branches": 8, "found": 2, "model_branches": 1, "correct_model_branches": 1,
         "accuracy": {"5mm": 1.0, "10mm": 1.0, "20mm": 1.0}, "completeness": {"5mm": 0.0, "10mm": 0.25, "20mm": 0.5},
         "parent_correct": 2, "diameter_error_m": 0.003, "model_length_m": 1.0, "visible_truth_length_m": 3.0,
         "phantom_m": 0.0, "phantom_by_label": dict.fromkeys(PHANTOM_LABELS, 0.0)}
    s = aggregate_quality([a, None, b])
    assert s["plants"] == 2 and s["precision"] == pytest.approx(3 / 5) and s["recall"] == pytest.approx(4 / 10)
    assert s["accuracy"]["10mm"] == pytest.approx((0.5 * 2 + 1.0 * 1) / 3)
    assert s["completeness"]["10mm"] == pytest.approx((1.0 * 1 + 0.25 * 3) / 4)
    assert s["parent_correctness"] == pytest.approx(3 / 4) and s["diameter_error_m"] == pytest.approx(0.002)
    assert s["phantom_m"] == 1.0 and s["phantom_by_label"]["foliage"] == 1.0 and s["phantom_m_per_plant"] == 0.5
    assert aggregate_quality([None]) is None


def test_a_vision_rules_check_reports_the_plant_models_quality(tmp_path, capsys):
    out = tmp_path / "check.json"
    rc = main(["rules", "check", "assets/rules/default.toml", "--plants", "1", "--seed", "3", "--survey-views", "1",
               "--min-f1", "0", "--no-pictures", "--json", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    q = report["per_plant"][0]["plant_model"]
    assert q["method"] == "per-view" and q["views"] == 1 and report["plant_model_method"] == "per-view"
    assert q["truth_branches"] > 10 and q["model_branches"] > 0 and q["survey_wall_s"] > 0
    _check_block(q)
    season, garden = report["per_plant"][0]["season"], report["per_plant"][0]["env"]
    agg = aggregate_quality([q])
    assert report["plant_model"] == agg
    assert report["by_season"][season]["plant_model"] == agg and report["by_garden"][garden]["plant_model"] == agg
    assert "plant model (per-view)" in printed and "survey wall time" in printed
    oracle = main(["rules", "check", "assets/rules/default.toml", "--plants", "1", "--oracle", "--no-pictures",
                   "--json", str(tmp_path / "oracle.json")])
    assert oracle == 0 and json.loads((tmp_path / "oracle.json").read_text())["plant_model"] is None


@pytest.mark.slow
def test_a_volumetric_episode_runs_end_to_end_and_reports_its_plant_model(tmp_path):
    out = tmp_path / "ep"
    rc = main(["episode", "--seed", "3", "--max-cuts", "1", "--no-video", "--survey-views", "2", "--plant-model",
               "volumetric", "--out", str(out)])
    assert rc in (0, 3)  # 3: the cut was not made within tolerance (the episode still finished)
    report = json.loads((out / "report.json").read_text())
    assert report["settings"]["plant_model"] == "volumetric" and len(report["cuts"]) == 1
    q = report["plant_model"]
    assert q["method"] == "volumetric" and q["views"] == 2 and q["fusion_wall_s"] > 0
    _check_block(q)
    log = json.loads((out / "episode_log.json").read_text())
    assert log["plant_model"] == "volumetric" and log["survey_wall_s"]["survey"] >= log["survey_wall_s"]["fusion"]
    from rosebot.sim.episodes.evaluate import aggregate, by_garden, by_season

    assert aggregate([report])["plant_model"] == aggregate_quality([q])
    assert by_season([report])[report["season"]]["plant_model"] == aggregate_quality([q])
    assert by_garden([report])[report["env"]]["plant_model"] == aggregate_quality([q])


def test_a_bad_plant_model_is_refused_before_any_output(tmp_path, capsys):
    for argv in (["episode", "--out", str(tmp_path / "ep")],
                 ["evaluate", "--episodes", "1", "--json", str(tmp_path / "e.json")],
                 ["rules", "check", "assets/rules/default.toml", "--json", str(tmp_path / "r.json")]):
        with pytest.raises(SystemExit) as e:
            main([*argv, "--plant-model", "voxels"])
        assert e.value.code == 2 and "--plant-model" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
    with pytest.raises(SimError, match="plant_model"):
        EpisodeConfig(plant_model="voxels")
    from rosebot.pruning import default_rule_set
    from rosebot.sim.episodes.rules_check import check_rules

    with pytest.raises(SimError, match="plant_model"):
        check_rules(default_rule_set(), 1, 0, plant_model="voxels", log=lambda *a: None)
