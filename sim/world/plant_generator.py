"""The seeded, parametric rose-bush generator: ``generate_plant(rng, **params) -> PlantSkeleton``.

Morphology (garden shrub / hybrid-tea rose before winter pruning): a crown (graft union) at the ground
with 4-8 basal canes, each tapered from 5-9 mm radius to a 1-1.5 mm tip (2-3 mm diameter) and curved
(arching outward, slowly turning up, with a random wander); nodes every 2.5-6 cm with buds in a 2/5
phyllotaxis (144 degrees apart) facing outward or inward; laterals grown from some buds up to
``max_order`` (2-3) orders, at 35-65 degrees to their parent. Canes are healthy (green to red-brown),
dry or dead (dark brown/grey); some plants grow many inward shoots and canes leaning across the centre,
so crossing and inward-growing branches exist for the pruning rules. Leaves (compound, 3-7 leaflets),
blooms or hips are optional. Heights are drawn from N(0.6 m, 0.2 m) (the paper's S-ROSeS bushes).

Everything is in the plant frame (crown at the origin, z up, metres). The only randomness is ``rng``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from rosebot.sim.errors import SimError
from rosebot.sim.world.plant_skeleton import CROWN, Branch, Bud, Flower, Leaf, PlantSkeleton

__all__ = ["HEIGHT_MEAN", "HEIGHT_RANGE", "HEIGHT_STD", "MAX_BRANCHES", "generate_plant"]

#: Plant heights (m): N(mean, std) clipped to ``HEIGHT_RANGE``.
HEIGHT_MEAN = 0.6
HEIGHT_STD = 0.2
HEIGHT_RANGE = (0.3, 1.1)
#: Upper bound on branches per plant (keeps a bush well under 100k triangles).
MAX_BRANCHES = 160

_UP = np.array([0.0, 0.0, 1.0])
_GOLDEN_ANGLE = np.deg2rad(144.0)  # 2/5 phyllotaxis of roses
_BLOOM_COLOURS = (
    (0.86, 0.36, 0.52, 1.0),  # pink
    (0.72, 0.05, 0.10, 1.0),  # red
    (0.93, 0.91, 0.85, 1.0),  # white
    (0.95, 0.78, 0.24, 1.0),  # yellow
    (0.96, 0.58, 0.40, 1.0),  # apricot
)


@dataclass(frozen=True)
class _Spec:
    """A branch still to grow: where it starts and how."""

    id: int
    parent: int
    order: int
    attach_s: float
    start: np.ndarray
    direction: np.ndarray
    length: float
    r_base: float
    state: str
    facing: str
    outward: np.ndarray  # horizontal unit vector the branch arches toward


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _perp_frame(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref = _UP if abs(t[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = _unit(np.cross(t, ref))
    return n, np.cross(t, n)


def _smoothstep(x: float, a: float, b: float) -> float:
    t = min(max((x - a) / (b - a), 0.0), 1.0)
    return t * t * (3 - 2 * t)


def _mix(a: tuple, b: tuple, t: float) -> np.ndarray:
    return (1 - t) * np.asarray(a, dtype=float) + t * np.asarray(b, dtype=float)


def _bark_colour(rng: np.random.Generator, state: str, order: int) -> tuple[float, float, float, float]:
    """Return the bark rgba of a branch: healthy green..red-brown, dry tan, dead dark brown..grey."""
    if state == "healthy":
        if order == 0:  # older wood: olive green to brown-green
            c = _mix((0.30, 0.42, 0.14), (0.40, 0.30, 0.15), rng.uniform(0, 1))
        else:  # young shoots: fresh green to red (rose shoots redden)
            c = _mix((0.32, 0.50, 0.14), (0.52, 0.16, 0.10), rng.uniform(0, 1) ** 1.5)
    elif state == "dry":
        c = _mix((0.55, 0.44, 0.28), (0.45, 0.34, 0.22), rng.uniform(0, 1))
    else:
        c = _mix((0.20, 0.15, 0.11), (0.36, 0.34, 0.32), rng.uniform(0, 1))
    c = np.clip(c * rng.uniform(0.85, 1.12), 0.02, 0.98)
    return (float(c[0]), float(c[1]), float(c[2]), 1.0)


def _grow(rng: np.random.Generator, spec: _Spec, r_tip: float, up_turn: float, arch: float,
          wander: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the centreline (N, 3) and radii (N,) of a branch grown from ``spec`` (m)."""
    ds = 0.01 if spec.order == 0 else 0.008
    n = max(3, int(np.ceil(spec.length / ds)))
    ds = spec.length / n
    pts = np.empty((n + 1, 3))
    pts[0] = spec.start
    d = spec.direction.copy()
    for k in range(n):
        f = k / n
        # Turn up (phototropism) early, arch outward and droop with length near the tip, wander randomly.
        bend = up_turn * (1.0 - f) * _UP + arch * f * spec.outward - 0.6 * arch * f * f * _UP
        d = _unit(d + ds * bend + wander * np.sqrt(ds) * rng.normal(size=3))
        p = pts[k] + ds * d
        if p[2] < 0.01:  # never grow into the ground
            p[2] = 0.01
            d = _unit(d + np.array([0.0, 0.0, 0.5]))
        pts[k + 1] = p
    s = np.linspace(0.0, 1.0, n + 1)
    radii = r_tip + (spec.r_base - r_tip) * (1.0 - s) ** 0.85
    return pts, radii


