"""The vision rows of `rosebot bench`: the names the lead's bench reads, each runnable."""

from __future__ import annotations

import numpy as np

from rosebot.vision.bench import bench_cases


def test_bench_cases_names_and_one_run_each():
    cases = bench_cases()
    assert [n for n, _ in cases] == ["vision.segment", "vision.disparity", "vision.fuse", "vision.skeleton",
                                     "vision.branches", "vision.reconstruct_3d", "vision.reconstruct",
                                     "vision.reconstruct_parallel"]
    for name, fn in cases:
        assert fn() is not None, name


def test_rendered_row_reconstructs_working_range_views():
    from rosebot.sim.bench import BENCH_MODULES
    from rosebot.sim.vision_bench import VIEW_DISTANCE_M, rendered_views
    from rosebot.sim.vision_bench import bench_cases as rendered_cases
    from rosebot.vision.reconstruction import Reconstruction

    assert ("rosebot.sim.vision_bench", ("vision.reconstruct_rendered",)) in BENCH_MODULES
    (left, right, cam), = rendered_views(n_views=1)
    assert left.shape == right.shape == (480, 720, 3) and cam.shape == (480, 720)
    (name, fn), = rendered_cases()
    assert name == "vision.reconstruct_rendered"
    rec = fn()
    assert isinstance(rec, Reconstruction) and not rec.is_empty
    # The views are from the working range: most reconstructed points lie within it (plus some slack).
    z = rec.points[:, 2]
    assert np.median(z) < VIEW_DISTANCE_M[1] + 0.2
