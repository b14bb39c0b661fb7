"""Algorithm 1 on skan-style hand-drawn skeletons, cross-checked against skan on a rendered plant."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.morphology import skeletonize

from rosebot.vision.branches import find_branches, neighbour_count
from rosebot.vision.errors import VisionError


def _draw(rows: list[str]) -> np.ndarray:
    return np.array([[c == "#" for c in r] for r in rows])


Y = _draw([
    "#.........#",
    ".#.......#.",
    "..#.....#..",
    "...#...#...",
    "....#.#....",
    ".....#.....",
    ".....#.....",
    ".....#.....",
    ".....#.....",
    ".....#.....",
])


def test_neighbour_count_of_a_t_junction():
    t = _draw(["#####", "..#..", "..#.."])
    n = neighbour_count(t)
    assert n[0, 2] == 3 and n[0, 0] == 1 and n[2, 2] == 1


def test_y_has_one_node_and_three_ordered_branches():
    g = find_branches(Y)
    assert len(g.nodes) == 1
    np.testing.assert_allclose(g.nodes[0], [5, 5])
    assert sorted(b.length for b in g.branches) == [4, 5, 5]  # trunk rows 6-9, arms rows 0-4
    for b in g.branches:
        step = np.abs(np.diff(b.pixels, axis=0)).max(1)
        assert (step == 1).all()  # consecutive pixels are neighbours: an ordered polyline
        assert b.start_node == 0 or b.end_node == 0


def test_y_tree_is_rooted_at_the_base_and_oriented_outwards():
    g = find_branches(Y)
    (root,) = g.roots
    trunk = g.branches[root]
    assert tuple(trunk.pixels[0]) == (9, 5)  # the root starts at its lowest pixel, the plant base
    assert trunk.parent is None and len(trunk.children) == 2
    for c in trunk.children:
        child = g.branches[c]
        assert child.parent == root and child.start_node == 0
        assert child.pixels[0, 0] == 4  # starts next to the node, grows away from it


def test_short_branches_are_removed_and_merge_nodes():
    spur = Y.copy()
    spur[7, 6] = True  # a 1 px bump on the trunk: a 1 px branch and a node
    g = find_branches(spur)
    assert all(b.length > 3 for b in g.branches)
    assert sum(b.length for b in g.branches) >= 4 + 4 + 1 + 1  # arms survive, trunk split at the bump
    g0 = find_branches(spur, min_length=0)
    assert min(b.length for b in g0.branches) == 1


def test_a_straight_line_is_one_branch_without_nodes():
    line = np.zeros((5, 20), bool)
    line[2, 2:18] = True
    g = find_branches(line)
    assert len(g.branches) == 1 and len(g.nodes) == 0 and g.branches[0].length == 16
    assert find_branches(np.zeros((5, 5), bool)).branches == ()


def test_a_ring_is_one_closed_branch():
    ring = _draw([".###.", "#...#", "#...#", ".###."])
    g = find_branches(ring)
    assert len(g.branches) == 1 and g.branches[0].length == 10


def test_branch_pixels_match_skan_paths_without_junctions():
    skan = pytest.importorskip("skan")
    from rosebot.vision.synthetic import make_scene

    skel = skeletonize(make_scene(seed=2, width=360, height=240).mask)
    g = find_branches(skel, min_length=0)
    sk = skan.Skeleton(skel)
    junction = skel & (neighbour_count(skel) > 2)
    ours = {frozenset(map(tuple, b.pixels)) for b in g.branches}
    theirs = set()
    for i in range(sk.n_paths):
        coords = [tuple(c) for c in sk.path_coordinates(i).astype(int) if not junction[tuple(c)]]
        if coords:
            theirs.add(frozenset(coords))
    # skan splits rings at an arbitrary pixel and paths can share end pixels: compare the pixel cover too
    assert set().union(*ours) == set().union(*theirs)
    assert len(ours & theirs) >= 0.9 * len(theirs)


def test_label_image_and_bad_input():
    g = find_branches(Y)
    lab = g.label_image()
    assert set(np.unique(lab)) == {0, 1, 2, 3}
    assert not g.branch_mask()[5, 5]  # the node is not a branch pixel
    with pytest.raises(VisionError, match="skeleton"):
        find_branches(np.zeros((3, 3, 3)))


def test_end_nodes_take_the_most_common_label_then_the_lowest():
    from rosebot.vision.branches import _end_nodes

    labels = np.zeros((6, 6), np.int32)
    labels[0, 0] = 3  # corner: the window is clipped by the border
    labels[2, 2], labels[2, 3], labels[3, 3] = 2, 5, 5
    labels[4, 4] = 4
    pts = np.array([[0, 0], [0, 1], [3, 2], [2, 4], [5, 5], [5, 0], [1, 1]])
    # (0,1): only 3; (3,2): 2 once, 5 twice -> 5; (2,4): 5 twice; (5,5): 4; (5,0): none; (1,1): 3, 2 once each -> 2
    assert _end_nodes(labels, pts) == [2, 2, 4, 4, 3, None, 1]
    assert _end_nodes(labels, np.zeros((0, 2), int)) == []
