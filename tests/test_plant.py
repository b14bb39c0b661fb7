"""Generator invariants of the procedural rose bushes: topology, taper, heights, determinism, JSON, cutting."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_generator import HEIGHT_MEAN, HEIGHT_RANGE, HEIGHT_STD, generate_plant
from rosebot.sim.world.plant_skeleton import CROWN, DETACHED, Branch, PlantSkeleton, plant_pose


@pytest.fixture(scope="module")
def plants() -> list[PlantSkeleton]:
    return [generate_plant(np.random.default_rng(seed)) for seed in range(40)]


def test_same_seed_same_plant() -> None:
    a = generate_plant(np.random.default_rng(7))
    b = generate_plant(np.random.default_rng(7))
    assert a.to_dict() == b.to_dict()
    c = generate_plant(np.random.default_rng(8))
    assert a.to_dict() != c.to_dict()


def test_children_attach_on_their_parent(plants: list[PlantSkeleton]) -> None:
    for plant in plants:
        ids = set(plant.ids)
        for b in plant.branches:
            if b.parent == CROWN:
                assert b.order == 0
                assert b.points[0, 2] < 0.05  # canes start at the crown, on the ground
                continue
            assert b.parent in ids
            parent = plant.branch(b.parent)
            assert b.order == parent.order + 1
            p, r = parent.point_at(b.attach_s)
            np.testing.assert_allclose(b.points[0], p, atol=1e-9)
            assert b.radii[0] <= r + 1e-12  # a child is never thicker than its parent where it starts


def test_radii_taper_to_thin_tips(plants: list[PlantSkeleton]) -> None:
    for plant in plants:
        for b in plant.branches:
            assert np.all(np.diff(b.radii) <= 1e-12), f"branch {b.id} does not taper"
            assert 0.0009 <= b.radii[-1] <= 0.0016  # tips 2-3 mm across
        canes = [b for b in plant.branches if b.order == 0]
        assert 4 <= len(canes) <= 8
        assert all(0.004 <= c.radii[0] <= 0.01 for c in canes)


def test_heights_follow_the_paper(plants: list[PlantSkeleton]) -> None:
    h = np.array([p.height for p in plants])
    assert np.all((h >= HEIGHT_RANGE[0] - 1e-9) & (h <= HEIGHT_RANGE[1] + 1e-9))
    assert abs(h.mean() - HEIGHT_MEAN) < 0.08
    assert 0.5 * HEIGHT_STD < h.std() < 1.5 * HEIGHT_STD
    assert generate_plant(np.random.default_rng(1), height=0.8).height == pytest.approx(0.8)


def test_morphology_has_something_for_every_rule(plants: list[PlantSkeleton]) -> None:
    states = {b.state for p in plants for b in p.branches}
    assert states == {"healthy", "dry", "dead"}
    assert max(p.max_order for p in plants) == 2
    facings = {b.facing for p in plants for b in p.branches if b.order > 0}
    assert facings == {"outward", "inward"}
    assert sum(len(p.crossing_pairs()) > 0 for p in plants) >= 5
    buds = [u for p in plants for b in p.branches for u in b.buds]
    assert {u.facing for u in buds} == {"outward", "inward"}
    for p in plants[:5]:
        for b in p.branches:
            for u in b.buds:
                c, r = b.point_at(u.s)
                assert np.linalg.norm(u.position - c) == pytest.approx(r, rel=1e-6)  # on the bark


def test_json_round_trip(tmp_path, plants: list[PlantSkeleton]) -> None:
    path = tmp_path / "plant.json"
    plants[3].save(path)
    back = PlantSkeleton.load(path)
    assert back.to_dict() == plants[3].to_dict()
    for a, b in zip(plants[3].branches, back.branches, strict=True):
        np.testing.assert_array_equal(a.points, b.points)


def test_cut_splits_and_detaches_descendants(plants: list[PlantSkeleton]) -> None:
    plant = next(p for p in plants if any(len(p.descendants(b.id)) >= 2 for b in p.branches if b.order == 0))
    cane = next(b for b in plant.branches if b.order == 0 and len(plant.descendants(b.id)) >= 2)
    kids = sorted(plant.children(cane.id), key=lambda c: c.attach_s)
    s_cut = 0.5 * (kids[0].attach_s + kids[-1].attach_s) if len(kids) > 1 else 0.5 * kids[0].attach_s
    point, _ = cane.point_at(s_cut)
    kept, detached = plant.cut(cane.id, point + np.array([0.001, 0.0, 0.0]))
    lower = kept.branch(cane.id)
    assert lower.length == pytest.approx(s_cut, abs=2e-3)
    upper = detached.branch(cane.id)
    assert upper.parent == DETACHED
    np.testing.assert_allclose(upper.points[0], lower.points[-1])
    assert lower.length + upper.length == pytest.approx(cane.length, abs=1e-9)
    above = {c.id for c in kids if c.attach_s > s_cut}
    for cid in above:
        assert cid in detached.ids and cid not in kept.ids
        for d in plant.descendants(cid):
            assert d in detached.ids and d not in kept.ids
    assert sorted(set(kept.ids) | set(detached.ids)) == sorted(plant.ids)
    assert set(kept.ids) & set(detached.ids) == {cane.id}
    # Total centreline length is conserved.
    total = sum(b.length for b in plant.branches)
    assert sum(b.length for b in kept.branches) + sum(b.length for b in detached.branches) == pytest.approx(total)
    with pytest.raises(SimError, match="tolerance"):
        plant.cut(cane.id, point + np.array([0.5, 0.0, 0.0]))
    with pytest.raises(SimError, match="branch_id=9999"):
        plant.cut(9999, point)


def test_bad_input_raises() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(SimError, match="rng"):
        generate_plant(0)  # type: ignore[arg-type]
    with pytest.raises(SimError, match="height"):
        generate_plant(rng, height=-0.2)
    with pytest.raises(SimError, match="canes"):
        generate_plant(rng, canes=0)
    with pytest.raises(SimError, match="max_order"):
        generate_plant(rng, max_order=5)
    with pytest.raises(SimError, match="at least one branch"):
        PlantSkeleton(branches=())
    with pytest.raises(SimError, match="radii"):
        Branch(id=1, parent=0, order=0, attach_s=0.0, points=np.zeros((2, 3)) + [[0, 0, 0], [0, 0, 1]],
               radii=np.array([0.01, -0.01]))


def test_plant_pose_is_a_rigid_transform() -> None:
    T = plant_pose((0.5, 0.1, 0.0), 0.7)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(T @ np.array([0, 0, 0, 1.0]), [0.5, 0.1, 0.0, 1.0])
