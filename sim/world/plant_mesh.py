"""Meshes of a rose bush for the scene: one closed, watertight tube per branch, plus leaves, prickles, flowers.

Each branch is a tube swept along its centreline (rotation-minimising frames, one ring of vertices per
skeleton sample with that sample's radius, both ends capped: a flat cap is a pruning cut), with its dormant
buds as small closed cones in the same mesh, so segmentation labels every piece of wood (stubs and dieback
tips included: they are branches) with its branch's id. A generated branch (one with ``ages``) takes its
colour from the bark atlas (:mod:`rosebot.sim.world.bark`): round the tube in its palette's column, along it
by wood age, so its colour runs from young to old wood; other branches tile the plain bark textures.

Everything that is not wood is ``PlantGeometry.extras`` (segmentation label 0): compound leaves (5-7 serrated
leaflets on a rachis, with stipules), prickles (hooked cones on the bark, curving down toward the branch's
base, coloured unlike the bark), blooms (20-40 cupped petals in a spiral, sepals), buds and hips, and the
knobbly graft union at the crown. Every extra is a closed mesh. Meshes are built with numpy for all parts at
once; randomness comes from the skeleton's ``mesh_seed`` only.

All vertices are in the plant frame (crown at the origin, z up, metres).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import trimesh

from rosebot.sim.errors import SimError
from rosebot.sim.world.bark import ATLAS_COLUMNS, ATLAS_GAIN, YOUNG_COLOURS, column_of
from rosebot.sim.world.plant_skeleton import DETACHED, Branch, PlantSkeleton
from rosebot.sim.world.scene import BranchMesh, PlantGeometry

__all__ = [
    "ATLAS_MATERIAL",
    "BARK_MATERIAL",
    "DEAD_BARK_MATERIAL",
    "branch_mesh",
    "plant_geometry",
    "plant_prickles",
    "triangle_count",
    "tube_mesh",
]

BARK_MATERIAL = "plant_bark"
DEAD_BARK_MATERIAL = "plant_bark_dead"
#: Material of generated branches: the bark atlas (colour gradient young to old wood, lenticels, fissures).
ATLAS_MATERIAL = "plant_bark_atlas"
#: Bark texture tile length along a branch (m).
BARK_TILE = 0.04
_UP = np.array([0.0, 0.0, 1.0])
#: Prickle colours (a bush has one): red-brown young prickles, tan, dark brown, brick red.
_PRICKLE_COLOURS = ((0.45, 0.16, 0.10, 1.0), (0.58, 0.44, 0.28, 1.0), (0.30, 0.19, 0.12, 1.0), (0.62, 0.30, 0.18, 1.0))
_SEPAL_GREEN = (0.16, 0.30, 0.09, 1.0)
_SEPAL_DRY = (0.30, 0.20, 0.12, 1.0)
_STAMENS = (0.85, 0.70, 0.20, 1.0)
_CROWN = (0.30, 0.25, 0.17, 1.0)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perp(t: np.ndarray) -> np.ndarray:
    ref = _UP if abs(t[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = np.cross(t, ref)
    return n / np.linalg.norm(n)


def _perp_rows(t: np.ndarray) -> np.ndarray:
    """Return a unit vector perpendicular to every row of ``t`` (M, 3)."""
    ref = np.where(np.abs(t[:, 2:3]) < 0.9, _UP, np.array([1.0, 0.0, 0.0]))
    return _unit_rows(np.cross(t, ref))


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


def tube_mesh(points: np.ndarray, radii: np.ndarray, sides: int = 8, tile: float = BARK_TILE,
              v: np.ndarray | None = None, u_range: tuple[float, float] = (0.0, 1.0)
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (vertices (V, 3) m, faces (F, 3), uv (V, 2)) of a closed tube swept along ``points`` with ``radii``.

    Texture u goes round the tube (mirrored, no seam) over ``u_range``; v is ``v`` per point when given, else
    the arc length in ``tile`` lengths.
    """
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
    if v is None:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        v = arc / tile
    v = np.asarray(v, dtype=np.float64)
    u0, u1 = u_range
    u = u0 + (u1 - u0) * 2.0 * np.minimum(jj, S - jj) / S  # mirrored round the tube: no seam
    uv = np.column_stack([np.tile(u, n_pts), np.repeat(v, S)])
    uv = np.vstack([uv, [0.5 * (u0 + u1), v[0]], [0.5 * (u0 + u1), v[-1]]])
    return verts, faces, uv


