"""``rosebot plant export``: OBJ / GLB / PLY with one group per branch, the skeleton JSON beside, round trips."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from rosebot.sim.cli import main
from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_export import export_plant
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_skeleton import PlantSkeleton


@pytest.fixture(scope="module")
def plant() -> PlantSkeleton:
    return generate_plant(np.random.default_rng(11), height=0.4, season="summer")


@pytest.mark.parametrize("suffix", [".obj", ".glb"])
def test_obj_and_glb_have_one_object_per_branch(tmp_path, plant, suffix) -> None:
    path = tmp_path / f"rose{suffix}"
    written = export_plant(plant, path)
    assert written == [path, path.with_suffix(".json")]
    kw = {"split_objects": True} if suffix == ".obj" else {}
    scene = trimesh.load(path, force="scene", process=False, **kw)
    names = set(scene.geometry)
    assert {f"branch{i}" for i in plant.ids} <= names
    assert any(n.startswith("leaves") for n in names) and "prickles" in names and "crown" in names
    b = next(x for x in plant.branches if x.state == "healthy" and np.ptp(x.ages) > 0.3)
    mesh = scene.geometry[f"branch{b.id}"]
    lo, hi = mesh.bounds
    assert np.all(b.points.min(axis=0) >= lo - 1e-6) and np.all(b.points.max(axis=0) <= hi + 1e-6)
    colours = np.asarray(mesh.visual.vertex_colors)[:, :3].astype(float)
    truth = np.rint(b.colours * 255)  # per-vertex bark colours, young to old wood, as the ground truth's
    assert {tuple(c) for c in colours} <= {tuple(c) for c in truth} and np.ptp(colours, axis=0).max() > 0
    back = PlantSkeleton.load(path.with_suffix(".json"))
    assert back.to_dict() == plant.to_dict()


def test_ply_faces_carry_the_branch_id(tmp_path, plant) -> None:
    path = tmp_path / "rose.ply"
    export_plant(plant, path)
    mesh = trimesh.load(path, process=False)
    ids = mesh.metadata["_ply_raw"]["face"]["data"]["branch_id"]
    assert set(np.unique(ids)) == set(plant.ids) | {0}  # 0: leaves, prickles, flowers, crown
    assert len(ids) == len(mesh.faces)
    assert PlantSkeleton.load(path.with_suffix(".json")).ids == plant.ids


def test_cli_export_is_the_run_plant_and_refuses_bad_input(tmp_path, capsys) -> None:
    from rosebot.sim.seeds import run_seeds

    out = tmp_path / "a" / "rose.glb"
    assert main(["plant", "export", "--seed", "3", "--season", "winter", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["season"] == "winter" and summary["leaves"] == 0 and out.is_file()
    sk = PlantSkeleton.load(out.with_suffix(".json"))
    run = generate_plant(run_seeds(3).rng("plant"), season="winter")
    assert sk.to_dict() == run.to_dict()
    assert main(["plant", "export", "--seed", "3", "--out", str(tmp_path / "rose.stl")]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["plant", "export", "--season", "monsoon", "--out", str(tmp_path / "r.obj")]) == 2
    assert "season" in capsys.readouterr().err and not (tmp_path / "r.obj").exists()
    with pytest.raises(SimError, match="path"):
        export_plant(sk, tmp_path / "rose.txt")
