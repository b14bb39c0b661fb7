"""Branch meshes: closed, watertight, labelled per branch, under the triangle budget, placed in a scene."""

from __future__ import annotations

import numpy as np
import pytest

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_mesh import plant_geometry, triangle_count, tube_mesh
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
        sk = generate_plant(np.random.default_rng(seed))
        geom = plant_geometry(sk)
        assert [b.branch_id for b in geom.branches] == sk.ids
        for b in geom.branches:
            assert b.mesh.is_watertight and b.mesh.volume > 0
        for _name, mesh, _rgba in geom.extras:
            assert mesh.is_watertight
        assert triangle_count(geom) < 100_000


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
