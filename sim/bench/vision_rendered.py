"""Bench row of the vision pipeline on views the simulator renders, for ``rosebot bench``.

:mod:`rosebot.vision.bench` times each stage on a synthetic, numpy-drawn pair (vision does not know
MuJoCo). The row here, ``vision.reconstruct_rendered``, runs all of Algorithm 2 with the shipped FCSN on
what the robot's wrist camera actually sees: 720x480 dataset views (domain randomisation and the cutter's
jaws included) of one generated rose bush, from the working range. The views are rendered once, before
timing; each call reconstructs the next one, so the median is over different scenes.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import cycle

__all__ = ["VIEW_DISTANCE_M", "bench_cases", "rendered_views"]

#: Camera-to-plant distances (m) of the rendered views: the robot's working range (vision.metrics.WORKING_RANGE_M
#: holds 0.2-0.5 m; the view poses stand 0.12-0.25 m behind the 0.15 m tool tip).
VIEW_DISTANCE_M = (0.25, 0.45)


def rendered_views(n_views: int = 8, seed: int = 0, plant: int = 0) -> list[tuple]:
    """Return ``n_views`` (left, right, CameraModel) 720x480 pairs of dataset plant ``plant`` of ``seed``."""
    from rosebot.sim.datasets import DatasetConfig, dataset_rig, render_sample

    cfg = DatasetConfig(plants=plant + 1, views=n_views, seed=seed, distance_range=VIEW_DISTANCE_M)
    rig = dataset_rig(cfg, plant)
    try:
        views = []
        for v in range(n_views):
            arrays, _ = render_sample(rig, cfg, plant, v)
            views.append((arrays["left"], arrays["right"], arrays["camera"][0]))
    finally:
        rig.close()
    return views


def bench_cases() -> list[tuple[str, Callable[[], object]]]:
    """Return the row ``vision.reconstruct_rendered``: Algorithm 2 on the next of 8 rendered 720x480 views."""
    from rosebot.vision.pipeline import run_pipeline
    from rosebot.vision.segmentation import default_segmenter

    seg = default_segmenter()
    views = cycle(rendered_views())

    def reconstruct() -> object:
        left, right, cam = next(views)
        return run_pipeline(left, right, cam, model=seg).reconstruction

    return [("vision.reconstruct_rendered", reconstruct)]