def _check_positive(name: str, v: float | int | None, integer: bool = False) -> None:
    if v is None:
        return
    ok = isinstance(v, (int, np.integer)) if integer else isinstance(v, (int, float, np.integer, np.floating))
    if not ok or not np.isfinite(v) or v <= 0:
        kind = "a positive integer" if integer else "a positive number"
        raise SimError(f"{name} must be {kind}, got {v!r}")


def _check_fraction(name: str, v: float | None) -> None:
    if v is not None and not (isinstance(v, (int, float, np.floating)) and 0.0 <= v <= 1.0):
        raise SimError(f"{name} must be a fraction in [0, 1], got {v!r}")


@dataclass(frozen=True)
class _Traits:
    """The plant-level traits of one bush (drawn, or given by the caller)."""

    height: float
    canes: int
    max_order: int
    dead_prob: float
    dry_prob: float
    inward: float
    leaf_density: float
    flowers: int
    thorn_density: float
    spread: float
    max_branches: int

    @property
    def internode(self) -> float:
        """Return the internode length factor: short bushes have short internodes."""
        return float(np.clip(self.height / HEIGHT_MEAN, 0.6, 1.3))


def _check_arguments(rng, height, canes, max_order, dead_prob, dry_prob, inward, leaf_density, flowers,
                     thorn_density, max_branches) -> None:
    if not isinstance(rng, np.random.Generator):
        raise SimError(f"rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed)), "
                       f"got {type(rng).__name__}")
    _check_positive("height", height)
    _check_positive("canes", canes, integer=True)
    _check_positive("max_branches", max_branches, integer=True)
    _check_positive("max_order", max_order, integer=True)
    for name, v in (("dead_prob", dead_prob), ("dry_prob", dry_prob), ("inward", inward),
                    ("leaf_density", leaf_density)):
        _check_fraction(name, v)
    if flowers is not None and (not isinstance(flowers, (int, np.integer)) or flowers < 0):
        raise SimError(f"flowers must be a non-negative integer, got {flowers!r}")
    if thorn_density is not None and not (np.isfinite(thorn_density) and thorn_density >= 0):
        raise SimError(f"thorn_density must be >= 0 (prickles per metre), got {thorn_density!r}")
    if max_order > 3:
        raise SimError(f"max_order must be one of 1, 2, 3, got {max_order!r}")
    if dead_prob is not None and dry_prob is not None and dead_prob + dry_prob > 1:
        raise SimError(f"dead_prob + dry_prob must be <= 1, got {dead_prob} + {dry_prob}")


def _draw_traits(rng: np.random.Generator, given: dict, max_order: int, max_branches: int) -> _Traits:
    """Return the bush's traits: every one drawn in a fixed order (so a seed gives one plant), then overridden."""
    drawn = {
        "height": float(np.clip(rng.normal(HEIGHT_MEAN, HEIGHT_STD), *HEIGHT_RANGE)),
        "canes": int(rng.integers(4, 9)),
        "dead_prob": float(rng.choice([0.0, 0.1, 0.2, 0.35], p=[0.35, 0.3, 0.25, 0.1])),
        "dry_prob": float(rng.choice([0.0, 0.1, 0.2], p=[0.5, 0.3, 0.2])),
        "inward": float(rng.choice([0.15, 0.4, 0.8], p=[0.45, 0.35, 0.2])),
        "leaf_density": float(rng.choice([0.0, 0.15, 0.4, 0.7], p=[0.3, 0.3, 0.25, 0.15])),
        "flowers": int(rng.choice([0, 0, 2, 4, 7])),
        "thorn_density": float(rng.uniform(5.0, 35.0)),
        "spread": float(rng.uniform(0.6, 1.2)),
    }
    kinds = {"canes": int, "flowers": int}
    for name, v in given.items():
        if v is not None:
            drawn[name] = kinds.get(name, float)(v)
    if drawn["dead_prob"] + drawn["dry_prob"] > 1:
        drawn["dry_prob"] = 1.0 - drawn["dead_prob"]
    return _Traits(max_order=int(max_order), max_branches=int(max_branches), **drawn)


