"""Meshes of a rose bush for the scene: one closed, watertight tube per branch, plus leaves and flowers.

Each branch is a tube swept along its centreline (rotation-minimising frames, one ring of vertices per
skeleton sample with that sample's radius, both ends capped), with its prickles and dormant buds as small
closed cones in the same mesh, so segmentation labels them with the branch's id. Texture coordinates go
round the tube (mirrored, no seam) and along it in bark tiles. Leaves, blooms/hips and the crown knob are
closed "pillow" meshes returned as ``PlantGeometry.extras`` (label 0: not a branch).

All vertices are in the plant frame (crown at the origin, z up, metres).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import trimesh

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_skeleton import Branch, Flower, Leaf, PlantSkeleton
from rosebot.sim.world.scene import BranchMesh, PlantGeometry

__all__ = [
    "BARK_MATERIAL",
    "DEAD_BARK_MATERIAL",
    "branch_mesh",
    "plant_geometry",
    "triangle_count",
    "tube_mesh",
]

BARK_MATERIAL = "plant_bark"
DEAD_BARK_MATERIAL = "plant_bark_dead"
#: Bark texture tile length along a branch (m).
BARK_TILE = 0.04
_UP = np.array([0.0, 0.0, 1.0])


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perp(t: np.ndarray) -> np.ndarray:
    ref = _UP if abs(t[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = np.cross(t, ref)
    return n / np.linalg.norm(n)


def _frames(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return tangents, normals and binormals (N, 3) along a polyline (projection-transported frames)."""
    seg = _unit_rows(np.diff(points, axis=0))
    t = np.empty_like(points)
    t[0], t[-1] = seg[0], seg[-1]
    if len(points) > 2:
        mid = seg[:-1] + seg[1:]
        bad = np.linalg.norm(mid, axis=1) < 1e-9
        mid[bad] = seg[1:][bad]
        t[1:-1] = _unit_rows(mid)
    n = np.empty_like(points)
    n[0] = _perp(t[0])
    for i in range(1, len(points)):
        v = n[i - 1] - np.dot(n[i - 1], t[i]) * t[i]
        norm = np.linalg.norm(v)
        n[i] = v / norm if norm > 1e-9 else _perp(t[i])
    return t, n, np.cross(t, n)


