"""``--season`` on ``rosebot episode``, ``evaluate``, ``rules check`` and ``dataset make``; summaries by season."""

import json

import pytest

from rosebot.assets import asset_path
from rosebot.sim.cli import main
from rosebot.sim.episodes.episode import EpisodeConfig, episode_scene
from rosebot.sim.errors import SimError
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_generator import SEASONS, generate_plant

RULES = str(asset_path("rules", "default.toml"))


@pytest.mark.parametrize("season", ["monsoon", "1.5", "nan", "-0.1"])
def test_a_bad_season_is_refused_in_one_line_before_anything_is_made(tmp_path, capsys, season) -> None:
    commands = {
        "episode": ["episode", "--oracle-vision", "--max-cuts", "1", "--no-video", "--out", str(tmp_path / "ep")],
        "evaluate": ["evaluate", "--episodes", "1", "--oracle-vision", "--json", str(tmp_path / "ev" / "e.json")],
        "rules check": ["rules", "check", RULES, "--plants", "1", "--oracle", "--json", str(tmp_path / "rc" / "r.json"),
                        "--pictures", str(tmp_path / "pics")],
        "dataset make": ["dataset", "make", "--plants", "1", "--views", "1", "--out", str(tmp_path / "ds")],
    }
    for name, argv in commands.items():
        assert main([*argv, "--season", season]) == 2, name
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "season" in err and "Traceback" not in err, (name, err)
        assert err.startswith(f"rosebot {name}: error: "), err
        assert not any(tmp_path.iterdir()), (name, sorted(tmp_path.rglob("*")))  # no file, no folder


def test_episode_config_takes_a_season_and_grows_the_bush_in_it() -> None:
    with pytest.raises(SimError, match="season"):
        EpisodeConfig(season="monsoon")
    assert EpisodeConfig(season=0.3).to_dict()["season"] == 0.3 and EpisodeConfig().to_dict()["season"] is None
    drawn = generate_plant(run_seeds(1).rng("plant"))
    assert drawn.params["season"] != "winter" and drawn.leaves  # seed 1 draws a leafy season of its own
    skeleton = episode_scene(EpisodeConfig(seed=1, season="winter"))[0]
    assert skeleton.params["season"] == "winter" and skeleton.params["foliage"] == 0.0 and not skeleton.leaves


def test_episode_reports_the_season_it_was_given(tmp_path, capsys) -> None:
    out = tmp_path / "ep"
    assert main(["episode", "--seed", "1", "--season", "winter", "--oracle-vision", "--max-cuts", "1", "--no-video",
                 "--out", str(out)]) == 0
    assert "season: winter (asked)" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["season"] == "winter" and report["settings"]["season"] == "winter"


def test_evaluate_summary_by_season_and_resume_key(tmp_path, capsys) -> None:
    out, runs = tmp_path / "e.json", tmp_path / "runs"
    argv = ["evaluate", "--episodes", "1", "--seed", "1", "--oracle-vision", "--max-cuts", "1", "--quiet",
            "--json", str(out), "--runs", str(runs)]
    assert main([*argv, "--season", "spring"]) == 0
    printed = capsys.readouterr().out
    result = json.loads(out.read_text())
    summary = result["summary"]
    assert list(summary["by_season"]) == ["spring"] and result["episodes"][0]["season"] == "spring"
    assert summary["by_season"]["spring"] == {k: v for k, v in summary.items() if k not in ("by_season", "wall_s")}
    assert any(line.split()[:2] == ["spring", "1"] for line in printed.splitlines())  # the table's row
    report = runs / "seed_1" / "report.json"
    assert json.loads(report.read_text())["season"] == "spring"
    before = report.stat().st_mtime_ns
    assert main([*argv, "--season", "winter"]) == 2  # another season: the old seeds' reports are not reused
    assert "season: 'spring' -> 'winter'" in capsys.readouterr().err
    assert main([*argv, "--season", "spring"]) == 0  # the same season resumes: nothing run again
    assert report.stat().st_mtime_ns == before


def test_rules_check_by_season_drawn_given_and_a_fraction(tmp_path, capsys) -> None:
    base = ["rules", "check", RULES, "--oracle", "--no-pictures"]
    assert main([*base, "--plants", "2", "--seed", "3", "--json", str(tmp_path / "drawn.json")]) == 0
    drawn = json.loads((tmp_path / "drawn.json").read_text())
    truth = [generate_plant(run_seeds(s).rng("plant")).params["season"] for s in (3, 4)]
    assert [r["season"] for r in drawn["per_plant"]] == truth and drawn["season"] is None
    assert list(drawn["by_season"]) == sorted(set(truth), key=list(SEASONS).index)
    for name, group in drawn["by_season"].items():
        rows = [r for r in drawn["per_plant"] if r["season"] == name]
        assert group["plants"] == len(rows) and group["overall"]["chosen"] == sum(r["overall"]["chosen"] for r in rows)
    assert sum(g["overall"]["matched"] for g in drawn["by_season"].values()) == drawn["overall"]["matched"]
    for season, label in (("winter", "winter"), ("0.3", "0.3")):
        path = tmp_path / f"{label}.json"
        assert main([*base, "--plants", "1", "--seed", "3", "--season", season, "--json", str(path)]) == 0
        got = json.loads(path.read_text())
        assert [r["season"] for r in got["per_plant"]] == [label if label == "winter" else 0.3]
        assert list(got["by_season"]) == [label] and got["by_season"][label]["overall"] == got["overall"]
    assert f"{label} (1 plant)" in capsys.readouterr().out  # the table's row


def test_dataset_make_in_winter_is_leafless_and_recorded(tmp_path, capsys) -> None:
    out = tmp_path / "ds"
    assert main(["dataset", "make", "--out", str(out), "--plants", "1", "--views", "1", "--width", "64", "--height",
                 "48", "--envs", "garden", "--season", "winter", "--quiet"]) == 0
    assert "by season: winter 1 plant" in capsys.readouterr().out
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["params"]["season"] == "winter" and manifest["plants"][0]["season"] == "winter"
    plant = json.loads((out / "plants" / "plant_0000.json").read_text())
    assert plant["params"]["season"] == "winter" and plant["params"]["foliage"] == 0.0 and not plant["leaves"]
    stats = json.loads((out / "stats.json").read_text())
    assert stats["per_season"]["winter"]["plants"] == 1 and stats["per_season"]["winter"]["samples"] == 1
    assert main(["dataset", "check", str(out), "--quiet"]) == 0
    # another season in the same folder is another dataset: refused, nothing changed
    assert main(["dataset", "make", "--out", str(out), "--plants", "1", "--views", "1", "--width", "64", "--height",
                 "48", "--envs", "garden", "--season", "summer", "--quiet"]) == 2
    assert json.loads((out / "manifest.json").read_text()) == manifest
