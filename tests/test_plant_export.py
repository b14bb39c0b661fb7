"""``rosebot plant export``: GLB (y-up, PBR) / OBJ (+ .mtl) / PLY loaded back with trimesh: axes, groups, materials."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from rosebot.sim.cli import main
from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_export import export_plant, plant_meshes
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_skeleton import PlantSkeleton

#: Plant frame (z up) to y-up, written out here as ground truth: (x, y, z) -> (x, z, -y).
YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _linear(c: np.ndarray) -> np.ndarray:
    """sRGB -> linear, the curve of the glTF spec (written out: not the module's own function)."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


@pytest.fixture(scope="module")
def plant() -> PlantSkeleton:
    return generate_plant(np.random.default_rng(11), height=0.4, season="summer")


@pytest.fixture(scope="module")
def parts(plant):
    return {p.name: p for p in plant_meshes(plant, "rose11")}


def _graded_branch(plant):
    return next(x for x in plant.branches if x.state == "healthy" and np.ptp(x.ages) > 0.3)


def test_glb_is_y_up_under_a_z_up_root_with_pbr_materials(tmp_path, plant, parts) -> None:
    path = tmp_path / "rose.glb"
    assert export_plant(plant, path, name="rose11") == [path, path.with_suffix(".json")]
    scene = trimesh.load(path, force="scene", process=False)
    assert set(scene.geometry) == set(parts)  # one mesh per branch, prefixed by the plant
    assert {f"rose11_branch{i}" for i in plant.ids} <= set(scene.geometry)
    assert {"rose11_prickles", "rose11_crown", "rose11_flowers"} <= set(scene.geometry)
    assert any(n.startswith("rose11_leaves") for n in scene.geometry)
    # the root node: rotates the z-up plant frame into glTF's y-up, and says so in its extras
    root = scene.graph.transforms.edge_data[(scene.graph.base_frame, "rose11_plant_zup")]
    assert root["metadata"]["up_axis_of_children"] == "+z" and "-90 deg about x" in root["metadata"]["transform"]
    assert set(scene.graph.transforms.children["rose11_plant_zup"]) == set(parts)
    for name, part in parts.items():
        T, geom = scene.graph[name]
        world = trimesh.transform_points(scene.geometry[geom].vertices, T)
        assert np.allclose(world, part.mesh.vertices @ YUP.T, atol=1e-6), name
    top = max(float(p.mesh.vertices[:, 2].max()) for p in parts.values())
    lo, hi = scene.bounds
    assert hi[1] == pytest.approx(top, abs=1e-6) and top > 0.3  # the bush's height is along +y
    assert lo[1] > -0.05 and hi[1] - lo[1] > max(hi[0] - lo[0], hi[2] - lo[2]) * 0.5
    # PBR materials: bark (white times the per-vertex colours), leaves, petals, prickles, crown; none metallic
    mats = {m.visual.material.name: m.visual.material for m in scene.geometry.values()}
    assert all(isinstance(m, trimesh.visual.material.PBRMaterial) for m in mats.values())
    assert {"rose11_bark", "rose11_petals", "rose11_prickles", "rose11_crown"} <= set(mats)
    assert any(n.startswith("rose11_leaves") for n in mats)
    assert all(m.metallicFactor == 0 and m.roughnessFactor > 0.3 for m in mats.values())
    assert list(mats["rose11_bark"].baseColorFactor) == [255, 255, 255, 255]
    leaf = next(p for n, p in parts.items() if n.startswith("rose11_leaves"))
    got = np.asarray(mats[leaf.material].baseColorFactor[:3], dtype=float)
    assert np.allclose(got, 255 * _linear(np.asarray(leaf.rgba[:3])), atol=0.6)
    b = _graded_branch(plant)
    mesh = scene.geometry[f"rose11_branch{b.id}"]
    assert mesh.visual.material.name == "rose11_bark"
    colours = np.asarray(mesh.visual.vertex_attributes["color"])[:, :3].astype(float)
    truth = np.rint(255 * _linear(np.rint(b.colours * 255) / 255))  # the ground truth's bark, linear
    assert {tuple(c) for c in colours} <= {tuple(c) for c in truth} and np.ptp(colours, axis=0).max() > 0
    assert PlantSkeleton.load(path.with_suffix(".json")).to_dict() == plant.to_dict()


def test_obj_has_its_mtl_and_one_group_per_part(tmp_path, plant, parts) -> None:
    path = tmp_path / "rose.obj"
    assert export_plant(plant, path, name="rose11") == [path, path.with_suffix(".mtl"), path.with_suffix(".json")]
    lines = path.read_text().splitlines()
    assert "mtllib rose.mtl" in lines
    assert all(len(x.split()) == 4 for x in lines if x.startswith("v "))  # no non-standard vertex colours
    assert [x[2:] for x in lines if x.startswith("o ")] == [x[2:] for x in lines if x.startswith("g ")] == list(parts)
    usemtl = {x[7:] for x in lines if x.startswith("usemtl ")}
    mtl = trimesh.exchange.obj.parse_mtl(path.with_suffix(".mtl").read_text())
    assert set(mtl) == usemtl and {f"rose11_bark{i}" for i in plant.ids} <= usemtl and "rose11_petals" in usemtl
    scene = trimesh.load(path, force="scene", process=False, split_objects=True, group_material=False)
    assert set(scene.geometry) == set(parts)  # importers keep the objects apart
    for name, part in parts.items():
        assert np.allclose(scene.geometry[name].vertices, part.mesh.vertices @ YUP.T, atol=2e-6), name
    top = max(float(p.mesh.vertices[:, 2].max()) for p in parts.values())
    assert scene.bounds[1][1] == pytest.approx(top, abs=1e-5)  # y-up like the GLB
    b = _graded_branch(plant)
    m = scene.geometry[f"rose11_branch{b.id}"].visual.material
    assert m.name == f"rose11_bark{b.id}"
    mean = np.asarray(parts[f"rose11_branch{b.id}"].mesh.visual.vertex_colors, dtype=float)[:, :3].mean(axis=0)
    assert np.allclose(np.asarray(m.diffuse[:3], dtype=float), mean, atol=1.0)  # the branch's mean bark colour
    petals = scene.geometry["rose11_flowers"].visual.material
    assert np.allclose(np.asarray(petals.diffuse[:3], float), 255 * np.asarray(plant.flowers[0].rgba[:3]), atol=1.0)
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_ply_faces_carry_the_branch_id(tmp_path, plant) -> None:
    path = tmp_path / "rose.ply"
    export_plant(plant, path)
    mesh = trimesh.load(path, process=False)
    ids = mesh.metadata["_ply_raw"]["face"]["data"]["branch_id"]
    assert set(np.unique(ids)) == set(plant.ids) | {0}  # 0: leaves, prickles, flowers, crown
    assert len(ids) == len(mesh.faces)
    assert mesh.bounds[1][2] > 0.3  # the plant frame: z up
    assert PlantSkeleton.load(path.with_suffix(".json")).ids == plant.ids


def test_a_path_beside_the_mesh_that_cannot_be_written_writes_nothing(tmp_path, plant, capsys) -> None:
    (tmp_path / "rose.json").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "rose.mtl").mkdir()
    (tmp_path / "file").write_text("")
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(SimError, match="rose.json"):
        export_plant(plant, tmp_path / "rose.glb")
    with pytest.raises(SimError, match="rose.mtl"):
        export_plant(plant, tmp_path / "b" / "rose.obj")
    with pytest.raises(SimError, match="path"):
        export_plant(plant, tmp_path / "rose.txt")
    with pytest.raises(SimError, match="name"):
        export_plant(plant, tmp_path / "x.glb", name="my rose")
    for out in ("rose.ply", "b/rose.obj", "file/sub/rose.glb"):
        assert main(["plant", "export", "--seed", "3", "--season", "winter", "--out", str(tmp_path / out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err and "Traceback" not in err
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, no folder created, no temporary file


def test_cli_export_is_the_run_plant_named_by_its_seed(tmp_path, capsys) -> None:
    from rosebot.sim.seeds import run_seeds

    out = tmp_path / "a" / "rose.glb"
    assert main(["plant", "export", "--seed", "3", "--season", "winter", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["season"] == "winter" and summary["leaves"] == 0 and summary["name"] == "rose3"
    sk = PlantSkeleton.load(out.with_suffix(".json"))
    run = generate_plant(run_seeds(3).rng("plant"), season="winter")
    assert sk.to_dict() == run.to_dict()
    scene = trimesh.load(out, force="scene", process=False)
    assert {f"rose3_branch{i}" for i in run.ids} <= set(scene.geometry)
    assert all(n.startswith("rose3_") for n in scene.geometry)  # a second bush (rose4_...) cannot clash
    assert main(["plant", "export", "--seed", "3", "--out", str(tmp_path / "rose.stl")]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["plant", "export", "--season", "monsoon", "--out", str(tmp_path / "r.obj")]) == 2
    assert "season" in capsys.readouterr().err and not (tmp_path / "r.obj").exists()