def tube_mesh(points: np.ndarray, radii: np.ndarray, sides: int = 8,
              tile: float = BARK_TILE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (vertices (V, 3) m, faces (F, 3), uv (V, 2)) of a closed tube swept along ``points`` with ``radii``."""
    points = np.asarray(points, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
        raise SimError(f"points must have shape (N>=2, 3) (m), got {points.shape}")
    if radii.shape != (len(points),) or np.any(radii <= 0):
        raise SimError(f"radii must be {len(points)} positive values (m), got shape {radii.shape}")
    if not isinstance(sides, (int, np.integer)) or sides < 3:
        raise SimError(f"sides must be an integer >= 3, got {sides!r}")
    n_pts, S = len(points), int(sides)
    t, n, b = _frames(points)
    theta = 2 * np.pi * np.arange(S) / S
    ring = np.cos(theta)[None, :, None] * n[:, None, :] + np.sin(theta)[None, :, None] * b[:, None, :]
    verts = (points[:, None, :] + radii[:, None, None] * ring).reshape(-1, 3)
    base_c, tip_c = n_pts * S, n_pts * S + 1
    verts = np.vstack([verts, points[0], points[-1]])
    i = np.arange(n_pts - 1)[:, None]
    j = np.arange(S)[None, :]
    a = i * S + j
    bb = i * S + (j + 1) % S
    c = (i + 1) * S + j
    d = (i + 1) * S + (j + 1) % S
    side = np.concatenate([np.stack([a, bb, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    jj = np.arange(S)
    base = np.stack([np.full(S, base_c), (jj + 1) % S, jj], axis=1)
    last = (n_pts - 1) * S
    tip = np.stack([np.full(S, tip_c), last + jj, last + (jj + 1) % S], axis=1)
    faces = np.concatenate([side, base, tip]).astype(np.int64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    u = 2.0 * np.minimum(jj, S - jj) / S  # mirrored round the tube: no seam
    uv = np.column_stack([np.tile(u, n_pts), np.repeat(arc / tile, S)])
    uv = np.vstack([uv, [0.5, 0.0], [0.5, arc[-1] / tile]])
    return verts, faces, uv


def _cones(bases: np.ndarray, dirs: np.ndarray, heights: np.ndarray, radii: np.ndarray, sides: int = 4
           ) -> tuple[np.ndarray, np.ndarray]:
    """Return vertices and faces of closed cones (base centre, axis, height, base radius), all in one array."""
    m = len(bases)
    if m == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    verts, faces = [], []
    theta = 2 * np.pi * np.arange(sides) / sides
    for k in range(m):
        d = dirs[k] / np.linalg.norm(dirs[k])
        p = _perp(d)
        q = np.cross(d, p)
        ring = bases[k] + radii[k] * (np.cos(theta)[:, None] * p + np.sin(theta)[:, None] * q)
        off = k * (sides + 2)
        verts.append(np.vstack([ring, bases[k] + heights[k] * d, bases[k]]))
        jj = np.arange(sides)
        apex, centre = off + sides, off + sides + 1
        faces.append(np.stack([off + jj, off + (jj + 1) % sides, np.full(sides, apex)], 1))
        faces.append(np.stack([np.full(sides, centre), off + (jj + 1) % sides, off + jj], 1))
    return np.vstack(verts), np.vstack(faces).astype(np.int64)


def _sides_for(radius: float) -> int:
    return int(np.clip(round(2 * np.pi * radius / 0.0025), 6, 12))


def branch_mesh(branch: Branch, thorn_density: float = 0.0, rng: np.random.Generator | None = None
                ) -> trimesh.Trimesh:
    """Return the closed mesh (plant frame, m, with bark uv) of ``branch``: tube, prickles and buds."""
    verts, faces, uv = tube_mesh(branch.points, branch.radii, sides=_sides_for(float(np.mean(branch.radii))))
    bases, dirs, hs, rs = [], [], [], []
    if thorn_density > 0 and rng is not None:
        count = int(rng.poisson(thorn_density * branch.length))
        for s in np.sort(rng.uniform(0.02, max(0.021, branch.length - 0.01), size=count)):
            p, r = branch.point_at(s)
            if r < 0.0015:
                continue
            t = branch.tangent_at(s)
            n = _perp(t)
            phi = rng.uniform(0, 2 * np.pi)
            radial = np.cos(phi) * n + np.sin(phi) * np.cross(t, n)
            h = float(np.clip(1.2 * r, 0.002, 0.006))
            bases.append(p + 0.8 * r * radial)
            dirs.append(radial - 0.5 * t)  # prickles hook back toward the base
            hs.append(h + 0.2 * r)
            rs.append(0.4 * h)
    for bud in branch.buds:
        p, r = branch.point_at(bud.s)
        bases.append(bud.position - 0.4 * r * (bud.position - p) / max(np.linalg.norm(bud.position - p), 1e-9))
        dirs.append(bud.direction)
        hs.append(0.0035 + 0.4 * r)
        rs.append(0.0016)
    cv, cf = _cones(np.asarray(bases).reshape(-1, 3), np.asarray(dirs).reshape(-1, 3), np.asarray(hs),
                    np.asarray(rs))
    all_v = np.vstack([verts, cv])
    all_f = np.vstack([faces, cf + len(verts)])
    all_uv = np.vstack([uv, np.zeros((len(cv), 2))])
    mesh = trimesh.Trimesh(all_v, all_f, process=False,
                           visual=trimesh.visual.TextureVisuals(uv=all_uv))
    return mesh


def _pillow(outline: np.ndarray, normal: np.ndarray, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """Return a closed lens-shaped mesh over a planar ``outline`` (K, 3), bulging ``thickness`` each side."""
    k = len(outline)
    c = outline.mean(axis=0)
    verts = np.vstack([outline, c + thickness * normal, c - thickness * normal])
    jj = np.arange(k)
    top = np.stack([np.full(k, k), jj, (jj + 1) % k], 1)
    bot = np.stack([np.full(k, k + 1), (jj + 1) % k, jj], 1)
    faces = np.vstack([top, bot])
    # Orient so that the top fan faces +normal.
    e1 = verts[faces[0, 1]] - verts[faces[0, 0]]
    e2 = verts[faces[0, 2]] - verts[faces[0, 0]]
    if np.dot(np.cross(e1, e2), normal) < 0:
        faces = faces[:, [0, 2, 1]]
    return verts, faces


def _ellipse(centre: np.ndarray, major: np.ndarray, minor: np.ndarray, a: float, b: float, k: int = 8,
             cup: float = 0.0, normal: np.ndarray | None = None) -> np.ndarray:
    th = 2 * np.pi * np.arange(k) / k
    pts = centre + a * np.cos(th)[:, None] * major + b * np.sin(th)[:, None] * minor
    if cup and normal is not None:
        pts = pts + cup * (np.cos(th) ** 2)[:, None] * normal
    return pts


class _MeshBuilder:
    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.n = 0

    def add(self, v: np.ndarray, f: np.ndarray) -> None:
        self.v.append(v)
        self.f.append(f + self.n)
        self.n += len(v)

    def mesh(self) -> trimesh.Trimesh | None:
        if not self.v:
            return None
        return trimesh.Trimesh(np.vstack(self.v), np.vstack(self.f), process=False)


def _leaf_into(builder: _MeshBuilder, leaf: Leaf) -> None:
    axis = leaf.axis
    normal = leaf.normal - np.dot(leaf.normal, axis) * axis
    normal = normal / np.linalg.norm(normal) if np.linalg.norm(normal) > 1e-6 else _perp(axis)
    side = np.cross(normal, axis)
    L = leaf.length
    size = 0.34 * L
    pairs = (leaf.leaflets - 1) // 2
    for k in range(pairs):
        f = 0.3 + 0.5 * k / max(pairs, 1)
        root = leaf.position + f * L * axis
        for sgn in (-1.0, 1.0):
            d = np.cos(np.deg2rad(55)) * axis + sgn * np.sin(np.deg2rad(55)) * side
            d = d / np.linalg.norm(d)
            droop = normal * (-0.25)
            major = (d + droop) / np.linalg.norm(d + droop)
            minor = np.cross(normal, major)
            minor = minor / np.linalg.norm(minor)
            nrm = np.cross(major, minor)
            sz = size * (0.8 + 0.2 * k / max(pairs, 1))
            out = _ellipse(root + 0.5 * sz * major, major, minor, 0.5 * sz, 0.27 * sz, cup=0.1 * sz, normal=nrm)
            builder.add(*_pillow(out, nrm, 0.0006))
    tip_root = leaf.position + 0.8 * L * axis
    minor = side
    out = _ellipse(tip_root + 0.5 * size * axis, axis, minor, 0.5 * size, 0.28 * size, cup=0.1 * size,
                   normal=normal)
    builder.add(*_pillow(out, normal, 0.0006))
    # The rachis: a thin 3-sided tube from the stem to the terminal leaflet.
    v, f, _ = tube_mesh(np.array([leaf.position, tip_root]), np.array([0.0008, 0.0006]), sides=3)
    builder.add(v, f)


def _flower_into(petals: _MeshBuilder, centres: _MeshBuilder, fl: Flower) -> None:
    axis = fl.axis
    p = _perp(axis)
    q = np.cross(axis, p)
    R = fl.radius
    if fl.kind == "hip":
        sph = trimesh.creation.icosphere(subdivisions=1)
        v = np.asarray(sph.vertices)
        v = v[:, 0:1] * p * R + v[:, 1:2] * q * R + v[:, 2:3] * axis * 1.4 * R
        petals.add(fl.position + 1.2 * R * axis + v, np.asarray(sph.faces))
        return
    # Three whorls of petals, inner ones upright (cupped), outer ones open.
    for w, (n_pet, rad, open_deg, size) in enumerate(((5, 0.25, 20, 0.45), (5, 0.5, 45, 0.6), (7, 0.75, 70, 0.7))):
        for k in range(n_pet):
            ang = 2 * np.pi * k / n_pet + 0.6 * w
            radial = np.cos(ang) * p + np.sin(ang) * q
            tang = np.cross(axis, radial)
            o = np.deg2rad(open_deg)
            major = np.cos(o) * axis + np.sin(o) * radial
            nrm = np.cross(tang, major)
            centre = fl.position + (0.35 * R) * axis + rad * R * 0.5 * radial + 0.5 * size * R * major
            out = _ellipse(centre, major, tang, 0.5 * size * R, 0.42 * size * R, cup=0.08 * R, normal=-nrm)
            petals.add(*_pillow(out, nrm, 0.0008))
    sph = trimesh.creation.icosphere(subdivisions=1)
    v = np.asarray(sph.vertices) * 0.18 * R
    centres.add(fl.position + 0.45 * R * axis + v, np.asarray(sph.faces))


def plant_geometry(skeleton: PlantSkeleton, position: Iterable[float] = (0.55, 0.0, 0.0), yaw: float = 0.0,
                   leaves: bool = True, flowers: bool = True, thorns: bool = True,
                   crown: bool = True) -> PlantGeometry:
    """Return the PlantGeometry of ``skeleton`` (meshes in the plant frame, m) to place at ``position`` (m)."""
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    seed = int(skeleton.params.get("mesh_seed", 0))
    density = float(skeleton.params.get("thorn_density", 0.0)) if thorns else 0.0
    meshes = []
    for b in skeleton.branches:
        rng = np.random.default_rng([seed, int(b.id)])
        mesh = branch_mesh(b, thorn_density=density, rng=rng)
        material = DEAD_BARK_MATERIAL if b.state in ("dead", "dry") else BARK_MATERIAL
        meshes.append(BranchMesh(branch_id=b.id, mesh=mesh, rgba=b.rgba, material=material))
    extras: list[tuple[str, trimesh.Trimesh, tuple[float, float, float, float]]] = []
    if leaves and skeleton.leaves:
        groups: dict[tuple, _MeshBuilder] = {}
        for lf in skeleton.leaves:
            _leaf_into(groups.setdefault(tuple(lf.rgba), _MeshBuilder()), lf)
        for k, (rgba, builder) in enumerate(sorted(groups.items())):
            m = builder.mesh()
            if m is not None:
                extras.append((f"leaves{k}", m, rgba))  # type: ignore[arg-type]
    if flowers and skeleton.flowers:
        petals, centres = _MeshBuilder(), _MeshBuilder()
        for fl in skeleton.flowers:
            _flower_into(petals, centres, fl)
        if (m := petals.mesh()) is not None:
            extras.append(("flowers", m, tuple(skeleton.flowers[0].rgba)))
        if (m := centres.mesh()) is not None:
            extras.append(("flower_centres", m, (0.85, 0.7, 0.2, 1.0)))
    if crown and any(b.parent == 0 for b in skeleton.branches):
        sph = trimesh.creation.icosphere(subdivisions=2)
        v = np.asarray(sph.vertices) * [0.035, 0.035, 0.025] + [0.0, 0.0, 0.012]
        extras.append(("crown", trimesh.Trimesh(v, np.asarray(sph.faces), process=False), (0.28, 0.22, 0.14, 1.0)))
    return PlantGeometry(branches=meshes, position=tuple(float(x) for x in position), yaw=float(yaw),
                         extras=extras)


def triangle_count(geometry: PlantGeometry) -> int:
    """Return the number of triangles of a PlantGeometry (branches and extras)."""
    return int(sum(len(b.mesh.faces) for b in geometry.branches) + sum(len(m.faces) for _, m, _ in geometry.extras))