def _basal_canes(rng: np.random.Generator, traits: _Traits) -> deque[_Spec]:
    """Return the specs of the basal canes, fanned round the crown (some leaning in across the centre)."""
    queue: deque[_Spec] = deque()
    canes = traits.canes
    az0 = rng.uniform(0, 2 * np.pi)
    for i in range(canes):
        az = az0 + 2 * np.pi * i / canes + rng.normal(0, 0.35)
        radial = np.array([np.cos(az), np.sin(az), 0.0])
        start = np.array([*(rng.uniform(0.0, 0.03) * radial[:2]), 0.01])
        u = rng.random()
        state = "dead" if u < traits.dead_prob else ("dry" if u < traits.dead_prob + traits.dry_prob else "healthy")
        lean_in = rng.random() < 0.35 * traits.inward
        tilt = np.deg2rad(rng.uniform(3, 15) if lean_in else rng.uniform(10, 38) * traits.spread)
        lean = -radial if lean_in else radial
        direction = _unit(np.cos(tilt) * _UP + np.sin(tilt) * lean)
        length = traits.height * rng.uniform(0.75, 1.2) * (0.75 if state == "dead" else 1.0)
        queue.append(_Spec(id=i + 1, parent=CROWN, order=0, attach_s=0.0, start=start, direction=direction,
                           length=length, r_base=rng.uniform(0.005, 0.009), state=state, facing="basal",
                           outward=lean))
    return queue


_LATERAL_P = {0: 0.75, 1: 0.5, 2: 0.3}


def _lateral_spec(rng: np.random.Generator, spec: _Spec, traits: _Traits, s: float, length: float, p: np.ndarray,
                  r: float, t: np.ndarray, dirn: np.ndarray, facing: str, next_id: int) -> _Spec | None:
    """Return the spec of the lateral grown from the bud at arc length ``s``, or None when it stays short."""
    remaining = length - s
    if spec.order == 0:
        lat_len = min(remaining * rng.uniform(0.35, 0.8), 0.45 * traits.height / HEIGHT_MEAN)
    else:
        lat_len = min(remaining * rng.uniform(0.3, 0.7), 0.2)
    if lat_len < 0.03:
        return None
    alpha = np.deg2rad(rng.uniform(35, 65))
    d0 = _unit(np.cos(alpha) * t + np.sin(alpha) * dirn)
    out_h = np.array([dirn[0], dirn[1], 0.0])
    out_h = _unit(out_h) if np.linalg.norm(out_h) > 1e-6 else spec.outward
    u = rng.random()
    if spec.state == "healthy":
        state = "dead" if u < 0.06 else ("dry" if u < 0.12 else "healthy")
    else:
        state = spec.state
    return _Spec(id=next_id, parent=spec.id, order=spec.order + 1, attach_s=float(s), start=p.copy(), direction=d0,
                 length=float(lat_len), r_base=float(min(0.7 * r, 0.0012 + 0.018 * lat_len)), state=state,
                 facing=facing, outward=out_h)


def _leaf(rng: np.random.Generator, spec: _Spec, s: float, frac: float, p: np.ndarray, r: float, t: np.ndarray,
          dirn: np.ndarray) -> Leaf:
    """Return the compound leaf at the node at arc length ``s`` (before scaling to the bush's height)."""
    axis = _unit(0.75 * dirn + 0.45 * t + 0.15 * _UP)
    normal = _UP - np.dot(_UP, axis) * axis
    normal = _unit(normal if np.linalg.norm(normal) > 1e-3 else dirn) + 0.3 * rng.normal(size=3)
    yellow = rng.random() < 0.15
    g = rng.uniform(0.85, 1.15)
    colour = (0.42, 0.40, 0.12, 1.0) if yellow else (0.13 * g, 0.30 * g, 0.08 * g, 1.0)
    return Leaf(branch_id=spec.id, s=float(s), position=p + r * dirn, axis=axis, normal=normal,
                length=float(rng.uniform(0.06, 0.12) * (1.1 - 0.4 * frac)),
                leaflets=int(3 if frac > 0.85 else rng.choice([5, 7])),
                rgba=(round(colour[0], 2), round(colour[1], 2), round(colour[2], 2), 1.0))


