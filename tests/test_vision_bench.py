"""The vision rows of `rosebot bench`: the names the lead's bench reads, each runnable."""

from __future__ import annotations

from rosebot.vision.bench import bench_cases


def test_bench_cases_names_and_one_run_each():
    cases = bench_cases()
    assert [n for n, _ in cases] == ["vision.segment", "vision.disparity", "vision.fuse", "vision.skeleton",
                                     "vision.branches", "vision.reconstruct_3d", "vision.reconstruct",
                                     "vision.reconstruct_parallel"]
    for name, fn in cases:
        assert fn() is not None, name
