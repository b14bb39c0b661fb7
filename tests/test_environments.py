"""Garden environments: distinct scenery with textures, branch-like distractors, light, randomisation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rosebot.sim.errors import SimError
from rosebot.sim.render.randomization import AppearanceRandomizer, camera_effects, mean_brightness
from rosebot.sim.render.renderer import Renderer
from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT, ENVIRONMENTS, LIGHTING, PLANT_SITE
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.scene import build_scene
from rosebot.sim.world.textures import TEXTURES, make_texture, texture_path


@pytest.fixture(scope="module")
def plant():
    return plant_geometry(generate_plant(np.random.default_rng(5)))


def test_four_distinct_textured_environments(plant) -> None:
    import mujoco

    assert len(ENVIRONMENTS) >= 4 and DEFAULT_ENVIRONMENT in ENVIRONMENTS
    assert set(LIGHTING) >= set(ENVIRONMENTS)
    looks = {}
    for name in ENVIRONMENTS:
        scene = build_scene([plant], env=name, seed=1)
        m = scene.model
        ground, sun = m.geom("ground"), m.light("sun")  # both exist (a missing name raises KeyError)
        assert m.geom_type[ground.id] == mujoco.mjtGeom.mjGEOM_PLANE and scene.data.geom_xpos[ground.id, 2] == 0.0
        assert m.light_type[sun.id] == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        assert np.dot(m.light_dir[sun.id], [0, 0, 1]) < 0  # the sun shines down
        files = [m.tex(i).name for i in range(m.ntex) if m.tex_type[i] == mujoco.mjtTexture.mjTEXTURE_2D]
        assert len(files) >= 3, f"{name}: surfaces must be textured, got textures {files}"
        # Distractors that look like branches: thin rods, label 0, no contacts.
        rods = [i for i in range(m.ngeom) if m.geom(i).name.startswith("env/")
                and m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CYLINDER and m.geom_size[i, 0] < 0.015]
        assert len(rods) >= 2, f"{name}: needs branch-like distractors"
        assert all(scene.geom_label[i] == 0 and m.geom_contype[i] == 0 for i in rods)
        # Nothing of the scenery stands between the robot base and the plant.
        for i in rods:
            assert scene.data.geom_xpos[i, 0] > 0.35 or abs(scene.data.geom_xpos[i, 1] - PLANT_SITE[1]) > 0.1
        # What an environment looks like, from its description: ground and scenery materials, and its light.
        ground_mat = m.mat(int(m.geom_matid[ground.id])).name
        scenery = sorted({m.mat(int(k)).name for i in range(m.ngeom) if m.geom(i).name.startswith("env/")
                          and (k := m.geom_matid[i]) >= 0})
        looks[name] = (ground_mat, tuple(scenery), LIGHTING[name])
        with Renderer(scene, width=120, height=80) as r:
            img = r.view(lookat=(PLANT_SITE[0], PLANT_SITE[1], 0.3), distance=1.2, azimuth=180, elevation=-15)
        assert img.std() > 10, f"{name}: the outside view shows a flat image"
    assert len(set(looks.values())) == len(looks), "two environments share ground, scenery and light"
    assert len({g for g, _, _ in looks.values()}) >= 3  # at least three different grounds


def test_same_seed_same_scenery(plant) -> None:
    a = build_scene([plant], env="fence", seed=3)
    b = build_scene([plant], env="fence", seed=3)
    c = build_scene([plant], env="fence", seed=4)
    np.testing.assert_array_equal(a.model.geom_pos, b.model.geom_pos)
    assert not np.array_equal(a.model.geom_pos, c.model.geom_pos) or a.model.ngeom != c.model.ngeom


def test_unknown_environment_lists_the_allowed_ones() -> None:
    with pytest.raises(SimError, match="garden") as e:
        build_scene([], env="moon")
    for name in ENVIRONMENTS:
        assert name in str(e.value)


def test_textures_are_reproducible_and_tile() -> None:
    for name in ("bark", "brick"):
        img = make_texture(name).astype(int)
        shipped = cv2.cvtColor(cv2.imread(str(texture_path(name))), cv2.COLOR_BGR2RGB).astype(int)
        # Same generator, same picture: up to rounding of transcendental functions, which differ between CPUs.
        diff = np.abs(img - shipped)
        assert diff.max() <= 2 and (diff > 0).mean() < 0.001, name
    for name in TEXTURES:
        assert texture_path(name).stat().st_size < 600_000
    lawn = make_texture("lawn").astype(float)
    seam = np.abs(lawn[:, 0] - lawn[:, -1]).mean()
    inner = np.abs(lawn[:, 10] - lawn[:, 11]).mean()
    assert seam < 2.0 * inner + 2.0  # no visible seam where the texture repeats


def test_randomizer_is_seeded_and_resets(plant) -> None:
    scene = build_scene([plant], env="garden", seed=0)
    base = scene.model.light_diffuse.copy(), scene.model.geom_rgba.copy()
    rnd = AppearanceRandomizer(scene)
    info1 = rnd.apply(np.random.default_rng(9))
    state1 = scene.model.light_diffuse.copy(), scene.model.geom_rgba.copy()
    rnd.apply(np.random.default_rng(10))
    info3 = rnd.apply(np.random.default_rng(9))
    assert info1 == info3
    np.testing.assert_array_equal(state1[0], scene.model.light_diffuse)
    np.testing.assert_array_equal(state1[1], scene.model.geom_rgba)
    rnd.reset()
    np.testing.assert_array_equal(base[0], scene.model.light_diffuse)
    np.testing.assert_array_equal(base[1], scene.model.geom_rgba)


def test_camera_effects_expose_to_the_drawn_brightness() -> None:
    rng = np.random.default_rng(0)
    img = (20 + rng.uniform(0, 1, (60, 90, 3)) * 100).astype(np.uint8)
    for target in ((70.0, 70.0), (200.0, 200.0)):
        left, right, fx = camera_effects(img, img, np.random.default_rng(1), target)
        assert abs(mean_brightness(left) - target[0]) < 4.0
        assert abs(mean_brightness(right) - target[0]) < 4.0
        assert fx.noise_sigma > 0 and not np.array_equal(left, right)  # independent sensor noise
    a = camera_effects(img, img, np.random.default_rng(5))
    b = camera_effects(img, img, np.random.default_rng(5))
    np.testing.assert_array_equal(a[0], b[0])
    with pytest.raises(SimError, match="brightness"):
        camera_effects(img, img, rng, (200.0, 100.0))


def _strip(xyz: np.ndarray) -> np.ndarray:
    """Rows of world points (N, 3) standing in the strip between the robot and the bush, above the ground."""
    return (xyz[:, 0] > -0.3) & (xyz[:, 0] < PLANT_SITE[0]) & (np.abs(xyz[:, 1] - PLANT_SITE[1]) < 0.5) & (
        xyz[:, 2] > 0.02)


def test_gardens_have_neighbours_weeds_clutter_and_a_sky_outside_the_robots_strip(plant) -> None:
    import mujoco

    from rosebot.sim.world.plant_skeleton import plant_pose

    seen = set()
    for name in ENVIRONMENTS:
        for seed in (1, 2):
            scene = build_scene([plant], env=name, seed=seed)
            m, d = scene.model, scene.data
            assert m.ntex and any(m.tex_type[i] == mujoco.mjtTexture.mjTEXTURE_SKYBOX for i in range(m.ntex))
            names = [m.geom(i).name for i in range(m.ngeom)]
            seen.update(n.split("/")[1].rstrip("0123456789") for n in names if n.startswith("env/"))
            for i, n in enumerate(names):  # scenery meshes (weeds, hose, pots, neighbours) keep the strip clear
                if n.startswith("env/") and m.geom_type[i] == mujoco.mjtGeom.mjGEOM_MESH:
                    adr, k = m.mesh_vertadr[m.geom_dataid[i]], m.mesh_vertnum[m.geom_dataid[i]]
                    w = m.mesh_vert[adr:adr + k] @ d.geom_xmat[i].reshape(3, 3).T + d.geom_xpos[i]
                    assert not _strip(w).any(), f"{name}: {n} stands between the robot and the bush"
                    assert scene.geom_label[i] == 0
            for nb in scene.neighbours:  # a neighbour's ground truth is its own, never the pruned bush's
                T = plant_pose(nb.position, nb.yaw)
                pts = nb.skeleton.points()[:, :3] @ T[:3, :3].T + T[:3, 3]
                assert not _strip(pts).any()
            if name == "rose_bed":
                assert len(scene.neighbours) >= 2
    assert {"weeds", "hose", "pot", "label_stake", "neighbour"} <= seen


def test_leaves_prickles_flowers_and_neighbours_are_label_0_in_the_images() -> None:
    from rosebot.sim.world.scene import branch_geom_name

    sk = generate_plant(np.random.default_rng(2), season="summer", thorn_density=40.0)
    geo = plant_geometry(sk)
    assert {"prickles", "flowers", "crown"} <= {n for n, _, _ in geo.extras}
    scene = build_scene([geo], env="rose_bed", seed=3)
    m = scene.model
    kinds = {"leaves": 0, "prickles": 0, "flowers": 0, "neighbour": 0, "branch": 0}
    with Renderer(scene, 360, 240) as r:
        for az, el, dist in ((200, -25, 0.9), (250, -15, 0.5), (160, -35, 1.4), (90, -20, 0.6)):
            cam = r.view_camera(lookat=(PLANT_SITE[0], PLANT_SITE[1], 0.35), distance=dist, azimuth=az, elevation=el)
            ids, labels = r.geom_ids(cam), r.segmentation(cam)
            seen = ids >= 0
            names = np.array([m.geom(i).name for i in range(m.ngeom)])
            pixel_names = np.where(seen, names[np.maximum(ids, 0)], "")
            for kind in kinds:
                on = np.char.find(pixel_names, kind) >= 0
                kinds[kind] += int(on.sum())
                if kind == "branch":
                    bid = np.array([int(n.rsplit("branch", 1)[1]) for n in pixel_names[on]])
                    assert np.array_equal(labels[on], bid)  # wood, stubs and dieback: their own id
                else:
                    assert not labels[on].any(), kind
    assert all(v > 20 for v in kinds.values()), kinds
    assert branch_geom_name(0, sk.ids[0]) in set(names)


def test_overview_cameras_see_the_plant_in_every_environment(plant) -> None:
    for name in ENVIRONMENTS:
        scene = build_scene([plant], env=name, seed=1)
        with Renderer(scene, 180, 120) as r:
            for kw in ({}, {"lookat": (PLANT_SITE[0], PLANT_SITE[1], 0.3), "distance": 1.5, "azimuth": 125.0,
                            "elevation": -18.0}, {"distance": 1.8, "azimuth": 150.0, "elevation": -20.0}):
                labels = r.segmentation(r.view_camera(**kw))
                assert (labels > 0).sum() > 30, f"{name} {kw}: the outside view does not see the plant"
