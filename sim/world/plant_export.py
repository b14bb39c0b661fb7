"""Export a rose bush for other tools: GLB (y-up, PBR materials), OBJ with its .mtl, or PLY, plus its JSON.

Every part is named after the plant (``name``, ``rose<seed>`` from the CLI) so that two bushes imported into
one scene do not clash: each branch is its own object ``<name>_branch<id>`` (the scene's branch geom), and
what is not wood follows as the scene's extras ``<name>_leaves0``, ``<name>_prickles``, ``<name>_flowers``
(the petals), ``<name>_sepals``, ``<name>_crown``, ...

- **GLB** (glTF is y-up): the meshes hold plant-frame vertices (crown at the origin, z up, metres) under one
  root node ``<name>_plant_zup`` that turns them -90 deg about x into glTF's y-up, glTF (x, y, z) = plant
  (x, z, -y); its ``extras`` say so. Materials are PBR (``pbrMetallicRoughness``, not metallic): all wood
  shares ``<name>_bark``, a white base colour times the per-vertex bark colour (``COLOR_0``: the colour of the
  nearest centreline sample, young to old wood), and each extra has its own (``<name>_leaves0``,
  ``<name>_petals``, ``<name>_prickles``, ...). glTF colours are linear, so the sRGB-like colours the sim
  draws are linearised.
- **OBJ** (no vertex colours: ``v x y z r g b`` is not standard): written y-up like the GLB, vertex (x, z, -y)
  of the plant frame, since OBJ importers (Blender's by default) read y-up. One ``o`` / ``g`` group per
  part, each with its own material in ``FILE.mtl`` (``mtllib``, ``usemtl``): a branch's is
  ``<name>_bark<id>`` with its mean bark colour, an extra's has its name and colour.
- **PLY** holds one mesh only, in the plant frame (z up), with per-vertex colours and a ``branch_id`` on every
  face (0: not a branch).

The skeleton (``PlantSkeleton.save``, ``rosebot.plant/2``, plant frame) is written beside the mesh as
``FILE.json``. Every output path is checked before anything is written, and all files are written to temporary
names and then renamed, so a refused or failed export leaves nothing behind.
"""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh

from rosebot.sim.errors import SimError
from rosebot.sim.files import probe_writable
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.plant_skeleton import PlantSkeleton

__all__ = [
    "EXPORT_SUFFIXES",
    "PLANT_TO_YUP",
    "PlantPart",
    "export_paths",
    "export_plant",
    "plant_meshes",
    "srgb_to_linear",
]

#: The mesh file types :func:`export_plant` writes.
EXPORT_SUFFIXES = (".obj", ".glb", ".ply")
#: 4x4 rotation from the plant frame (z up) to glTF's / OBJ's y-up: -90 deg about x, (x, y, z) -> (x, z, -y).
PLANT_TO_YUP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
#: PBR roughness of each material (by the part name's stem); nothing in a rose bush is metallic.
_ROUGHNESS = {"bark": 0.85, "leaves": 0.55, "petals": 0.5, "flower_centres": 0.7, "sepals": 0.6,
              "sepals_dry": 0.8, "prickles": 0.5, "crown": 0.9}
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


class PlantPart(NamedTuple):
    """One exported object: its name, branch id (0: not wood), mesh (plant frame, m) and material."""

    name: str
    branch_id: int
    mesh: trimesh.Trimesh
    material: str
    rgba: tuple[float, float, float, float]


def _rgba8(rgba) -> np.ndarray:
    return np.clip(np.rint(np.asarray(rgba, dtype=float) * 255.0), 0, 255).astype(np.uint8)