def _grow_branch(rng: np.random.Generator, spec: _Spec, traits: _Traits, queue: deque[_Spec], n_done: int,
                 next_id: int) -> tuple[Branch, list[Leaf], int]:
    """Return (branch, its leaves, next free id) grown from ``spec``; laterals from its buds join ``queue``."""
    r_tip = rng.uniform(0.0010, 0.0015)
    if spec.order > 0:  # never thicker than the parent where it starts, tapering to its own tip
        r_tip = min(r_tip, 0.8 * spec.r_base)
    spec = _Spec(**{**spec.__dict__, "r_base": max(spec.r_base, r_tip)})
    up_turn = rng.uniform(0.3, 1.2) if spec.order == 0 else rng.uniform(0.8, 3.0)
    arch = rng.uniform(0.4, 1.6) * traits.spread if spec.order == 0 else rng.uniform(0.0, 1.2)
    wander = rng.uniform(0.04, 0.10)
    pts, radii = _grow(rng, spec, r_tip, up_turn, arch, wander)
    rgba = _bark_colour(rng, spec.state, spec.order)
    shape = Branch(id=spec.id, parent=spec.parent, order=spec.order, attach_s=spec.attach_s, points=pts, radii=radii,
                   state=spec.state, facing=spec.facing, rgba=rgba)
    length = shape.length
    buds: list[Bud] = []
    leaves: list[Leaf] = []
    s = rng.uniform(0.02, 0.06) if spec.order == 0 else rng.uniform(0.01, 0.03)
    phase = rng.uniform(0, 2 * np.pi)
    k = 0
    while s < length - 0.015:  # one node (bud, lateral or leaf) every internode, in 2/5 phyllotaxis
        p, r = shape.point_at(s)
        t = shape.tangent_at(s)
        n, b = _perp_frame(t)
        phi = phase + k * _GOLDEN_ANGLE + rng.normal(0, 0.25)
        dirn = np.cos(phi) * n + np.sin(phi) * b
        radial = p[:2] if np.linalg.norm(p[:2]) > 0.02 else spec.outward[:2]
        facing = "outward" if float(np.dot(dirn[:2], radial)) >= 0 else "inward"
        frac = s / length
        p_lat = _LATERAL_P.get(spec.order, 0.0) * _smoothstep(frac, 0.1, 0.7)
        if facing == "inward":
            p_lat *= 0.25 + 1.5 * traits.inward
        if spec.state != "healthy":
            p_lat *= 0.5
        lateral = None
        if (spec.order < traits.max_order and rng.random() < p_lat and r >= 0.002
                and n_done + len(queue) < traits.max_branches):
            lateral = _lateral_spec(rng, spec, traits, s, length, p, r, t, dirn, facing, next_id)
        if lateral is not None:
            queue.append(lateral)
            next_id += 1
        else:
            buds.append(Bud(s=float(s), position=p + r * dirn, direction=_unit(0.8 * dirn + 0.6 * t), facing=facing))
        if spec.state == "healthy" and rng.random() < traits.leaf_density * (0.3 + 0.7 * frac):
            leaves.append(_leaf(rng, spec, s, frac, p, r, t, dirn))
        s += rng.uniform(0.025, 0.06) * (1.0 if spec.order == 0 else 0.8) * traits.internode
        k += 1
    branch = Branch(id=spec.id, parent=spec.parent, order=spec.order, attach_s=spec.attach_s, points=pts,
                    radii=radii, state=spec.state, facing=spec.facing, rgba=rgba, buds=tuple(buds))
    return branch, leaves, next_id


def _flowers(rng: np.random.Generator, branches: list[Branch], count: int) -> list[Flower]:
    """Return blooms (or hips, late in the season) on the tips of ``count`` healthy shoots."""
    tips = [b for b in branches if b.state == "healthy" and b.order >= 1 and not any(
        c.parent == b.id for c in branches)]
    kind = "bloom" if rng.random() < 0.7 else "hip"
    colour = _BLOOM_COLOURS[int(rng.integers(len(_BLOOM_COLOURS)))] if kind == "bloom" else (0.78, 0.24, 0.07, 1.0)
    chosen = rng.permutation(len(tips))[: min(count, len(tips))] if tips else []
    out = []
    for i in sorted(int(c) for c in chosen):
        b = tips[i]
        radius = rng.uniform(0.025, 0.04) if kind == "bloom" else rng.uniform(0.007, 0.01)
        out.append(Flower(branch_id=b.id, position=b.points[-1].copy(), axis=b.tangent_at(b.length), radius=radius,
                          kind=kind, rgba=colour))
    return out


