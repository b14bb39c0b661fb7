"""``rosebot bench`` writes the documented JSON (timings are measured, never asserted)."""

import json

from rosebot.sim.bench import BENCH_MODULES, main_rows, time_case
from rosebot.sim.cli import main


def test_bench_json_schema(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "physics", "--runs", "3", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result) == {"stages", "machine"}
    (row,) = result["stages"]
    assert row["name"] == "physics.step"
    assert set(row) == {"name", "median_ms", "min_ms", "max_ms", "runs"}
    assert row["min_ms"] <= row["median_ms"] <= row["max_ms"] and row["runs"] == 3
    assert result["machine"]["cpu_count"] >= 1


def test_every_issue_row_is_registered():
    names = main_rows()
    for row in ("render.stereo_pair", "physics.step", "kinematics.fk_jacobian"):
        assert row in names
    assert [m for m, _ in BENCH_MODULES][0] == "rosebot.sim.bench"


def test_time_case_batches_fast_calls():
    calls = []
    stats = time_case(lambda: calls.append(1), runs=2)
    assert stats["runs"] == 2 and len(calls) > 3
