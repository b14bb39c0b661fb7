"""Branch meshes: closed, watertight, labelled per branch, under the triangle budget, placed in a scene."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_mesh import plant_geometry, plant_prickles, triangle_count, tube_mesh
from rosebot.sim.world.plant_skeleton import plant_pose
from rosebot.sim.world.scene import MAX_BRANCHES_PER_PLANT, build_scene


def test_tube_is_closed_with_the_right_radius() -> None:
    import trimesh

    s = np.linspace(0, 1, 30)
    pts = np.column_stack([0.1 * np.sin(3 * s), 0.05 * s, s])
    radii = np.linspace(0.008, 0.002, 30)
    v, f, uv = tube_mesh(pts, radii, sides=10)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    ring = v[:-2].reshape(30, 10, 3)
    np.testing.assert_allclose(np.linalg.norm(ring - pts[:, None, :], axis=2), radii[:, None] * np.ones(10))
    assert uv.shape == (len(v), 2)
    with pytest.raises(SimError, match="sides"):
        tube_mesh(pts, radii, sides=2)


def test_every_branch_mesh_is_watertight_and_the_bush_under_budget() -> None:
    for seed in range(6):
        sk = generate_plant(np.random.default_rng(seed), season="summer")  # in full leaf
        geom = plant_geometry(sk)
        assert [b.branch_id for b in geom.branches] == sk.ids
        for b in geom.branches:
            assert b.mesh.is_watertight and b.mesh.volume > 0
        for _name, mesh, _rgba in geom.extras:
            assert mesh.is_watertight
        assert triangle_count(geom) < 100_000
        coarse = plant_geometry(sk, coarse=True)  # a background bush: the same parts, fewer triangles
        assert [b.branch_id for b in coarse.branches] == sk.ids and triangle_count(coarse) < 0.75 * triangle_count(geom)


def test_prickles_are_label_0_extras_hooked_down_and_kept_below_a_cut() -> None:
    sk = generate_plant(np.random.default_rng(4), thorn_density=30.0)
    geom = plant_geometry(sk)
    extras = {name: (mesh, rgba) for name, mesh, rgba in geom.extras}
    pr = plant_prickles(sk)
    assert len(pr["s"]) > 50 and np.all((pr["length"] > 0.0015) & (pr["length"] <= 0.008))
    mesh, rgba = extras["prickles"]
    assert len(mesh.faces) == 16 * len(pr["s"])
    bark = np.array([b.rgba[:3] for b in sk.branches])
    assert np.min(np.linalg.norm(bark - np.asarray(rgba[:3]), axis=1)) > 0.03  # unlike the bark
    # Each prickle's tip (its 9th vertex) lies back toward the branch's base: it curves down the stem.
    v = np.asarray(mesh.vertices).reshape(-1, 10, 3)
    by_id = {b.id: b for b in sk.branches}
    first = int(pr["branch_id"][0])
    b = by_id[first]
    rows = np.flatnonzero(pr["branch_id"] == first)
    tips_s = np.array([b.project(v[k, 8])[0] for k in rows])
    assert np.mean(tips_s < pr["s"][rows]) > 0.9
    # Cutting a branch keeps the prickles below the cut where they were.
    cane = max((x for x in sk.branches if x.parent == 0 and x.kind == "shoot"), key=lambda x: x.length)
    s_cut = 0.5 * cane.length
    kept, detached = sk.cut(cane.id, cane.point_at(s_cut)[0])
    before = pr["s"][(pr["branch_id"] == cane.id) & (pr["s"] < s_cut - 0.005)]
    after = plant_prickles(kept)
    np.testing.assert_allclose(after["s"][after["branch_id"] == cane.id], before)
    assert kept.branch(cane.id).cut_end and "prickles" in {n for n, _, _ in plant_geometry(detached).extras}


def test_scene_labels_follow_the_branch_ids() -> None:
    sk = generate_plant(np.random.default_rng(3))
    geom = plant_geometry(sk, position=(0.6, 0.05, 0.0), yaw=0.4)
    scene = build_scene([geom], seed=0)
    labels = set(scene.geom_label[scene.geom_label > 0].tolist())
    assert labels == set(sk.ids)
    # The mesh vertices, placed with the plant pose, are where MuJoCo put the geom.
    b = sk.branches[0]
    gid = scene.model.geom(f"plant0/branch{b.id}").id
    T = plant_pose((0.6, 0.05, 0.0), 0.4)
    tip_world = T[:3, :3] @ b.points[-1] + T[:3, 3]
    mesh_id = scene.model.geom_dataid[gid]
    adr, n = scene.model.mesh_vertadr[mesh_id], scene.model.mesh_vertnum[mesh_id]
    verts = scene.model.mesh_vert[adr:adr + n]
    world = verts @ scene.data.geom_xmat[gid].reshape(3, 3).T + scene.data.geom_xpos[gid]
    assert np.min(np.linalg.norm(world - tip_world, axis=1)) < b.radii[-1] + 1e-4
    assert max(sk.ids) < MAX_BRANCHES_PER_PLANT
