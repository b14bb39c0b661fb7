"""The vision rows of ``rosebot bench``: their names, and that each runs its stage on the prepared 720x480 input."""

from __future__ import annotations

import numpy as np

from rosebot.vision.bench import bench_cases


def test_bench_cases_names_and_one_run_each():
    cases = bench_cases()
    assert [n for n, _ in cases] == ["vision.segment", "vision.disparity", "vision.fuse", "vision.skeleton",
                                     "vision.branches", "vision.reconstruct_3d", "vision.reconstruct",
                                     "vision.reconstruct_parallel"]
    out = {name: fn() for name, fn in cases}
    shape = (480, 720)
    mask = out["vision.segment"]
    assert mask.shape == shape and mask.dtype == bool and 0 < mask.sum() < mask.size
    disp = out["vision.disparity"]
    assert disp.shape == shape and np.isfinite(disp).mean() > 0.3
    fused, filled, on_branch = out["vision.fuse"]
    assert fused.shape == filled.shape == on_branch.shape == shape and fused.sum() > 0
    assert np.all(np.isnan(on_branch[~fused]))
    skel = out["vision.skeleton"]
    assert 0 < skel.sum() < fused.sum()
    assert len(out["vision.branches"].branches) >= 1
    assert not out["vision.reconstruct_3d"].is_empty
    for name in ("vision.reconstruct", "vision.reconstruct_parallel"):
        res = out[name]
        assert res.mask.shape == shape and set(res.timings_ms) >= {"segment", "disparity"}, name


def test_rendered_row_reconstructs_working_range_views():
    from rosebot.sim.bench.registry import BENCH_GROUPS
    from rosebot.sim.bench.vision_rendered import VIEW_DISTANCE_M, rendered_views
    from rosebot.sim.bench.vision_rendered import bench_cases as rendered_cases
    from rosebot.vision.reconstruction import Reconstruction

    assert any(g.module == "rosebot.sim.bench.vision_rendered" and g.rows == ("vision.reconstruct_rendered",)
               for g in BENCH_GROUPS)
    (left, right, cam), = rendered_views(n_views=1)
    assert left.shape == right.shape == (480, 720, 3) and cam.shape == (480, 720)
    (name, fn), = rendered_cases()
    assert name == "vision.reconstruct_rendered"
    rec = fn()
    assert isinstance(rec, Reconstruction) and not rec.is_empty
    # The views are from the working range: most reconstructed points lie within it (plus some slack).
    z = rec.points[:, 2]
    assert np.median(z) < VIEW_DISTANCE_M[1] + 0.2
