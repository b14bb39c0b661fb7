"""What an episode says it did: branches cut twice count once, shortfalls make a run not ok (exit 3), the
terminal table names collisions and prints no Python ``None``, and the log states its frames truthfully."""

import json

import numpy as np
import pytest

from rosebot.pruning import Cut
from rosebot.sim.cli import EXIT_INCOMPLETE, main
from rosebot.sim.episodes.episode import EPISODE_LOG_FORMAT, summary_table
from rosebot.sim.episodes.report import SUMMARY_KEYS, CutOutcome, EpisodeReport, EpisodeSummary


def _cut(branch: int, z: float = 0.4) -> Cut:
    return Cut(branch, np.array([0.5, 0.0, z]), np.array([0.0, 0.0, 1.0]), 0.006, "height_limit", "too tall", "world")


def _made(branch: int, repeat_of=None, collisions=()) -> CutOutcome:
    return CutOutcome(_cut(branch), True, lateral_error_m=0.001, along_error_m=0.0, within_tolerance=True,
                      severed_branch_id=branch, jaw_centre_m=np.array([0.5, 0.001, 0.4]), collisions=collisions,
                      repeat_of=repeat_of)


def _report(cuts, shortfalls=(), problems=()) -> EpisodeReport:
    summary = EpisodeSummary.of(cuts, 0, 1.0, 10.0, 1.0, 1.0)
    return EpisodeReport("episode", 0, "garden", summary, tuple(cuts), problems=problems, shortfalls=shortfalls)


def test_a_branch_cut_twice_counts_once_and_the_report_says_so():
    cuts = [_made(29), _made(7), _made(29, repeat_of=1)]
    s = EpisodeSummary.of(cuts, 0, 1.0, 10.0)
    assert s.cuts_attempted == 3 and s.cuts_within_tolerance == 2 and s.branches_cut_again == 1
    table = summary_table(_report(cuts))
    assert "branch cut again: cut 1 had severed it" in table and "2 branches within tolerance" in table
    assert "1 cut a branch again, counted once" in table


def test_shortfalls_make_the_report_not_ok_and_round_trip():
    lost = CutOutcome(_cut(3), False, aimed_branch_id=None, failure_kind="lost_from_view", failure="not seen")
    missed = CutOutcome(_cut(4), True, lateral_error_m=0.009, within_tolerance=False, severed_branch_id=4)
    assert _made(5).shortfall() is None
    assert "not attempted (lost_from_view" in lost.shortfall() and "branch -" in lost.shortfall()
    assert "outside tolerance (lateral 9.0 mm)" in missed.shortfall()
    report = _report([_made(5), lost, missed], shortfalls=("cut 2: x", "cut 3: y"))
    assert not report.ok and report.problems == ()
    d = report.to_dict()
    assert d["ok"] is False and d["shortfalls"] == ["cut 2: x", "cut 3: y"]
    assert EpisodeReport.from_dict(d).to_dict() == d
    assert _report([_made(5)]).ok


def test_older_reports_still_load():
    d = _report([_made(5)]).to_dict()
    for k in ("contacts", "branches_cut_again"):
        d["summary"].pop(k)
    d.pop("shortfalls")
    for c in d["cuts"]:
        c.pop("repeat_of")
    r = EpisodeReport.from_dict(d)
    assert r.summary.contacts == 0 and r.shortfalls == () and r.cuts[0].repeat_of is None


def test_the_table_names_the_worst_contact_and_prints_no_none():
    hits = ("arm/forearm hits branch 41",) * 9 + ("arm/upper_arm hits branch 9",) * 4
    lost = CutOutcome(_cut(3), False, aimed_branch_id=None, failure_kind="ik", failure="no cut pose")
    table = summary_table(_report([_made(5, collisions=hits[:2]), _made(6, collisions=hits), lost]))
    assert "None" not in table
    assert "2 cuts touched the plant or scenery, 15 contacts; worst: cut 2, 13 contacts" in table
    assert "arm/forearm hits branch 41 x9, arm/upper_arm hits branch 9 x4" in table
    clean = summary_table(_report([_made(5)]))
    assert "collisions: none" in clean and "did less than asked" not in clean


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("oracle_log")
    rc = main(["episode", "--seed", "1", "--oracle-vision", "--max-cuts", "2", "--no-video", "--out", str(out)])
    return rc, json.loads((out / "report.json").read_text()), json.loads((out / "episode_log.json").read_text())


def test_the_log_is_in_the_world_frame_it_states(oracle_run):
    rc, report, log = oracle_run
    assert log["format"] == EPISODE_LOG_FORMAT and log["frame"].startswith("world")
    made = [c for c in report["cuts"] if c["severed_branch_id"] is not None]
    assert made and len(log["severed"]) == len(made)
    for entry, c in zip(log["severed"], made, strict=True):  # where the jaws closed is where the branch was severed
        assert entry["branch_id"] == c["severed_branch_id"]
        assert np.linalg.norm(np.subtract(entry["point_world_m"], c["jaw_centre_m"])) < 1e-4
    for r in log["rounds"]:
        assert len(r["chosen"]) == r["cuts"] and sum(r["per_rule"].values()) >= r["cuts"]
    assert tuple(report["summary"]) == SUMMARY_KEYS
    # The exit code follows the report: 0 only when every tried cut was made within tolerance.
    assert rc == (0 if report["ok"] else EXIT_INCOMPLETE)
    assert report["ok"] == (not report["shortfalls"] and not report["problems"])
    assert report["ok"] == all(c["within_tolerance"] for c in report["cuts"])
