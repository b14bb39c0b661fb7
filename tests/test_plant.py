"""Generator invariants of the procedural rose bushes: topology, taper, heights, determinism, JSON, cutting,
orders, stubs and dieback, seasons, the bark's colour gradient."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_generator import HEIGHT_MEAN, HEIGHT_RANGE, HEIGHT_STD, SEASONS, generate_plant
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
            if b.kind == "dieback":  # the dead tip continues its parent's axis from the parent's last point
                assert b.order == parent.order and b.attach_s == pytest.approx(parent.length, abs=1e-9)
            else:
                assert b.order == parent.order + 1
            p, r = parent.point_at(b.attach_s)
            np.testing.assert_allclose(b.points[0], p, atol=1e-9)
            assert b.radii[0] <= r + 1e-12  # a child is never thicker than its parent where it starts


def test_radii_taper_to_thin_tips(plants: list[PlantSkeleton]) -> None:
    for plant in plants:
        continued = {b.parent for b in plant.branches if b.kind == "dieback"}
        for b in plant.branches:
            assert np.all(np.diff(b.radii) <= 1e-12), f"branch {b.id} does not taper"
            if not b.cut_end and b.id not in continued:
                assert 0.0009 <= b.radii[-1] <= 0.0016  # growing tips 2-3 mm across
        canes = [b for b in plant.branches if b.parent == CROWN and b.kind == "shoot"]
        assert 3 <= len(canes) <= 10 and len(canes) == plant.params["canes"]
        assert all(0.0035 - 1e-9 <= c.radii[0] <= 0.0095 + 1e-9 for c in canes)  # 7-19 mm at the base


def test_heights_follow_the_paper(plants: list[PlantSkeleton]) -> None:
    h = np.array([p.height for p in plants])
    assert np.all((h >= HEIGHT_RANGE[0] - 1e-9) & (h <= HEIGHT_RANGE[1] + 1e-9))
    assert abs(h.mean() - HEIGHT_MEAN) < 0.08
    assert 0.5 * HEIGHT_STD < h.std() < 1.5 * HEIGHT_STD
    assert generate_plant(np.random.default_rng(1), height=0.8).height == pytest.approx(0.8)


def test_morphology_has_something_for_every_rule(plants: list[PlantSkeleton]) -> None:
    states = {b.state for p in plants for b in p.branches}
    assert states == {"healthy", "dry", "dead"}
    assert max(p.max_order for p in plants) == 3  # cane, lateral, sub-lateral and a 4th order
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


def test_four_orders_with_sub_laterals_common(plants: list[PlantSkeleton]) -> None:
    subs = [sum(1 for b in p.branches if b.order == 2 and b.kind == "shoot") for p in plants]
    assert np.median(subs) >= 8 and sum(p.max_order == 3 for p in plants) >= 10
    deep = generate_plant(np.random.default_rng(3), max_order=4, height=0.9)
    assert deep.max_order <= 4 and generate_plant(np.random.default_rng(3), max_order=1).max_order == 1


def test_stubs_and_dieback_are_branches_with_their_state(plants: list[PlantSkeleton]) -> None:
    stubs = [b for p in plants for b in p.branches if b.kind == "stub"]
    dieback = [(p, b) for p in plants for b in p.branches if b.kind == "dieback"]
    assert len(stubs) > 40 and len(dieback) > 40
    assert all(b.cut_end and b.state in ("dead", "dry") and b.length < 0.15 for b in stubs)
    assert any(b.parent == CROWN for b in stubs) and any(b.parent != CROWN for b in stubs)  # crown stumps too
    for p, b in dieback:
        parent = p.branch(b.parent)
        assert b.state == "dead" and parent.state != "dead"
        np.testing.assert_allclose(b.points[0], parent.points[-1], atol=1e-9)  # it continues the shoot
        assert not any(lf.branch_id == b.id for lf in p.leaves) and not b.buds
    assert any(b.cut_end for _, b in dieback) and any(not b.cut_end for _, b in dieback)  # snags and tips
    # Headed canes end in a cut (thick), with the new shoots from their top buds.
    headed = [b for p in plants for b in p.branches if b.parent == CROWN and b.kind == "shoot" and b.cut_end]
    assert headed and all(b.radii[-1] >= 0.0025 for b in headed)
    # The pruning rules see them as dead wood: dead_wood cuts dieback tips just above the healthy parent.
    from rosebot.pruning import Tool, run_rule

    p = next(q for q, b in dieback if b.length > 0.06 and not b.cut_end)
    cut_ids = {c.branch_id for c in run_rule("dead_wood", p, Tool(0.014)).cuts}
    assert {b.id for q, b in dieback if q is p and b.length > 0.06} & cut_ids


def test_season_sets_the_foliage() -> None:
    counts = {s: [len(generate_plant(np.random.default_rng(k), season=s).leaves) for k in range(8)] for s in SEASONS}
    assert max(counts["winter"]) == 0
    assert np.median(counts["summer"]) >= 150 and max(counts["summer"]) >= 300  # hundreds in full leaf
    assert np.median(counts["winter"]) < np.median(counts["spring"]) < np.median(counts["summer"])
    assert np.median(counts["autumn"]) < np.median(counts["summer"])
    summer = generate_plant(np.random.default_rng(1), season="summer")
    assert {lf.leaflets for lf in summer.leaves} <= {3, 5, 7} and {5, 7} <= {lf.leaflets for lf in summer.leaves}
    assert summer.params["season"] == "summer" and summer.flowers
    assert {f.kind for f in summer.flowers} <= {"bloom", "bud"}
    assert all(20 <= f.petals <= 40 for f in summer.flowers)
    assert len(generate_plant(np.random.default_rng(1), season=0.0).leaves) == 0  # a foliage fraction works too
    winter = generate_plant(np.random.default_rng(1), season="winter")  # the same wood in every season
    assert [b.to_dict() for b in winter.branches] == [b.to_dict() for b in summer.branches]
    with pytest.raises(SimError, match="season"):
        generate_plant(np.random.default_rng(1), season="monsoon")
    with pytest.raises(SimError, match="season"):
        generate_plant(np.random.default_rng(1), season=1.5)


def test_bark_colour_runs_from_young_to_old_wood(plants: list[PlantSkeleton]) -> None:
    from rosebot.pruning.rules.dry_by_colour import looks_dry

    cane = next(b for p in plants for b in p.branches
                if b.parent == CROWN and b.kind == "shoot" and b.state == "healthy" and not b.cut_end)
    c = cane.colours
    assert c.shape == (len(cane.points), 3) and cane.ages[0] > cane.ages[-1]
    assert np.linalg.norm(c[0] - c[-1]) > 0.02  # base and tip differ
    for p in plants[:10]:
        for b in p.branches:
            dry = looks_dry(b.colours)
            assert (not dry.any()) if b.state == "healthy" else dry.all(), b.id


def test_plant_format_1_still_loads(plants: list[PlantSkeleton]) -> None:
    d = plants[2].to_dict()
    assert d["format"] == "rosebot.plant/2"
    old = {**d, "format": "rosebot.plant/1",
           "branches": [{k: v for k, v in b.items() if k not in ("kind", "cut_end", "ages", "rgba_old")}
                        for b in d["branches"]],
           "flowers": [{k: v for k, v in f.items() if k != "petals"} for f in d["flowers"]]}
    back = PlantSkeleton.from_dict(old)
    assert back.ids == plants[2].ids and all(b.kind == "shoot" and b.ages is None for b in back.branches)
    np.testing.assert_array_equal(back.branches[0].colours[0], back.branches[0].rgba[:3])
    with pytest.raises(SimError, match="format"):
        PlantSkeleton.from_dict({**d, "format": "rosebot.plant/9"})