def _scaled_to_height(branches: list[Branch], leaves: list[Leaf], flowers: list[Flower], height: float,
                      params: dict) -> PlantSkeleton:
    """Return the plant scaled uniformly so that its height is exactly ``height`` (m); radii keep their size."""
    scale = height / max(b.points[:, 2].max() for b in branches)

    def on_bark(b: Branch, s: float, position: np.ndarray) -> np.ndarray:
        centre, _ = b.point_at(s)  # radii do not scale: keep the offset from the centreline
        return centre * scale + (position - centre)

    def scaled(b: Branch) -> Branch:
        return Branch(id=b.id, parent=b.parent, order=b.order, attach_s=b.attach_s * scale,
                      points=b.points * scale, radii=b.radii, state=b.state, facing=b.facing, rgba=b.rgba,
                      buds=tuple(Bud(s=u.s * scale, position=on_bark(b, u.s, u.position), direction=u.direction,
                                     facing=u.facing) for u in b.buds))

    by_id = {b.id: b for b in branches}
    return PlantSkeleton(
        branches=tuple(scaled(b) for b in branches),
        leaves=tuple(Leaf(branch_id=lf.branch_id, s=lf.s * scale,
                          position=on_bark(by_id[lf.branch_id], lf.s, lf.position), axis=lf.axis,
                          normal=lf.normal, length=lf.length, leaflets=lf.leaflets, rgba=lf.rgba)
                     for lf in leaves),
        flowers=tuple(Flower(branch_id=f.branch_id, position=f.position * scale, axis=f.axis, radius=f.radius,
                             kind=f.kind, rgba=f.rgba) for f in flowers),
        params=params,
    )


def generate_plant(
    rng: np.random.Generator,
    *,
    height: float | None = None,
    canes: int | None = None,
    max_order: int = 2,
    dead_prob: float | None = None,
    dry_prob: float | None = None,
    inward: float | None = None,
    leaf_density: float | None = None,
    flowers: int | None = None,
    thorn_density: float | None = None,
    max_branches: int = MAX_BRANCHES,
) -> PlantSkeleton:
    """Return a rose bush skeleton (plant frame, m) drawn from ``rng``; unset parameters are drawn too.

    ``height`` (m, default ~N(0.6, 0.2)), ``canes`` (basal canes, 4-8), ``max_order`` (1-3), ``dead_prob`` /
    ``dry_prob`` (per cane), ``inward`` (0..1: how readily inward buds grow into shoots and canes lean across
    the centre), ``leaf_density`` (0..1), ``flowers`` (count), ``thorn_density`` (prickles per metre).
    Phases: traits, basal canes, branches grown breadth first (nodes with buds, laterals and leaves),
    flowers on shoot tips, and a uniform scale to the exact height.
    """
    _check_arguments(rng, height, canes, max_order, dead_prob, dry_prob, inward, leaf_density, flowers,
                     thorn_density, max_branches)
    given = {"height": height, "canes": canes, "dead_prob": dead_prob, "dry_prob": dry_prob, "inward": inward,
             "leaf_density": leaf_density, "flowers": flowers, "thorn_density": thorn_density}
    traits = _draw_traits(rng, given, max_order, max_branches)
    queue = _basal_canes(rng, traits)
    branches: list[Branch] = []
    leaves: list[Leaf] = []
    next_id = traits.canes + 1
    while queue:
        branch, branch_leaves, next_id = _grow_branch(rng, queue.popleft(), traits, queue, len(branches), next_id)
        branches.append(branch)
        leaves.extend(branch_leaves)
    flower_list = _flowers(rng, branches, traits.flowers)
    params = {"height": traits.height, "canes": traits.canes, "max_order": max_order, "dead_prob": traits.dead_prob,
              "dry_prob": traits.dry_prob, "inward": traits.inward, "leaf_density": traits.leaf_density,
              "flowers": traits.flowers, "thorn_density": traits.thorn_density, "spread": traits.spread,
              "mesh_seed": int(rng.integers(0, 2**31 - 1)), "generator": "rosebot.sim.plant/1"}
    return _scaled_to_height(branches, leaves, flower_list, traits.height, params)