def _cones(bases: np.ndarray, dirs: np.ndarray, heights: np.ndarray, radii: np.ndarray, sides: int = 4
           ) -> tuple[np.ndarray, np.ndarray]:
    """Return vertices and faces of closed cones (base centre, axis, height, base radius), all in one array."""
    m = len(bases)
    if m == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    d = _unit_rows(dirs)
    p = _perp_rows(d)
    q = np.cross(d, p)
    theta = 2 * np.pi * np.arange(sides) / sides
    ring = bases[:, None] + radii[:, None, None] * (np.cos(theta)[None, :, None] * p[:, None]
                                                     + np.sin(theta)[None, :, None] * q[:, None])
    verts = np.concatenate([ring, (bases + heights[:, None] * d)[:, None], bases[:, None]], axis=1).reshape(-1, 3)
    jj = np.arange(sides)
    one = np.concatenate([np.stack([jj, (jj + 1) % sides, np.full(sides, sides)], 1),
                          np.stack([np.full(sides, sides + 1), (jj + 1) % sides, jj], 1)])
    faces = (one[None] + (sides + 2) * np.arange(m)[:, None, None]).reshape(-1, 3)
    return verts, faces.astype(np.int64)


def _sides_for(radius: float) -> int:
    """Return the tube's sides for a mean radius (m): ~3 mm of bark a side, 5 to 10 sides."""
    return int(np.clip(round(2 * np.pi * radius / 0.003), 5, 10))


def _atlas_u(column: int) -> tuple[float, float]:
    """Return the u range round a tube in atlas ``column``: its middle half (mipmaps stay inside the column)."""
    return (column + 0.25) / ATLAS_COLUMNS, (column + 0.75) / ATLAS_COLUMNS


def _column_of_branch(branch: Branch) -> int:
    """Return the atlas column whose young colour matches the branch's (its state's palette)."""
    if branch.state != "healthy":
        return column_of(branch.state)
    rgb = np.asarray(branch.rgba[:3])
    cands = [column_of("healthy", k) for k in range(ATLAS_COLUMNS - 2)]
    chroma = [np.linalg.norm(rgb / rgb.sum() - np.asarray(YOUNG_COLOURS[c]) / sum(YOUNG_COLOURS[c])) for c in cands]
    return cands[int(np.argmin(chroma))]


def _branch_tint(branch: Branch, column: int) -> tuple[float, float, float, float]:
    """Return the geom tint that turns the atlas column's colour into the branch's (its brightness / ATLAS_GAIN)."""
    young = np.asarray(YOUNG_COLOURS[column])
    f = float(np.clip(np.dot(branch.rgba[:3], young) / np.dot(young, young), 0.3, 1.4))
    g = float(np.clip(f / ATLAS_GAIN, 0.0, 1.0))
    return (g, g, g, 1.0)


def branch_mesh(branch: Branch, thorn_density: float = 0.0, rng: np.random.Generator | None = None
                ) -> trimesh.Trimesh:
    """Return the closed mesh (plant frame, m, with uv) of ``branch``: its tube and dormant buds.

    A branch with ``ages`` maps its uv into the bark atlas (see the module doc). Prickles are no longer part
    of the branch (they are label 0: :func:`plant_geometry` draws them as an extra); ``thorn_density`` and
    ``rng`` are accepted for compatibility and unused.
    """
    return _branch_mesh(branch, coarse=False)