def srgb_to_linear(c) -> np.ndarray:
    """Return sRGB colour components in [0, 1] as linear ones (the sRGB transfer curve), same shape."""
    c = np.asarray(c, dtype=float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise SimError(f"name must be letters, digits and _ starting with a letter (e.g. 'rose7'), got {name!r}")
    return name


def plant_meshes(skeleton: PlantSkeleton, name: str = "rose") -> list[PlantPart]:
    """Return every part of ``skeleton`` as a PlantPart: meshes in the plant frame (m) with vertex colours.

    A branch's vertices take the bark colour of the nearest centreline sample; an extra's all have its colour.
    Part names are ``<name>_branch<id>`` and ``<name>_<extra>`` (``flowers`` keeps its name, its material is
    ``<name>_petals``); all wood shares the material ``<name>_bark``.
    """
    from scipy.spatial import cKDTree

    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    _check_name(name)
    geo = plant_geometry(skeleton)
    by_id = {b.id: b for b in skeleton.branches}
    out = []
    for bm in geo.branches:
        b = by_id[bm.branch_id]
        v = np.asarray(bm.mesh.vertices)
        _, nearest = cKDTree(b.points).query(v)
        colours = np.column_stack([b.colours[nearest], np.ones(len(v))])
        mesh = trimesh.Trimesh(v, np.asarray(bm.mesh.faces), process=False, vertex_colors=_rgba8(colours))
        mean = tuple(float(x) for x in colours.mean(axis=0))
        out.append(PlantPart(f"{name}_branch{b.id}", int(b.id), mesh, f"{name}_bark", mean))
    for extra, tm, rgba in geo.extras:
        mesh = trimesh.Trimesh(np.asarray(tm.vertices), np.asarray(tm.faces), process=False,
                               vertex_colors=np.tile(_rgba8(rgba), (len(tm.vertices), 1)))
        material = "petals" if extra == "flowers" else extra
        out.append(PlantPart(f"{name}_{extra}", 0, mesh, f"{name}_{material}", tuple(float(x) for x in rgba)))
    return out


def _roughness(material: str, name: str) -> float:
    stem = material[len(name) + 1:]
    return _ROUGHNESS.get(stem, _ROUGHNESS.get(stem.rstrip("0123456789"), 0.7))


def export_paths(path: str | Path, option: str = "path") -> list[Path]:
    """Return the files an export to ``path`` writes (the mesh, the OBJ's .mtl, the skeleton .json), all checked.

    Raises SimError naming ``option`` when the suffix is not one of EXPORT_SUFFIXES, or when any of the files
    is a folder or its folder cannot be created or written. Creates nothing.
    """
    if isinstance(path, str) and not path.strip():
        raise SimError(f"{option} is empty; give a file name ending in {' or '.join(EXPORT_SUFFIXES)}")
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in EXPORT_SUFFIXES:
        raise SimError(f"{option} {str(p)!r} must end in {' or '.join(EXPORT_SUFFIXES)}")
    paths = [p] + ([p.with_suffix(".mtl")] if suffix == ".obj" else []) + [p.with_suffix(".json")]
    for f in paths:
        what = "" if f == p else f": the {f.suffix[1:]} file written beside it, {str(f)!r},"
        if f.is_dir():
            raise SimError(f"{option} {str(p)!r}{what} is a folder; expected a file name")
    folder = p.parent
    existing = next((a for a in (folder, *folder.parents) if a.exists()), Path("."))
    if not existing.is_dir():
        raise SimError(f"{option} {str(p)!r}: {str(existing)!r} is a file, not a folder")
    probe_writable(existing, option, p)
    return paths


def _write_all(writers: list[tuple[Path, Callable[[Path], None]]]) -> None:
    """Write every file under a temporary name beside it, then rename them all; on failure remove the temporaries."""
    temps: list[tuple[Path, Path]] = []
    current = writers[0][0]
    try:
        for current, write in writers:
            current.parent.mkdir(parents=True, exist_ok=True)
            tmp = current.with_name(f".{current.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
            temps.append((tmp, current))
            write(tmp)
        for tmp, current in temps:
            os.replace(tmp, current)
    except OSError as e:
        raise SimError(f"cannot write {str(current)!r}: {e.strerror or e}") from None
    finally:
        for tmp, _ in temps:
            tmp.unlink(missing_ok=True)


def _bytes_writer(data: bytes) -> Callable[[Path], None]:
    def write(tmp: Path) -> None:
        with open(tmp, "xb") as fh:
            fh.write(data)
    return write


def _glb(parts: list[PlantPart], name: str) -> bytes:
    """Return the GLB of ``parts``: y-up root node over plant-frame meshes, PBR materials, COLOR_0 (linear)."""
    from trimesh.visual.material import PBRMaterial

    root = f"{name}_plant_zup"
    scene = trimesh.Scene()
    scene.graph.update(frame_from=scene.graph.base_frame, frame_to=root, matrix=PLANT_TO_YUP)
    materials: dict[str, PBRMaterial] = {}
    for part in parts:
        if part.material not in materials:
            base = (1.0, 1.0, 1.0, 1.0) if part.branch_id else (*srgb_to_linear(part.rgba[:3]), part.rgba[3])
            materials[part.material] = PBRMaterial(
                name=part.material, baseColorFactor=_rgba8(base), metallicFactor=0.0,
                roughnessFactor=_roughness(part.material, name), alphaMode="BLEND" if base[3] < 1 else "OPAQUE")
        mesh = trimesh.Trimesh(part.mesh.vertices, part.mesh.faces, process=False,
                               visual=trimesh.visual.TextureVisuals(material=materials[part.material]))
        if part.branch_id:
            rgba = np.asarray(part.mesh.visual.vertex_colors, dtype=float) / 255.0
            rgba[:, :3] = srgb_to_linear(rgba[:, :3])
            mesh.visual.vertex_attributes["color"] = _rgba8(rgba)
        scene.add_geometry(mesh, geom_name=part.name, node_name=part.name, parent_node_name=root)

    def annotate(tree: dict) -> None:
        tree["asset"]["generator"] = "rosebot plant export (trimesh)"
        for node in tree["nodes"]:
            if node.get("name") == root:
                node["extras"] = {
                    "plant": name, "up_axis_of_children": "+z", "units": "m",
                    "frame": "children are in the plant frame: crown at the origin, z up, metres",
                    "transform": "rotation -90 deg about x into glTF y-up: glTF (x, y, z) = plant (x, z, -y)"}

    return scene.export(file_type="glb", include_normals=True, tree_postprocessor=annotate)


def _obj(parts: list[PlantPart], name: str, mtl_name: str) -> tuple[bytes, bytes]:
    """Return the OBJ and MTL of ``parts``: y-up vertices (x, z, -y of the plant frame), one o/g group each."""
    rot = PLANT_TO_YUP[:3, :3]
    obj = [f"# rosebot plant export: {name}, {sum(p.branch_id > 0 for p in parts)} branches, metres",
           "# y up: (x, y, z) = (x, z, -y) of the plant frame (crown at the origin, z up)",
           f"mtllib {mtl_name}"]
    mtl = [f"# rosebot plant export: {name}; Kd is the colour as the sim draws it (sRGB), Pr/Pm PBR roughness"]
    base = 1
    for part in parts:
        material = f"{name}_bark{part.branch_id}" if part.branch_id else part.material
        r, g, b, a = part.rgba
        mtl += [f"newmtl {material}", f"Kd {r:.4f} {g:.4f} {b:.4f}", "Ka 0 0 0", "Ks 0.04 0.04 0.04", "Ns 20",
                f"d {a:.4f}", "illum 2", f"Pr {_roughness(part.material, name):.2f}", "Pm 0", ""]
        v = np.asarray(part.mesh.vertices) @ rot.T
        n = np.asarray(part.mesh.vertex_normals) @ rot.T
        f = np.asarray(part.mesh.faces) + base
        obj += [f"o {part.name}", f"g {part.name}", f"usemtl {material}"]
        obj.append("\n".join(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v.tolist()))
        obj.append("\n".join(f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in n.tolist()))
        obj.append("\n".join(f"f {i}//{i} {j}//{j} {k}//{k}" for i, j, k in f.tolist()))
        base += len(v)
    return ("\n".join(obj) + "\n").encode(), ("\n".join(mtl) + "\n").encode()


def _ply(parts: list[PlantPart], name: str) -> bytes:
    """Return the binary PLY of ``parts`` as one mesh (plant frame) with vertex colours and face branch_id."""
    mesh = trimesh.util.concatenate([p.mesh for p in parts])
    mesh.face_attributes["branch_id"] = np.concatenate(
        [np.full(len(p.mesh.faces), p.branch_id, dtype=np.int32) for p in parts])
    data = mesh.export(file_type="ply", encoding="binary")
    head, sep, body = data.partition(b"\n")  # "ply"; the format line follows, then the comments
    fmt, sep2, rest = body.partition(b"\n")
    note = f"comment rosebot {name}: plant frame, crown at the origin, z up, metres; face branch_id 0: not wood"
    return head + sep + fmt + sep2 + note.encode() + b"\n" + rest


def export_plant(skeleton: PlantSkeleton, path: str | Path, name: str = "rose") -> list[Path]:
    """Return the paths written: the mesh at ``path`` (.obj with its .mtl, .glb or .ply) and the skeleton JSON.

    ``name`` prefixes every object and material (the CLI passes ``rose<seed>``). Every path is checked first
    (:func:`export_paths`); nothing is written if one cannot be. See the module doc for each format's layout.
    """
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    _check_name(name)
    paths = export_paths(path)
    mesh_path, json_path = paths[0], paths[-1]
    parts = plant_meshes(skeleton, name)
    suffix = mesh_path.suffix.lower()
    writers: list[tuple[Path, Callable[[Path], None]]] = []
    if suffix == ".glb":
        writers.append((mesh_path, _bytes_writer(_glb(parts, name))))
    elif suffix == ".obj":
        obj, mtl = _obj(parts, name, paths[1].name)
        writers += [(mesh_path, _bytes_writer(obj)), (paths[1], _bytes_writer(mtl))]
    else:
        writers.append((mesh_path, _bytes_writer(_ply(parts, name))))
    writers.append((json_path, skeleton.save))
    _write_all(writers)
    return paths
