"""Every skeletonisation method on shapes whose skeleton is obvious."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.vision.errors import VisionError
from rosebot.vision.skeleton import SKELETON_METHODS, skeletonize_mask


def _bar():
    m = np.zeros((15, 40), bool)
    m[5:10, 3:37] = True  # 5 px thick: centre row 7
    return m


@pytest.mark.parametrize("method", SKELETON_METHODS)
def test_bar_skeleton_is_its_centre_line(method):
    m = _bar()
    disp = np.where(m, 20.0, np.nan).astype(np.float32)
    sk = skeletonize_mask(m, method, disparity=disp)
    rows = np.nonzero(sk)[0]
    assert sk.dtype == bool and sk.shape == m.shape
    assert (sk & ~m).sum() == 0
    assert np.abs(rows - 7).max() <= 2 and np.mean(rows == 7) > 0.75  # medial axis forks at the bar ends
    assert sk[7, 10:30].all()  # one connected centre line along the bar


def test_voxel_skeleton_separates_depth_layers():
    m = np.zeros((30, 30), bool)
    m[5:25, 12:19] = True
    disp = np.where(m, 20.0, np.nan).astype(np.float32)
    disp[5:25, 15:19] = 40.0  # two surfaces side by side at very different depths
    sk = skeletonize_mask(m, "voxel_3d", disparity=disp)
    cols = set(np.nonzero(sk[10:20])[1])
    assert any(c <= 14 for c in cols) and any(c >= 15 for c in cols)  # one skeleton per layer


def test_voxel_needs_disparity_and_methods_are_checked():
    with pytest.raises(VisionError, match="disparity"):
        skeletonize_mask(_bar(), "voxel_3d")
    with pytest.raises(VisionError, match="zhang_suen"):
        skeletonize_mask(_bar(), "rustico")
    assert not skeletonize_mask(np.zeros((5, 5), bool)).any()


def test_medial_axis_is_repeatable_and_seeded():
    # An even-width blob with many distance-transform ties: scikit-image breaks them in random order.
    rng = np.random.default_rng(3)
    m = np.zeros((60, 80), bool)
    for _ in range(12):
        v, u = rng.integers(5, 55), rng.integers(5, 75)
        m[v - 3 : v + 3, u - 8 : u + 8] = True
    runs = [skeletonize_mask(m, "medial_axis") for _ in range(5)]
    assert all(np.array_equal(runs[0], r) for r in runs)
    seeds = [skeletonize_mask(m, "medial_axis", rng=s) for s in range(8)]
    assert np.array_equal(seeds[0], runs[0])
    assert any(not np.array_equal(seeds[0], s) for s in seeds[1:])  # the seed does choose among the ties
