"""Fusing views of one plant: hand-drawn reconstructions whose answer is obvious."""

import numpy as np
import pytest

from rosebot.vision.errors import VisionError
from rosebot.vision.multiview import crop_to_cylinder, cut_model, fuse_reconstructions
from rosebot.vision.reconstruction import Branch3D, Reconstruction


def _branch(bid, a, b, n=200, width=0.006, colour=(120, 90, 40), noise=0.0, rng=None):
    pts = np.linspace(a, b, n)
    if noise:
        pts = pts + rng.normal(0, noise, pts.shape)
    return Branch3D(id=bid, points=pts, uv=np.zeros((n, 2)), width_m=np.full(n, width), width_px=np.full(n, 5.0),
                    colour=np.tile(colour, (n, 1)).astype(np.uint8))


def _rec(*branches):
    return Reconstruction(branches=tuple(branches), roots=tuple(b.id for b in branches), frame="world")


def test_two_views_of_one_branch_fuse_into_one_on_the_line():
    rng = np.random.default_rng(0)
    a, b = np.array([0.5, 0.0, 0.1]), np.array([0.5, 0.1, 0.5])
    v1 = _rec(_branch(0, a, b, noise=0.002, rng=rng))
    v2 = _rec(_branch(0, a + [0, 0.01, 0.04], b, noise=0.002, rng=rng))  # seen shorter, from elsewhere
    fused = fuse_reconstructions([v1, v2])
    assert len(fused.branches) == 1 and fused.frame == "world"
    p = fused.branches[0].points
    d = np.linalg.norm(np.cross(p - a, (b - a) / np.linalg.norm(b - a)), axis=1)  # distance to the true line
    assert np.median(d) < 0.002 and fused.branches[0].length_m == pytest.approx(np.linalg.norm(b - a), abs=0.02)
    assert p[0, 2] < p[-1, 2]  # runs base to tip


def test_a_branch_growing_from_another_gets_it_as_parent_and_loses_the_shared_part():
    cane = _branch(0, [0.5, 0, 0.0], [0.5, 0, 0.6], n=300)
    # a lateral seen with 3 cm of the cane under it, then leaving it
    lateral = Branch3D(id=1, points=np.vstack([np.linspace([0.5, 0, 0.27], [0.5, 0, 0.3], 4),
                                               np.linspace([0.5, 0.01, 0.31], [0.5, 0.2, 0.45], 120)]),
                       uv=np.zeros((124, 2)), width_m=np.full(124, 0.004), width_px=np.full(124, 3.0),
                       colour=np.tile((60, 120, 30), (124, 1)).astype(np.uint8))
    fused = fuse_reconstructions([_rec(cane), _rec(lateral)])
    assert len(fused.branches) == 2
    cane_f, lat_f = sorted(fused.branches, key=lambda b: -b.length_m)
    assert lat_f.parent == cane_f.id and cane_f.children == (lat_f.id,) and fused.roots == (cane_f.id,)
    assert lat_f.points[0][1] < 0.03 and lat_f.points[-1][1] > 0.15  # base at the cane, tip away from it


def test_cut_model_removes_what_was_above():
    cane = _branch(0, [0.5, 0, 0.0], [0.5, 0, 0.6], n=61)
    low = _branch(1, [0.5, 0, 0.2], [0.6, 0, 0.3])
    high = _branch(2, [0.5, 0, 0.5], [0.4, 0, 0.6])
    rec = Reconstruction(branches=(cane, low, high), roots=(0,), frame="world")
    rec = Reconstruction(branches=(cane.__class__(**{**cane.__dict__, "children": (1, 2)}),
                                   low.__class__(**{**low.__dict__, "parent": 0}),
                                   high.__class__(**{**high.__dict__, "parent": 0})), roots=(0,), frame="world")
    after = cut_model(rec, 0, [0.5, 0.001, 0.35])
    ids = {b.id: b for b in after.branches}
    assert set(ids) == {0, 1} and ids[0].points[:, 2].max() <= 0.35 + 1e-9 and ids[0].children == (1,)
    gone = cut_model(rec, 0, [0.5, 0, 0.0])
    assert gone.branches == () and gone.roots == ()
    with pytest.raises(VisionError, match="branch_id"):
        cut_model(rec, 7, [0, 0, 0])


def test_crop_keeps_the_bush_and_splits_what_leaves_it():
    through = _branch(0, [0.0, 0, 0.3], [1.0, 0, 0.3], n=101)  # crosses a 0.2 m cylinder about x = 0.5
    far = _branch(1, [2.0, 2.0, 0.3], [2.0, 2.1, 0.4])
    out = crop_to_cylinder(_rec(through, far), (0.5, 0.0), 0.2, (0.0, 1.0))
    (b,) = out.branches
    assert b.points[:, 0].min() >= 0.3 - 1e-9 and b.points[:, 0].max() <= 0.7 + 1e-9


def test_fusion_refuses_camera_frames_and_mixed_frames():
    cam = Reconstruction(branches=(_branch(0, [0, 0, 0.3], [0, 0.1, 0.3]),))
    with pytest.raises(VisionError, match="camera frame"):
        fuse_reconstructions([cam])
    a = _rec(_branch(0, [0, 0, 0.3], [0, 0.1, 0.3]))
    b = Reconstruction(branches=a.branches, frame="plant")
    with pytest.raises(VisionError, match="different frames"):
        fuse_reconstructions([a, b])


def test_fragments_facing_each_other_are_joined_and_others_are_not():
    lower = _branch(0, [0.5, 0, 0.10], [0.5, 0, 0.30])
    upper = _branch(1, [0.5, 0, 0.31], [0.5, 0, 0.50])  # 1 cm gap, same line: one branch seen in two pieces
    aside = _branch(2, [0.52, 0.0, 0.315], [0.72, 0, 0.315])  # starts near the gap but runs across
    fused = fuse_reconstructions([_rec(lower, upper, aside)])
    lengths = sorted(round(b.length_m, 2) for b in fused.branches)
    assert lengths == [0.2, 0.4]


def test_a_new_view_fuses_into_a_model_leaving_the_rest_as_it_was():
    cane = _branch(0, [0.5, 0, 0.0], [0.5, 0, 0.6], n=300)
    other = _branch(1, [0.7, 0.1, 0.0], [0.8, 0.1, 0.5], n=300)
    model = fuse_reconstructions([_rec(cane, other)])
    seen = fuse_reconstructions([_rec(_branch(0, [0.5, 0.004, 0.1], [0.5, 0.004, 0.5]))], model=model)
    assert len(seen.branches) == 2
    untouched = [b for b in seen.branches if b.points[0][0] > 0.6]
    before = [b for b in model.branches if b.points[0][0] > 0.6]
    assert np.array_equal(untouched[0].points, before[0].points)  # not smoothed again
