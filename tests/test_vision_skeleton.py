"""Every skeletonisation method on shapes whose skeleton is obvious."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.vision.errors import RosebotError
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
    with pytest.raises(RosebotError, match="disparity"):
        skeletonize_mask(_bar(), "voxel_3d")
    with pytest.raises(RosebotError, match="zhang_suen"):
        skeletonize_mask(_bar(), "rustico")
    assert not skeletonize_mask(np.zeros((5, 5), bool)).any()
