"""Export a rose bush as a mesh file for other tools: OBJ or GLB with one object per branch, or PLY, plus its JSON.

Every branch is its own object / mesh named ``branch<id>`` (the scene's geom name without the plant prefix),
coloured per vertex with the bark colour of the nearest centreline sample (young to old wood); leaves,
prickles, flowers and the crown follow as objects named as the scene's extras (``leaves0``, ``prickles``,
``flowers``, ``crown``, ...). PLY holds one mesh only, so there every face carries a ``branch_id`` property
(0: not a branch) beside the vertex colours. The skeleton (``PlantSkeleton.save``, ``rosebot.plant/2``) is
written beside the mesh with the same name and ``.json``. Vertices are in the plant frame (crown at the
origin, z up, metres).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.plant_skeleton import PlantSkeleton

__all__ = ["EXPORT_SUFFIXES", "export_plant", "plant_meshes"]

#: The mesh file types :func:`export_plant` writes.
EXPORT_SUFFIXES = (".obj", ".glb", ".ply")


def _rgba8(rgba) -> np.ndarray:
    return np.clip(np.rint(np.asarray(rgba, dtype=float) * 255.0), 0, 255).astype(np.uint8)


def plant_meshes(skeleton: PlantSkeleton) -> list[tuple[str, int, trimesh.Trimesh]]:
    """Return (name, branch id or 0, mesh with vertex colours) of every part of ``skeleton`` (plant frame, m)."""
    from scipy.spatial import cKDTree

    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    geo = plant_geometry(skeleton)
    by_id = {b.id: b for b in skeleton.branches}
    out = []
    for bm in geo.branches:
        b = by_id[bm.branch_id]
        v = np.asarray(bm.mesh.vertices)
        _, nearest = cKDTree(b.points).query(v)
        colours = np.column_stack([b.colours[nearest], np.ones(len(v))])
        mesh = trimesh.Trimesh(v, np.asarray(bm.mesh.faces), process=False,
                               vertex_colors=_rgba8(colours))
        out.append((f"branch{b.id}", int(b.id), mesh))
    for name, tm, rgba in geo.extras:
        mesh = trimesh.Trimesh(np.asarray(tm.vertices), np.asarray(tm.faces), process=False,
                               vertex_colors=np.tile(_rgba8(rgba), (len(tm.vertices), 1)))
        out.append((name, 0, mesh))
    return out


def export_plant(skeleton: PlantSkeleton, path: str | Path) -> list[Path]:
    """Return the paths written: the mesh at ``path`` (.obj, .glb or .ply) and the skeleton JSON beside it.

    OBJ also gets no material file: colours are per vertex. See the module doc for the layout.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in EXPORT_SUFFIXES:
        raise SimError(f"path {str(path)!r} must end in {' or '.join(EXPORT_SUFFIXES)}")
    parts = plant_meshes(skeleton)
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".ply":
        mesh = trimesh.util.concatenate([m for _, _, m in parts])
        mesh.face_attributes["branch_id"] = np.concatenate(
            [np.full(len(m.faces), bid, dtype=np.int32) for _, bid, m in parts])
        data = mesh.export(file_type="ply", encoding="binary")
    else:
        scene = trimesh.Scene()
        for name, _, m in parts:
            scene.add_geometry(m, geom_name=name, node_name=name)
        data = scene.export(file_type=suffix[1:], **({"include_texture": False} if suffix == ".obj" else {}))
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    json_path = path.with_suffix(".json")
    skeleton.save(json_path)
    return [path, json_path]