def _branch_mesh(branch: Branch, coarse: bool) -> trimesh.Trimesh:
    """Return the branch's mesh; ``coarse``: 4 sides, a ring at every other sample, no buds (background bushes)."""
    sides = 4 if coarse else _sides_for(float(np.mean(branch.radii)))
    keep = np.arange(len(branch.points))
    if coarse and len(keep) > 3:
        keep = np.unique(np.concatenate([keep[::2], [len(keep) - 1]]))
    pts, radii = branch.points[keep], branch.radii[keep]
    if branch.ages is not None:
        column = _column_of_branch(branch)
        u_range = _atlas_u(column)
        verts, faces, uv = tube_mesh(pts, radii, sides=sides, v=0.004 + 0.992 * branch.ages[keep], u_range=u_range)
        bud_uv = (0.5 * sum(u_range), None)
    else:
        verts, faces, uv = tube_mesh(pts, radii, sides=sides)
        bud_uv = None
    if branch.buds and not coarse:
        arc = branch.arc_length
        s = np.array([u.s for u in branch.buds])
        centre = np.column_stack([np.interp(s, arc, branch.points[:, k]) for k in range(3)])
        r = np.interp(s, arc, branch.radii)
        pos = np.array([u.position for u in branch.buds])
        off = pos - centre
        off = off / np.maximum(np.linalg.norm(off, axis=1, keepdims=True), 1e-9)
        cv, cf = _cones(pos - 0.4 * r[:, None] * off, np.array([u.direction for u in branch.buds]),
                        0.0035 + 0.4 * r, np.full(len(s), 0.0016))
        if bud_uv is not None:
            a = np.repeat(0.004 + 0.992 * np.interp(s, arc, branch.ages), 6)
            cuv = np.column_stack([np.full(len(cv), bud_uv[0]), a])
        else:
            cuv = np.zeros((len(cv), 2))
        faces = np.vstack([faces, cf + len(verts)])
        verts = np.vstack([verts, cv])
        uv = np.vstack([uv, cuv])
    return trimesh.Trimesh(verts, faces, process=False, visual=trimesh.visual.TextureVisuals(uv=uv))


# -- generic closed shapes, many at once ------------------------------------------------------------------

