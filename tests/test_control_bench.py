"""The control bench rows exist under the names ``rosebot bench`` expects and each runs."""

from rosebot.control.bench import bench_cases
from rosebot.control.ik import IKSolution
from rosebot.control.planner import CutPlan


def test_bench_rows_run():
    cases = dict(bench_cases())
    assert list(cases) == ["control.ik", "control.trajectory", "control.cut"]
    assert isinstance(cases["control.ik"](), IKSolution)
    move, line = cases["control.trajectory"]()
    assert move.duration > 0 and line.duration > 0
    assert isinstance(cases["control.cut"](), CutPlan)
