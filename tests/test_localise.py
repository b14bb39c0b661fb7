"""``rosebot localise``: the close look measured on its own against the ground truth, resumable."""

import json

import numpy as np
import pytest

from rosebot.pruning import Cut
from rosebot.sim.cli import EXIT_BAD_INPUT, main
from rosebot.sim.cli.localise import STAGE_NAMES
from rosebot.sim.episodes.localise import ABLATIONS, LocaliseSettings, _estimate, aggregate_trials
from rosebot.sim.errors import SimError


def test_the_stage_names_of_the_command_line_are_the_trials_own():
    assert STAGE_NAMES == tuple(sorted({*ABLATIONS, "roll"}))


@pytest.mark.parametrize("kwargs, name", [({"offset_m": -0.01}, "offset_m"), ({"offset_m": float("nan")}, "offset_m"),
                                          ({"without": ("wishful",)}, "without"), ({"season": "monsoon"}, "season")])
def test_bad_settings_are_refused_in_one_line(kwargs, name):
    with pytest.raises(SimError, match=name):
        LocaliseSettings(**kwargs)


def test_the_estimate_stays_within_the_offset_and_turns_the_tangent_a_little():
    cut = Cut(3, np.array([0.5, 0.1, 0.6]), np.array([0.0, 0.0, 1.0]), 0.005, "r", "why", "world", 0.1)
    rng = np.random.default_rng(0)
    for _ in range(200):
        est = _estimate(rng, cut, 0.02)
        assert np.linalg.norm(est.point - cut.point) <= 0.02 + 1e-12
        assert np.degrees(np.arccos(est.normal @ cut.normal)) <= 10.0 + 1e-9
        assert 0.8 * 0.005 - 1e-12 <= est.diameter_m <= 1.25 * 0.005 + 1e-12


def test_the_summary_counts_found_and_within_tolerance_over_found():
    def rec(seed, found, within=False, lateral=0.001, season="winter"):
        j = {"found": found}
        if found:
            j.update(lateral_m=lateral, across_jaws_m=lateral / 2, along_approach_m=lateral / 2, along_m=0.003,
                     within_tolerance=within)
        return {"seed": seed, "env": "garden", "season": season, "true_diameter_m": 0.005, "distance_m": 0.27,
                "wall_s": 1.0, "sim_s": 2.0, "look": {"views": [{}, {}]}, "result": j, "stages_off": {}}
    records = [rec(0, True, True), rec(1, True, False, 0.006), rec(2, False), rec(3, True, True, season="summer"),
               {"seed": 4, "skipped": "no plannable cut"}]
    s = aggregate_trials(records, LocaliseSettings(without=ABLATIONS))
    assert s["trials_run"] == 5 and s["trials_looked"] == 4
    assert s["found_rate"] == 0.75 and s["within_tolerance_rate"] == pytest.approx(2 / 3)
    assert s["by_season"]["winter"]["trials"] == 3 and s["by_season"]["summer"]["within_tolerance_rate"] == 1.0
    assert s["skipped"] == [{"seed": 4, "why": "no plannable cut"}]


def test_bad_input_exits_2_before_any_output(tmp_path, capsys):
    out = tmp_path / "x" / "loc.json"
    assert main(["localise", "--trials", "2", "--offset-m", "0.5", "--json", str(out)]) == EXIT_BAD_INPUT
    assert "offset_m" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["localise", "--trials", "1", "--season", "monsoon", "--json", str(out)]) == EXIT_BAD_INPUT
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_two_oracle_trials_localise_within_tolerance_and_resume(tmp_path, capsys):
    out = tmp_path / "loc.json"
    argv = ["localise", "--trials", "2", "--seed", "7", "--oracle-mask", "--json", str(out), "--quiet"]
    assert main(argv) == 0
    s = json.loads(out.read_text())
    assert s["trials_run"] == 2 and s["settings"]["oracle_mask"] is True
    looked = [json.loads(p.read_text()) for p in sorted((tmp_path / "loc_trials").glob("trial_*.json"))]
    assert len(looked) == 2
    for r in looked:
        if "result" not in r:
            continue
        j = r["result"]
        if j["found"]:  # judged against the ground truth: the lateral error is what the tolerance allows or not
            assert j["within_tolerance"] == (j["lateral_m"] <= j["tolerance_m"])
        assert r["sim_s"] >= 0 and r["look"]["views"][0]["role"] == "find"
        assert set(r["stages_off"]) == set(ABLATIONS)
    assert s["found"] >= 1
    mtimes = [p.stat().st_mtime_ns for p in sorted((tmp_path / "loc_trials").glob("trial_*.json"))]
    assert main(argv) == 0  # resumed: nothing to run again
    assert [p.stat().st_mtime_ns for p in sorted((tmp_path / "loc_trials").glob("trial_*.json"))] == mtimes
    assert json.loads(out.read_text())["found_rate"] == s["found_rate"]
    other = ["localise", "--trials", "2", "--seed", "7", "--json", str(out), "--runs", str(tmp_path / "loc_trials")]
    assert main(other) == EXIT_BAD_INPUT  # another setting (no oracle mask) in the same folder
    assert "other settings" in capsys.readouterr().err