def _pillows(centres: np.ndarray, major: np.ndarray, minor: np.ndarray, a: np.ndarray, b: np.ndarray,
             outline: np.ndarray, lift: np.ndarray, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """Return vertices and faces of closed lens-shaped blades: one per row, over a template ``outline``.

    ``outline`` (K, 2) are template (x, y) in [-1, 1]; a blade's outline point is ``centre + a x major + b y
    minor + lift_k nrm`` with ``lift`` (K,) in units of ``b`` and ``nrm = major x minor``; its two centre
    vertices sit ``thickness`` (m) either side, so the blade is closed and its top faces ``nrm``.
    """
    m, k = len(centres), len(outline)
    if m == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    nrm = _unit_rows(np.cross(major, minor))
    x, y = outline[:, 0], outline[:, 1]
    ring = (centres[:, None] + (a[:, None] * x[None])[..., None] * major[:, None]
            + (b[:, None] * y[None])[..., None] * minor[:, None] + (b[:, None] * lift[None])[..., None] * nrm[:, None])
    mid = centres + b[:, None] * float(np.mean(lift)) * nrm
    verts = np.concatenate([ring, (mid + thickness * nrm)[:, None], (mid - thickness * nrm)[:, None]], axis=1)
    jj = np.arange(k)
    one = np.concatenate([np.stack([np.full(k, k), jj, (jj + 1) % k], 1),
                          np.stack([np.full(k, k + 1), (jj + 1) % k, jj], 1)])
    faces = (one[None] + (k + 2) * np.arange(m)[:, None, None]).reshape(-1, 3)
    return verts.reshape(-1, 3), faces.astype(np.int64)


def _ellipsoids(centres: np.ndarray, axis: np.ndarray, radius: np.ndarray, elong: float, subdivisions: int = 1
                ) -> tuple[np.ndarray, np.ndarray]:
    """Return closed ellipsoids (radius across, ``elong`` x radius along ``axis``), all in one array."""
    m = len(centres)
    if m == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    sph = trimesh.creation.icosphere(subdivisions=subdivisions)
    v0, f0 = np.asarray(sph.vertices), np.asarray(sph.faces)
    ax = _unit_rows(axis)
    p = _perp_rows(ax)
    q = np.cross(ax, p)
    r = radius[:, None, None]
    verts = (centres[:, None] + r * (v0[None, :, 0:1] * p[:, None] + v0[None, :, 1:2] * q[:, None]
                                     + elong * v0[None, :, 2:3] * ax[:, None]))
    faces = (f0[None] + len(v0) * np.arange(m)[:, None, None]).reshape(-1, 3)
    return verts.reshape(-1, 3), faces.astype(np.int64)


def _tubes2(a: np.ndarray, b: np.ndarray, ra: float, rb: float, sides: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Return closed straight tubes from rows of ``a`` to rows of ``b`` (m), radii ``ra`` to ``rb``."""
    m = len(a)
    if m == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    t = _unit_rows(b - a)
    n = _perp_rows(t)
    w = np.cross(t, n)
    th = 2 * np.pi * np.arange(sides) / sides
    ring = np.cos(th)[None, :, None] * n[:, None] + np.sin(th)[None, :, None] * w[:, None]
    verts = np.concatenate([a[:, None] + ra * ring, b[:, None] + rb * ring, a[:, None], b[:, None]], axis=1)
    S = sides
    jj = np.arange(S)
    one = np.concatenate([np.stack([jj, (jj + 1) % S, S + (jj + 1) % S], 1),
                          np.stack([jj, S + (jj + 1) % S, S + jj], 1),
                          np.stack([np.full(S, 2 * S), (jj + 1) % S, jj], 1),
                          np.stack([np.full(S, 2 * S + 1), S + jj, S + (jj + 1) % S], 1)])
    faces = (one[None] + (2 * S + 2) * np.arange(m)[:, None, None]).reshape(-1, 3)
    return verts.reshape(-1, 3), faces.astype(np.int64)


class _MeshBuilder:
    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.n = 0

    def add(self, v: np.ndarray, f: np.ndarray) -> None:
        if len(f) == 0:
            return
        self.v.append(v)
        self.f.append(f + self.n)
        self.n += len(v)

    def mesh(self) -> trimesh.Trimesh | None:
        if not self.v:
            return None
        return trimesh.Trimesh(np.vstack(self.v), np.vstack(self.f), process=False)


def _outline(k: int, teeth: float, ovate: float) -> np.ndarray:
    """Return a leaflet / petal template outline (k, 2): tip at x = 1, base at x = -1, serrated by ``teeth``."""
    th = 2 * np.pi * np.arange(k) / k
    x, y = np.cos(th), np.sin(th) * (1.0 - ovate * np.cos(th))
    scale = np.where((np.arange(k) % 2 == 1), 1.0 - teeth, 1.0)
    scale[0] = scale[k // 2] = 1.0
    return np.column_stack([x * scale, y * scale])


_LEAFLET = _outline(8, 0.16, 0.15)  # ovate, serrated (teeth between the points)
_LEAFLET_LIFT = 0.2 * np.abs(_LEAFLET[:, 1])  # folded up along the midrib
_LEAFLET_COARSE = _outline(6, 0.0, 0.15)
_LEAFLET_COARSE_LIFT = 0.2 * np.abs(_LEAFLET_COARSE[:, 1])
_STIPULE = _outline(4, 0.0, 0.0)
_PETAL = _outline(6, 0.0, -0.25)  # obovate: widest toward the tip
_PETAL_LIFT = 0.8 * _PETAL[:, 1] ** 2  # cupped
_SEPAL = _outline(6, 0.0, 0.3)


# -- leaves -------------------------------------------------------------------------------------------------

def _leaves_into(builder: _MeshBuilder, leaves: list, coarse: bool = False) -> None:
    """Add compound leaves: rachis, stipules, pairs of leaflets (smaller toward the base) and a terminal one.

    ``coarse`` (background bushes): 6-point leaflets and no stipules.
    """
    P = np.array([lf.position for lf in leaves])
    A = np.array([lf.axis for lf in leaves])
    N = np.array([lf.normal for lf in leaves])
    N = N - np.einsum("ij,ij->i", N, A)[:, None] * A
    bad = np.linalg.norm(N, axis=1) < 1e-6
    N[bad] = _perp_rows(A[bad]) if bad.any() else N[bad]
    N = _unit_rows(N)
    S = np.cross(N, A)
    L = np.array([lf.length for lf in leaves])
    tip_root = P + 0.78 * L[:, None] * A
    builder.add(*_tubes2(P, tip_root, 0.0008, 0.0005))
    if not coarse:  # stipules: a narrow wing on either side of the petiole's base
        builder.add(*_pillows(P + 0.07 * L[:, None] * A, A, S, 0.07 * L, 0.024 * L, _STIPULE,
                              np.zeros(len(_STIPULE)), 0.0003))
    centres, major, a, b = [], [], [], []
    for i, lf in enumerate(leaves):
        pairs = (int(lf.leaflets) - 1) // 2
        size_t = 0.34 * L[i]
        d = A[i] - 0.1 * N[i]
        d /= np.linalg.norm(d)
        centres.append(tip_root[i] + 0.5 * size_t * d)
        major.append(d)
        a.append(0.5 * size_t)
        b.append(0.3 * size_t)
        for k in range(pairs):
            f = 0.28 + 0.42 * k / max(pairs - 1, 1) if pairs > 1 else 0.5
            size = size_t * (0.65 + 0.3 * k / max(pairs - 1, 1))
            root = P[i] + f * L[i] * A[i]
            for sgn in (-1.0, 1.0):
                dd = 0.5 * A[i] + sgn * 0.866 * S[i] - 0.25 * N[i]
                dd /= np.linalg.norm(dd)
                centres.append(root + 0.5 * size * dd)
                major.append(dd)
                a.append(0.5 * size)
                b.append(0.3 * size)
    major_a = np.array(major)
    nrm = np.repeat(N, [1 + 2 * ((int(lf.leaflets) - 1) // 2) for lf in leaves], axis=0)
    minor_a = _unit_rows(np.cross(nrm, major_a))
    outline, lift = (_LEAFLET_COARSE, _LEAFLET_COARSE_LIFT) if coarse else (_LEAFLET, _LEAFLET_LIFT)
    builder.add(*_pillows(np.array(centres), major_a, minor_a, np.array(a), np.array(b), outline, lift, 0.0004))


# -- prickles -----------------------------------------------------------------------------------------------

def plant_prickles(skeleton: PlantSkeleton) -> dict[str, np.ndarray]:
    """Return the bush's prickles: ``branch_id``, ``s`` (m), ``azimuth`` (rad) and ``length`` (m), one row each.

    Drawn from the skeleton's ``mesh_seed`` and ``thorn_density`` (prickles per metre of wood), per branch in
    arc length from its original base, so a cut branch keeps the prickles below the cut (a detached piece
    shifts by its ``cut_s``). None on wood thinner than 1.2 mm; 3-8 mm long, shorter on thin wood.
    """
    seed = int(skeleton.params.get("mesh_seed", 0))
    density = float(skeleton.params.get("thorn_density", 0.0))
    cols = {"branch_id": [], "s": [], "azimuth": [], "length": []}
    if density <= 0:
        return {k: np.zeros(0) for k in cols}
    detached_from, cut_s = skeleton.params.get("detached_from"), float(skeleton.params.get("cut_s", 0.0))
    for b in skeleton.branches:
        offset = cut_s if (b.parent == DETACHED and b.id == detached_from) else 0.0
        total = b.length + offset
        rng = np.random.default_rng([seed, int(b.id), 7])
        n = int(rng.poisson(density * total * 1.5)) + 4
        s = np.cumsum(rng.exponential(1.0 / density, n)) + 0.01
        az = rng.uniform(0, 2 * np.pi, n)
        size = rng.uniform(0.003, 0.008, n)
        keep = (s > offset + 0.003) & (s < total - 0.004)
        s, az, size = s[keep] - offset, az[keep], size[keep]
        r = np.interp(s, b.arc_length, b.radii)
        thick = r >= 0.0012
        cols["branch_id"].append(np.full(int(thick.sum()), b.id))
        cols["s"].append(s[thick])
        cols["azimuth"].append(az[thick])
        cols["length"].append(np.minimum(size[thick], 1.5 * r[thick] + 0.002))
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in cols.items()}


def _prickles_into(builder: _MeshBuilder, skeleton: PlantSkeleton, pr: dict[str, np.ndarray]) -> None:
    """Add the prickles: flat-based hooked cones on the bark, the tip bent back toward the branch's base."""
    if len(pr["s"]) == 0:
        return
    by_id = {b.id: b for b in skeleton.branches}
    rows = []
    for bid in np.unique(pr["branch_id"]):
        b = by_id[int(bid)]
        sel = pr["branch_id"] == bid
        s = pr["s"][sel]
        arc = b.arc_length
        c = np.column_stack([np.interp(s, arc, b.points[:, k]) for k in range(3)])
        r = np.interp(s, arc, b.radii)
        seg = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(arc) - 2)
        t = _unit_rows(b.points[seg + 1] - b.points[seg])
        rows.append((c, r, t, pr["azimuth"][sel], pr["length"][sel]))
    c, r, t, az, ln = (np.concatenate(x) for x in zip(*rows, strict=True))
    n = _perp_rows(t)
    w0 = np.cross(t, n)
    e = np.cos(az)[:, None] * n + np.sin(az)[:, None] * w0  # radial: out of the bark
    w = np.cross(e, t)
    k = 4
    th = 2 * np.pi * np.arange(k) / k
    base = c + 0.9 * r[:, None] * e
    ring0 = base[:, None] + ln[:, None, None] * (0.42 * np.cos(th)[None, :, None] * t[:, None]
                                                 + 0.16 * np.sin(th)[None, :, None] * w[:, None])
    mid = base + ln[:, None] * (0.45 * e - 0.2 * t)
    ring1 = mid[:, None] + ln[:, None, None] * (0.16 * np.cos(th)[None, :, None] * t[:, None]
                                                + 0.07 * np.sin(th)[None, :, None] * w[:, None])
    apex = base + ln[:, None] * (0.85 * e - 0.5 * t)  # hooked down toward the base
    verts = np.concatenate([ring0, ring1, apex[:, None], base[:, None]], axis=1)
    jj = np.arange(k)
    one = np.concatenate([np.stack([jj, (jj + 1) % k, k + (jj + 1) % k], 1),
                          np.stack([jj, k + (jj + 1) % k, k + jj], 1),
                          np.stack([k + jj, k + (jj + 1) % k, np.full(k, 2 * k)], 1),
                          np.stack([np.full(k, 2 * k + 1), (jj + 1) % k, jj], 1)])
    faces = (one[None] + (2 * k + 2) * np.arange(len(c))[:, None, None]).reshape(-1, 3)
    builder.add(verts.reshape(-1, 3), faces.astype(np.int64))


# -- flowers ------------------------------------------------------------------------------------------------

def _flowers_into(petals: _MeshBuilder, centres: _MeshBuilder, sepals: _MeshBuilder, dry: _MeshBuilder,
                  flowers: list, seed: int) -> None:
    """Add blooms (a spiral of cupped petals opening outward, sepals below), buds (sepals wrap them) and hips."""
    for fl in flowers:
        rng = np.random.default_rng([seed, int(fl.branch_id), 11])
        axis = fl.axis
        p = _perp(axis)
        q = np.cross(axis, p)
        R = fl.radius
        five = 2 * np.pi * (np.arange(5) + rng.uniform(0, 1)) / 5
        u5 = np.cos(five)[:, None] * p + np.sin(five)[:, None] * q
        if fl.kind == "hip":
            petals.add(*_ellipsoids((fl.position + 1.2 * R * axis)[None], axis[None], np.array([R]), 1.35))
            o = np.deg2rad(35)
            maj = np.cos(o) * axis + np.sin(o) * u5
            dry.add(*_pillows(fl.position + 2.5 * R * axis + 0.2 * R * maj, maj, np.cross(axis, u5),
                              np.full(5, 0.3 * R), np.full(5, 0.07 * R), _SEPAL, np.zeros(len(_SEPAL)), 0.0003))
            continue
        if fl.kind == "bud":
            petals.add(*_ellipsoids((fl.position + 1.3 * R * axis)[None], axis[None], np.array([R]), 1.6))
            o = np.deg2rad(14)
            maj = np.cos(o) * axis + np.sin(o) * u5
            sepals.add(*_pillows(fl.position + 0.2 * R * axis + 0.95 * R * maj + 0.6 * R * u5, maj, np.cross(axis, u5),
                                 np.full(5, 1.0 * R), np.full(5, 0.28 * R), _SEPAL, np.zeros(len(_SEPAL)), 0.0003))
            continue
        n = max(int(fl.petals), 5)
        w = (np.arange(n) + 0.5) / n  # 0: innermost .. 1: outermost
        psi = np.arange(n) * np.deg2rad(137.5) + rng.uniform(0, 2 * np.pi)
        u = np.cos(psi)[:, None] * p + np.sin(psi)[:, None] * q
        o = np.deg2rad(8 + 72 * w ** 1.2 + rng.uniform(-5, 5, n))
        maj = np.cos(o)[:, None] * axis + np.sin(o)[:, None] * u
        tang = np.cross(axis, u)
        length = R * (0.45 + 0.5 * w)
        base = fl.position + 0.3 * R * axis + (R * (0.08 + 0.25 * w))[:, None] * u
        minor = np.where((np.einsum("ij,ij->i", np.cross(maj, tang), u) > 0)[:, None], -tang, tang)
        petals.add(*_pillows(base + 0.5 * length[:, None] * maj, maj, minor, 0.5 * length, 0.45 * length, _PETAL,
                             _PETAL_LIFT, 0.0004))
        o_s = np.deg2rad(105)
        maj_s = np.cos(o_s) * axis + np.sin(o_s) * u5
        sepals.add(*_pillows(fl.position + 0.25 * R * axis + 0.35 * R * maj_s, maj_s, np.cross(axis, u5),
                             np.full(5, 0.35 * R), np.full(5, 0.07 * R), _SEPAL, np.zeros(len(_SEPAL)), 0.0003))
        sepals.add(*_ellipsoids((fl.position + 0.18 * R * axis)[None], axis[None], np.array([0.2 * R]), 1.0, 0))
        centres.add(*_ellipsoids((fl.position + 0.42 * R * axis)[None], axis[None], np.array([0.14 * R]), 0.7, 0))


def _crown_knob(seed: int) -> trimesh.Trimesh:
    """Return the graft union: a knobbly swelling of the rootstock where the canes rise (plant frame, m)."""
    rng = np.random.default_rng([seed, 0, 9])
    sph = trimesh.creation.icosphere(subdivisions=2)
    v = np.asarray(sph.vertices)
    bumps = _unit_rows(rng.normal(size=(7, 3)) + [0.0, 0.0, 0.6])
    amp = rng.uniform(0.12, 0.35, 7)
    r = 1.0 + (amp[None] * np.exp(-np.sum((v[:, None] - bumps[None]) ** 2, axis=2) / 0.18)).sum(axis=1)
    size = rng.uniform(0.022, 0.032)
    v = v * r[:, None] * [size, size, 0.65 * size] + [0.0, 0.0, 0.3 * size]
    return trimesh.Trimesh(v, np.asarray(sph.faces), process=False)


def plant_geometry(skeleton: PlantSkeleton, position: Iterable[float] = (0.55, 0.0, 0.0), yaw: float = 0.0,
                   leaves: bool = True, flowers: bool = True, thorns: bool = True,
                   crown: bool = True, coarse: bool = False) -> PlantGeometry:
    """Return the PlantGeometry of ``skeleton`` (meshes in the plant frame, m) to place at ``position`` (m).

    ``coarse`` is the level of detail of a background bush (4-sided tubes with a ring at every other sample,
    no buds, 6-point leaflets without stipules): about a third of the triangles, which llvmpipe renders ~1.4 ms
    CPU per 1000 a stereo pair.
    """
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    seed = int(skeleton.params.get("mesh_seed", 0))
    meshes = []
    for b in skeleton.branches:
        mesh = _branch_mesh(b, coarse=bool(coarse))
        if b.ages is not None:
            meshes.append(BranchMesh(branch_id=b.id, mesh=mesh, rgba=_branch_tint(b, _column_of_branch(b)),
                                     material=ATLAS_MATERIAL))
        else:
            material = DEAD_BARK_MATERIAL if b.state in ("dead", "dry") else BARK_MATERIAL
            meshes.append(BranchMesh(branch_id=b.id, mesh=mesh, rgba=b.rgba, material=material))
    extras: list[tuple[str, trimesh.Trimesh, tuple[float, float, float, float]]] = []
    if leaves and skeleton.leaves:
        groups: dict[tuple, list] = {}
        for lf in skeleton.leaves:
            groups.setdefault(tuple(lf.rgba), []).append(lf)
        for k, (rgba, group) in enumerate(sorted(groups.items())):
            builder = _MeshBuilder()
            _leaves_into(builder, group, coarse=bool(coarse))
            if (m := builder.mesh()) is not None:
                extras.append((f"leaves{k}", m, rgba))  # type: ignore[arg-type]
    if thorns:
        builder = _MeshBuilder()
        _prickles_into(builder, skeleton, plant_prickles(skeleton))
        if (m := builder.mesh()) is not None:
            colour = _PRICKLE_COLOURS[int(np.random.default_rng([seed, 0, 8]).integers(len(_PRICKLE_COLOURS)))]
            extras.append(("prickles", m, colour))
    if flowers and skeleton.flowers:
        petals, centres, sepals, dry = _MeshBuilder(), _MeshBuilder(), _MeshBuilder(), _MeshBuilder()
        _flowers_into(petals, centres, sepals, dry, list(skeleton.flowers), seed)
        for name, builder, rgba in (("flowers", petals, tuple(skeleton.flowers[0].rgba)),
                                    ("flower_centres", centres, _STAMENS), ("sepals", sepals, _SEPAL_GREEN),
                                    ("sepals_dry", dry, _SEPAL_DRY)):
            if (m := builder.mesh()) is not None:
                extras.append((name, m, rgba))
    if crown and any(b.parent == 0 for b in skeleton.branches):
        extras.append(("crown", _crown_knob(seed), _CROWN))
    return PlantGeometry(branches=meshes, position=tuple(float(x) for x in position), yaw=float(yaw),
                         extras=extras, season=skeleton.params.get("season"))


def triangle_count(geometry: PlantGeometry) -> int:
    """Return the number of triangles of a PlantGeometry (branches and extras)."""
    return int(sum(len(b.mesh.faces) for b in geometry.branches) + sum(len(m.faces) for _, m, _ in geometry.extras))
