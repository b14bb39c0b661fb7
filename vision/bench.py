"""Benchmark rows of the vision pipeline for ``rosebot bench``: ``bench_cases() -> [(name, callable)]``.

Inputs are prepared once, before timing: a 720x480 synthetic stereo pair of a plant at 0.5 m (see
:mod:`rosebot.vision.synthetic`) and, from its ground-truth mask, the input of each later stage, so each
callable runs one stage once; ``vision.reconstruct`` runs all of Algorithm 2 with the shipped FCSN, one
stage after the other; ``vision.reconstruct_parallel`` the same with block matching beside the network.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["bench_cases"]


def bench_cases() -> list[tuple[str, Callable[[], object]]]:
    """Return the vision rows: (name, callable running that stage once on a prepared 720x480 input)."""
    from rosebot.vision.branches import find_branches
    from rosebot.vision.disparity import compute_disparity
    from rosebot.vision.pipeline import fuse_stage, run_pipeline
    from rosebot.vision.reconstruction import reconstruct_3d
    from rosebot.vision.segmentation import default_segmenter
    from rosebot.vision.skeleton import skeletonize_mask
    from rosebot.vision.synthetic import make_scene

    s = make_scene(seed=3, width=720, height=480, distance=0.5, n_branches=10)
    seg = default_segmenter()
    seg.predict(s.left)  # loads and warms the model
    res = run_pipeline(s.left, s.right, s.camera, mask=s.mask)  # every stage's input, whatever the model finds
    left, right, cam = s.left, s.right, s.camera
    n_disp = cam.num_disparities()
    mask, disp, fused, dbranch, skel, graph = (res.mask, res.disparity, res.mask_fused, res.disparity_branch,
                                               res.skeleton, res.graph)

    return [
        ("vision.segment", lambda: seg.predict(left)),
        ("vision.disparity", lambda: compute_disparity(left, right, num_disparities=n_disp)),
        ("vision.fuse", lambda: fuse_stage(left, right, mask, disp, num_disparities=n_disp)),
        ("vision.skeleton", lambda: skeletonize_mask(fused)),
        ("vision.branches", lambda: find_branches(skel)),
        ("vision.reconstruct_3d", lambda: reconstruct_3d(left, fused, dbranch, graph, cam)),
        ("vision.reconstruct", lambda: run_pipeline(left, right, cam, model=seg)),
        # The same with block matching in a thread beside the network (what the overlap gains, if anything).
        ("vision.reconstruct_parallel", lambda: run_pipeline(left, right, cam, model=seg, parallel=True)),
    ]
