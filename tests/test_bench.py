"""``rosebot bench`` writes the documented JSON (timings are measured, never asserted) and refuses bad options."""

import json

import pytest

from rosebot.sim.bench.registry import BENCH_GROUPS, BenchGroup, row_names, run_bench, time_case
from rosebot.sim.cli import main
from rosebot.sim.errors import SimError


def test_bench_json_schema(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "physics", "--runs", "3", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result) == {"stages", "machine"}
    (row,) = result["stages"]
    assert row["name"] == "physics.step"
    assert set(row) == {"name", "median_ms", "min_ms", "max_ms", "runs", "run_ms"}
    assert row["min_ms"] <= row["median_ms"] <= row["max_ms"] and row["runs"] == 3 == len(row["run_ms"])
    assert min(row["run_ms"]) == row["min_ms"] and max(row["run_ms"]) == row["max_ms"]
    assert result["machine"]["cpu_count"] >= 1


@pytest.mark.parametrize("group", [g for g in BENCH_GROUPS if g.module != "rosebot.sim.bench.vision_rendered"],
                         ids=lambda g: g.function + ":" + g.rows[0])
def test_each_group_returns_exactly_the_rows_it_registers(group):
    names = [name for name, fn in group.cases()]
    assert names == list(group.rows)


def test_row_names_are_unique_and_cover_the_documented_stages():
    names = row_names()
    assert len(set(names)) == len(names)
    for row in ("render.stereo_pair", "physics.step", "kinematics.fk_jacobian", "dataset.sample", "control.cut",
                "vision.reconstruct_rendered"):
        assert row in names


def test_a_group_returning_other_rows_than_registered_is_refused():
    bad = (BenchGroup("rosebot.sim.bench.scene_rows", "scene_cases", ("render.stereo_pair", "physics.nope")),)
    with pytest.raises(SimError, match="registry lists"):
        run_bench(runs=1, only="physics", groups=bad)


def test_bad_options_exit_2_before_any_work(capsys):
    assert main(["bench", "--only", "nosuchstage"]) == 2
    assert "matches no bench row" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["bench", "--runs", "0"])
    assert e.value.code == 2
    with pytest.raises(SimError, match="runs"):
        time_case(lambda: None, runs=0)


def test_time_case_batches_fast_calls():
    calls = []
    stats = time_case(lambda: calls.append(1), runs=2)
    assert stats["runs"] == 2 and len(calls) > 3
