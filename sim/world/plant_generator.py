"""The seeded, parametric rose-bush generator: ``generate_plant(rng, **params) -> PlantSkeleton``.

Morphology of a garden shrub / hybrid-tea rose a year after its last pruning. Every range below is drawn per
bush (or per branch) from ``rng``; where it comes from is said next to it:

* **Height** N(0.6 m, 0.2 m) clipped to 0.3-1.1 m: the paper's S-ROSeS bushes (Cuevas-Velasquez et al. 2020).
* **Basal canes** 3-10 (round(N(6.5, 1.7))): rose growers' guides count 5-10 canes on an unpruned bush, and a
  grade-1 bush has >= 3 strong canes (American Standard for Nursery Stock, ANSI Z60.1, roses). Cane base
  diameter 7-19 mm (radius N(6.5 mm, 1.4 mm) clipped to 3.5-9.5 mm): grade-1 canes are >= 8 mm and the
  strongest >= 12 mm (same standard). Tips taper to 2-3 mm across (the paper's thinnest branches).
* **Old pruning** 0-3 dead cane stumps at the crown, old stubs (0.6-4 cm, cut ends) on old wood where a
  lateral was pruned, and 20-80 % of the canes headed back at the last pruning: they end in a cut with the new
  shoots from their top buds, the snag above the top bud often dead (a dieback tip ending in the cut).
* **Nodes** every 2.5-6 cm on canes, 1.8-4 cm on shoots (scaled with the bush's height) in 2/5 phyllotaxis
  (144 degrees apart), buds facing outward or inward; the stem zig-zags 4-12 degrees at each node, away from
  the bud (rose stems bend at every node). Laterals grow from buds up to ``max_order`` (default 3: cane,
  lateral, sub-lateral and a 4th order), at 35-65 degrees to their parent.
* **Dieback**: 4-15 % of the healthy shoot tips are dead for their last 3-12 cm (frost, cane borers, an
  unripe tip): a dead branch of kind ``"dieback"`` continuing the shoot, so ground truth and rules see it.
* **Wood age** 0 (this season) to 1 (oldest) along every branch, for the bark colour gradient (young green to
  red shoots, olive-brown old wood; tan dry wood; blackened to grey dead wood: :mod:`rosebot.sim.world.bark`).
* **Season** (winter, spring, summer, autumn; or a foliage fraction 0..1): winter bushes are leafless (the
  winter pruning season) with a few old hips; spring bushes carry young, smaller, bronze-to-green leaves and
  flower buds; summer bushes are in full leaf (a compound leaf at nearly every node of this season's wood:
  hundreds per bush) with blooms; autumn bushes lose and yellow their leaves and carry hips. Leaves are
  compound with 5-7 leaflets (3 near shoot tips and on young leaves), 7-15 cm long with leaflets 1-6 cm
  (rose botany: (3-)5-7 serrated leaflets of 1-9 cm and fringed stipules). Blooms 5-10 cm across with 20-40
  petals (garden roses: 2-10 cm, 25-30+ petals); hips 1.4-2.4 cm.
* **Prickles** per metre of wood: 5-35 (cultivar-dependent, from near-thornless to prickly); the mesh draws
  them (:func:`rosebot.sim.world.plant_mesh.plant_prickles`): ~3-8 mm, hooked down toward the base.
* Canes are healthy, dry or dead; some plants grow many inward shoots and canes leaning across the centre,
  so crossing and inward-growing branches exist for the pruning rules.

Everything is in the plant frame (crown at the origin, z up, metres). The only randomness is ``rng``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from rosebot.sim.errors import SimError
from rosebot.sim.world.bark import HEALTHY_PALETTES, OLD_COLOURS, YOUNG_COLOURS, column_of
from rosebot.sim.world.plant_skeleton import CROWN, Branch, Bud, Flower, Leaf, PlantSkeleton

__all__ = ["HEIGHT_MEAN", "HEIGHT_RANGE", "HEIGHT_STD", "MAX_BRANCHES", "MAX_ORDER", "SEASONS", "generate_plant",
           "season_foliage"]

#: Plant heights (m): N(mean, std) clipped to ``HEIGHT_RANGE`` (the paper's S-ROSeS bushes).
HEIGHT_MEAN = 0.6
HEIGHT_STD = 0.2
HEIGHT_RANGE = (0.3, 1.1)
#: Upper bound on branches per plant (stubs and dieback tips included).
MAX_BRANCHES = 320
#: Highest branching order a caller may ask for (0 = cane, 1 = lateral, 2 = sub-lateral, ...).
MAX_ORDER = 4
#: Seasons by name, with the foliage fraction (0 leafless .. 1 full leaf) each draws from.
SEASONS: dict[str, tuple[float, float]] = {
    "winter": (0.0, 0.0),
    "spring": (0.35, 0.7),
    "summer": (0.85, 1.0),
    "autumn": (0.45, 0.8),
}
#: How often a bush is drawn in each season (winter and summer: the pruning and the growing season).
_SEASON_P = (0.3, 0.2, 0.3, 0.2)

_UP = np.array([0.0, 0.0, 1.0])
_GOLDEN_ANGLE = np.deg2rad(144.0)  # 2/5 phyllotaxis of roses
_BLOOM_COLOURS = (
    (0.86, 0.36, 0.52, 1.0),  # pink
    (0.72, 0.05, 0.10, 1.0),  # red
    (0.93, 0.91, 0.85, 1.0),  # white
    (0.95, 0.78, 0.24, 1.0),  # yellow
    (0.96, 0.58, 0.40, 1.0),  # apricot
    (0.55, 0.10, 0.30, 1.0),  # crimson
)
_HIP_COLOUR = (0.78, 0.24, 0.07, 1.0)
#: Leaf colours by season (a few, so that a bush's leaves make a few meshes): summer dark greens; spring
#: bronze-red young leaves and fresh greens; autumn greens, yellow and brown.
_LEAF_COLOURS: dict[str, tuple[tuple[float, float, float, float], ...]] = {
    "summer": ((0.11, 0.27, 0.07, 1.0), (0.14, 0.31, 0.08, 1.0), (0.09, 0.22, 0.06, 1.0), (0.18, 0.34, 0.10, 1.0)),
    "spring": ((0.36, 0.18, 0.10, 1.0), (0.24, 0.36, 0.10, 1.0), (0.18, 0.40, 0.12, 1.0), (0.28, 0.28, 0.10, 1.0)),
    "autumn": ((0.14, 0.28, 0.08, 1.0), (0.42, 0.40, 0.12, 1.0), (0.50, 0.36, 0.10, 1.0), (0.34, 0.22, 0.09, 1.0)),
    "winter": ((0.40, 0.30, 0.12, 1.0),),
}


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
    age0: float = 0.3  # wood age at the base (0..1)
    headed: bool = False  # cut back at the last pruning: ends in a cut, new shoots from the top buds
    vigour: float = 1.0  # length factor of the laterals of a headed cane's top buds


def _unit(v: np.ndarray) -> np.ndarray:
    return v / math.sqrt(float(v @ v))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return a x b of two 3-vectors (np.cross costs ~20 us a call; this ~2 us)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perp_frame(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref = _UP if abs(t[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = _unit(_cross(t, ref))
    return n, _cross(t, n)


def _smoothstep(x: float, a: float, b: float) -> float:
    t = min(max((x - a) / (b - a), 0.0), 1.0)
    return t * t * (3 - 2 * t)


def _check_positive(name: str, v: float | int | None, integer: bool = False) -> None:
    if v is None:
        return
    ok = isinstance(v, (int, np.integer)) if integer else isinstance(v, (int, float, np.integer, np.floating))
    if isinstance(v, bool) or not ok or not np.isfinite(v) or v <= 0:
        kind = "a positive integer" if integer else "a positive number"
        raise SimError(f"{name} must be {kind}, got {v!r}")


def _check_fraction(name: str, v: float | None) -> None:
    if v is not None and not (isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and 0.0 <= v <= 1.0):
        raise SimError(f"{name} must be a fraction in [0, 1], got {v!r}")


def season_foliage(season: str | float) -> tuple[float, float]:
    """Return the (low, high) foliage fraction (0 leafless .. 1 full leaf) of a season name or a fraction."""
    if isinstance(season, str):
        if season not in SEASONS:
            raise SimError(f"season={season!r} is not valid; expected one of {', '.join(map(repr, SEASONS))} "
                           "or a foliage fraction in [0, 1]")
        return SEASONS[season]
    if isinstance(season, bool) or not isinstance(season, (int, float, np.integer, np.floating)) or not (
            0.0 <= float(season) <= 1.0):
        raise SimError(f"season must be one of {', '.join(map(repr, SEASONS))} or a foliage fraction in [0, 1], "
                       f"got {season!r}")
    return float(season), float(season)


@dataclass(frozen=True)
class _Traits:
    """The plant-level traits of one bush (drawn, or given by the caller)."""

    height: float
    canes: int
    max_order: int
    dead_prob: float
    dry_prob: float
    inward: float
    season: str | float
    foliage: float
    leaf_density: float
    flowers: int
    thorn_density: float
    spread: float
    max_branches: int
    headed_frac: float = 0.5
    stub_prob: float = 0.05
    basal_stubs: int = 0
    dieback_prob: float = 0.1
    zigzag_deg: float = 8.0
    flower_kind: str = "bloom"

    @property
    def internode(self) -> float:
        """Return the internode length factor: short bushes have short internodes."""
        return float(np.clip(self.height / HEIGHT_MEAN, 0.6, 1.3))

    @property
    def leaf_season(self) -> str:
        """Return the season whose leaf colours and sizes the bush's leaves take."""
        if isinstance(self.season, str):
            return self.season
        return "winter" if self.foliage <= 0.0 else ("summer" if self.foliage >= 0.8 else "spring")


def _check_arguments(rng, height, canes, max_order, dead_prob, dry_prob, inward, leaf_density, flowers,
                     thorn_density, max_branches, season) -> None:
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
    if flowers is not None and (isinstance(flowers, bool) or not isinstance(flowers, (int, np.integer)) or flowers < 0):
        raise SimError(f"flowers must be a non-negative integer, got {flowers!r}")
    if thorn_density is not None and not (np.isfinite(thorn_density) and thorn_density >= 0):
        raise SimError(f"thorn_density must be >= 0 (prickles per metre), got {thorn_density!r}")
    if max_order > MAX_ORDER:
        raise SimError(f"max_order must be one of 1..{MAX_ORDER}, got {max_order!r}")
    if dead_prob is not None and dry_prob is not None and dead_prob + dry_prob > 1:
        raise SimError(f"dead_prob + dry_prob must be <= 1, got {dead_prob} + {dry_prob}")
    if season is not None:
        season_foliage(season)


def _flower_kind(season: str | float, foliage: float, u: float) -> str:
    """Return what the bush's shoot tips carry in ``season`` (``u`` uniform in [0, 1))."""
    if isinstance(season, str):
        return {"winter": "hip", "spring": "bud", "summer": "bloom" if u < 0.85 else "bud",
                "autumn": "hip" if u < 0.6 else "bloom"}[season]
    return "hip" if foliage <= 0.0 else ("bud" if foliage < 0.5 else "bloom")


def _draw_traits(rng: np.random.Generator, given: dict, max_order: int, max_branches: int) -> _Traits:
    """Return the bush's traits: every one drawn in a fixed order (so a seed gives one plant), then overridden."""
    drawn = {
        "height": float(np.clip(rng.normal(HEIGHT_MEAN, HEIGHT_STD), *HEIGHT_RANGE)),
        "canes": int(np.clip(np.rint(rng.normal(6.5, 1.7)), 3, 10)),
        "dead_prob": float(rng.choice([0.0, 0.1, 0.2, 0.35], p=[0.35, 0.3, 0.25, 0.1])),
        "dry_prob": float(rng.choice([0.0, 0.1, 0.2], p=[0.5, 0.3, 0.2])),
        "inward": float(rng.choice([0.15, 0.4, 0.8], p=[0.45, 0.35, 0.2])),
        "season": str(rng.choice(list(SEASONS), p=_SEASON_P)),
    }
    u_foliage, u_leaf, u_kind, u_flowers = rng.random(4)
    drawn.update({
        "thorn_density": float(rng.uniform(5.0, 35.0)),
        "spread": float(rng.uniform(0.6, 1.2)),
        "headed_frac": float(rng.uniform(0.2, 0.8)),
        "stub_prob": float(rng.uniform(0.02, 0.08)),
        "basal_stubs": int(rng.choice([0, 1, 2, 3], p=[0.4, 0.3, 0.2, 0.1])),
        "dieback_prob": float(rng.uniform(0.04, 0.15)),
        "zigzag_deg": float(rng.uniform(4.0, 12.0)),
    })
    season = given.get("season") if given.get("season") is not None else drawn["season"]
    lo, hi = season_foliage(season)
    foliage = lo + (hi - lo) * u_foliage
    kind = _flower_kind(season, foliage, u_kind)
    count_range = {"bloom": (2, 12), "bud": (0, 7), "hip": (0, 8)}[kind]
    if season == "winter":
        count_range = (0, 5)
    drawn.update({
        "season": season, "foliage": float(foliage), "flower_kind": kind,
        "leaf_density": float(foliage * (0.85 + 0.15 * u_leaf)),
        "flowers": int(count_range[0] + int(u_flowers * (count_range[1] - count_range[0] + 1))),
    })
    kinds = {"canes": int, "flowers": int, "season": lambda v: v}
    for name, v in given.items():
        if v is not None:
            drawn[name] = kinds.get(name, float)(v)
    if drawn["dead_prob"] + drawn["dry_prob"] > 1:
        drawn["dry_prob"] = 1.0 - drawn["dead_prob"]
    return _Traits(max_order=int(max_order), max_branches=int(max_branches), **drawn)


def _palette(rng: np.random.Generator, order: int) -> int:
    """Return the young-bark palette of a healthy branch: green to red young wood (shoots mostly green)."""
    t = rng.uniform(0.0, 1.0) ** (1.0 if order == 0 else 1.5)
    return int(np.rint(t * (HEALTHY_PALETTES - 1)))


def _colour_of(state: str, palette: int, brightness: float) -> tuple[tuple, tuple]:
    """Return (young rgba, old rgba) of a branch: its atlas column's colours times ``brightness``."""
    young = np.clip(np.asarray(YOUNG_COLOURS[column_of(state, palette)]) * brightness, 0.0, 1.0)
    old = np.clip(np.asarray(OLD_COLOURS[state]) * brightness, 0.0, 1.0)
    return (*(float(x) for x in young), 1.0), (*(float(x) for x in old), 1.0)


def _basal_canes(rng: np.random.Generator, traits: _Traits) -> tuple[deque[_Spec], list[Branch]]:
    """Return the specs of the basal canes, fanned round the crown (some leaning in), and the crown's old stumps."""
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
        young_break = state == "healthy" and rng.random() < 0.2  # a basal break: this season's new cane
        headed = not young_break and rng.random() < traits.headed_frac
        length = traits.height * rng.uniform(0.75, 1.2) * (0.75 if state == "dead" else 1.0)
        if headed:
            length *= rng.uniform(0.4, 0.7)
        r_base = float(np.clip(rng.normal(0.0065, 0.0014), 0.0035, 0.0095))
        age0 = rng.uniform(0.2, 0.35) if young_break else rng.uniform(0.6, 1.0)
        queue.append(_Spec(id=i + 1, parent=CROWN, order=0, attach_s=0.0, start=start, direction=direction,
                           length=length, r_base=r_base, state=state, facing="basal", outward=lean, age0=age0,
                           headed=headed, vigour=rng.uniform(0.6, 1.0)))
    stumps = []
    for k in range(traits.basal_stubs):  # old canes removed at the crown, leaving a dead stump
        az = rng.uniform(0, 2 * np.pi)
        radial = np.array([np.cos(az), np.sin(az), 0.0])
        start = np.array([*(rng.uniform(0.005, 0.03) * radial[:2]), 0.01])
        tilt = np.deg2rad(rng.uniform(0, 20))
        d = _unit(np.cos(tilt) * _UP + np.sin(tilt) * radial)
        length = rng.uniform(0.02, 0.07)
        r = rng.uniform(0.004, 0.008)
        state = "dead" if rng.random() < 0.8 else "dry"
        young, old = _colour_of(state, 0, rng.uniform(0.85, 1.1))
        n = max(2, int(np.ceil(length / 0.006)))
        s = np.linspace(0.0, 1.0, n + 1)
        stumps.append(Branch(id=canes + k + 1, parent=CROWN, order=0, attach_s=0.0,
                             points=start + length * s[:, None] * d, radii=r * (1.0 - 0.08 * s), state=state,
                             facing="basal", rgba=young, kind="stub", cut_end=True, ages=np.ones(n + 1),
                             rgba_old=old))
    return queue, stumps


#: Chance that a node's bud has grown into a lateral, by the parent's order (fully so from mid-branch up).
_LATERAL_P = {0: 0.85, 1: 0.65, 2: 0.45, 3: 0.3}
#: Longest lateral of each order (m, before scaling; order 1 scales with the bush's height).
_MAX_LATERAL_M = {1: 0.55, 2: 0.3, 3: 0.15, 4: 0.08}


def _lateral_spec(rng: np.random.Generator, spec: _Spec, traits: _Traits, s: float, length: float, p: np.ndarray,
                  r: float, t: np.ndarray, dirn: np.ndarray, facing: str, age: float, next_id: int,
                  top: bool) -> _Spec | None:
    """Return the spec of the lateral grown from the bud at arc length ``s``, or None when it stays short."""
    remaining = length - s
    order = spec.order + 1
    if top:  # a top bud of a headed cane: this season's long flowering shoot
        lat_len = traits.height * rng.uniform(0.3, 0.6) * spec.vigour
    elif spec.order == 0:
        lat_len = min(remaining * rng.uniform(0.5, 1.0), _MAX_LATERAL_M[1] * traits.height / HEIGHT_MEAN)
    else:
        lat_len = min(remaining * rng.uniform(0.35, 0.8), _MAX_LATERAL_M[min(order, 4)])
    if lat_len < 0.03:
        return None
    alpha = np.deg2rad(rng.uniform(25, 45) if top else rng.uniform(35, 65))
    d0 = _unit(np.cos(alpha) * t + np.sin(alpha) * dirn)
    out_h = np.array([dirn[0], dirn[1], 0.0])
    out_h = _unit(out_h) if np.linalg.norm(out_h) > 1e-6 else spec.outward
    u = rng.random()
    if spec.state == "healthy":
        state = "dead" if u < 0.06 else ("dry" if u < 0.12 else "healthy")
    else:
        state = spec.state
    return _Spec(id=next_id, parent=spec.id, order=order, attach_s=float(s), start=p.copy(), direction=d0,
                 length=float(lat_len), r_base=float(min(0.75 * r, 0.0014 + 0.022 * lat_len)), state=state,
                 facing=facing, outward=out_h,
                 age0=float(rng.uniform(0.1, 0.25) if top else age * rng.uniform(0.45, 0.8)))


def _stub(rng: np.random.Generator, spec: _Spec, s: float, p: np.ndarray, r: float, t: np.ndarray, dirn: np.ndarray,
          facing: str, age: float, branch_id: int) -> Branch:
    """Return an old pruning stub (0.6-4 cm, cut end, dead or dry) left where a lateral was pruned at ``s``."""
    length = rng.uniform(0.006, 0.04)
    rs = min(0.8 * r, rng.uniform(0.0015, 0.0045))
    alpha = np.deg2rad(rng.uniform(40, 75))
    d = _unit(np.cos(alpha) * t + np.sin(alpha) * dirn)
    state = "dead" if rng.random() < 0.75 else "dry"
    young, old = _colour_of(state, 0, rng.uniform(0.85, 1.1))
    n = max(2, int(np.ceil(length / 0.005)))
    f = np.linspace(0.0, 1.0, n + 1)
    return Branch(id=branch_id, parent=spec.id, order=spec.order + 1, attach_s=float(s),
                  points=p + length * f[:, None] * d, radii=rs * (1.0 - 0.1 * f), state=state, facing=facing,
                  rgba=young, kind="stub", cut_end=True, ages=np.full(n + 1, float(np.clip(age, 0.5, 1.0))),
                  rgba_old=old)


def _nodes(rng: np.random.Generator, spec: _Spec, traits: _Traits) -> tuple[np.ndarray, np.ndarray]:
    """Return the nodes' arc lengths (m, before scaling) and phyllotaxis angles (rad) along a branch."""
    s = rng.uniform(0.02, 0.06) if spec.order == 0 else rng.uniform(0.01, 0.03)
    lo, hi = (0.025, 0.06) if spec.order == 0 else (0.018, 0.04)
    out = []
    while s < spec.length - 0.015:
        out.append(s)
        s += rng.uniform(lo, hi) * traits.internode
    k = np.arange(len(out))
    phi = rng.uniform(0, 2 * np.pi) + k * _GOLDEN_ANGLE + rng.normal(0, 0.25, len(out))
    return np.asarray(out, dtype=float), phi


def _grow(rng: np.random.Generator, spec: _Spec, r_end: float, up_turn: float, arch: float, wander: float,
          nodes: np.ndarray, phi: np.ndarray, zigzag: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the centreline (N, 3) and radii (N,) of a branch grown from ``spec`` (m), zig-zagging at ``nodes``.

    The heading integrates phototropism (turning up early), an outward arch that droops near the tip and a
    random wander; at each node it bends ``zigzag`` rad away from the node's bud.
    """
    ds = 0.012  # centreline samples (m): the tube's rings, so the rendered wood follows the ground truth exactly
    n = max(3, int(np.ceil(spec.length / ds)))
    ds = spec.length / n
    f = np.arange(n) / n
    bend = (up_turn * (1.0 - f)[:, None] * _UP + arch * f[:, None] * spec.outward
            - 0.6 * arch * (f * f)[:, None] * _UP)
    incr = ds * bend + wander * np.sqrt(ds) * rng.normal(size=(n, 3))
    heading = spec.direction + np.concatenate([np.zeros((1, 3)), np.cumsum(incr[:-1], axis=0)])
    if zigzag > 0:
        tan_z = np.tan(zigzag)
        for s_k, ph in zip(nodes, phi, strict=True):
            j = int(round(s_k / ds))
            if not 0 < j < n:
                continue
            h = heading[j]
            nrm, bi = _perp_frame(_unit(h))
            bud = np.cos(ph) * nrm + np.sin(ph) * bi
            heading[j:] -= tan_z * np.linalg.norm(h) * bud
    steps = ds * _unit_rows(heading)
    pts = np.concatenate([spec.start[None], spec.start + np.cumsum(steps, axis=0)])
    pts[:, 2] = np.maximum(pts[:, 2], np.minimum(0.01, spec.start[2]))  # never grow into the ground
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6])
    pts = pts[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    s /= s[-1]
    radii = r_end + (spec.r_base - r_end) * (1.0 - s) ** 0.85
    return pts, radii


def _leaf(rng: np.random.Generator, traits: _Traits, branch_id: int, s: float, frac: float, p: np.ndarray, r: float,
          t: np.ndarray, dirn: np.ndarray) -> Leaf:
    """Return the compound leaf at the node at arc length ``s`` (before scaling to the bush's height)."""
    axis = _unit(0.75 * dirn + 0.45 * t + 0.15 * _UP)
    normal = _UP - np.dot(_UP, axis) * axis
    normal = _unit(normal if np.linalg.norm(normal) > 1e-3 else dirn) + 0.3 * rng.normal(size=3)
    season = traits.leaf_season
    palette = _LEAF_COLOURS[season]
    colour = palette[int(rng.integers(len(palette)))]
    young = season == "spring"
    size = rng.uniform(0.55, 0.85) if young else 1.0
    leaflets = int(3 if (frac > 0.85 or (young and rng.random() < 0.3)) else rng.choice([5, 7], p=[0.55, 0.45]))
    return Leaf(branch_id=branch_id, s=float(s), position=p + r * dirn, axis=axis, normal=normal,
                length=float(rng.uniform(0.07, 0.15) * (1.1 - 0.4 * frac) * size), leaflets=leaflets, rgba=colour)


def _split_dieback(rng: np.random.Generator, branch: Branch, s_d: float, dead_id: int, cut_end: bool
                   ) -> tuple[Branch, Branch]:
    """Return (living part, dead tip) of ``branch`` split at arc length ``s_d``: the tip continues the shoot."""
    arc = branch.arc_length
    p_d, r_d = branch.point_at(s_d)
    a_d = float(np.interp(s_d, arc, branch.ages))
    low = arc < s_d - 1e-6
    high = arc > s_d + 1e-6
    living = replace(branch, points=np.vstack([branch.points[low], p_d]), radii=np.concatenate([branch.radii[low],
                     [r_d]]), ages=np.concatenate([branch.ages[low], [a_d]]),
                     buds=tuple(u for u in branch.buds if u.s < s_d - 0.004), cut_end=False)
    young, old = _colour_of("dead", 0, rng.uniform(0.8, 1.1))
    dead = Branch(id=dead_id, parent=branch.id, order=branch.order, attach_s=float(s_d),
                  points=np.vstack([p_d, branch.points[high]]), radii=np.concatenate([[r_d], branch.radii[high]]),
                  state="dead", facing=branch.facing, rgba=young, kind="dieback", cut_end=cut_end,
                  ages=np.concatenate([[a_d], branch.ages[high]]), rgba_old=old)
    return living, dead


def _grow_branch(rng: np.random.Generator, spec: _Spec, traits: _Traits, queue: deque[_Spec], n_done: int,
                 next_id: int, leaf_rng: np.random.Generator) -> tuple[list[Branch], list[Leaf], int]:
    """Return (branches, their leaves, next free id) grown from ``spec``; laterals from its buds join ``queue``.

    The branches are the shoot itself, the old stubs on it and, when its tip died back, the dead tip. Leaves
    draw from ``leaf_rng`` only, so the wood of a seed is the same bush in every season.
    """
    r_tip = rng.uniform(0.0010, 0.0015)
    if spec.order > 0:  # never thicker than the parent where it starts, tapering to its own tip
        r_tip = min(r_tip, 0.8 * spec.r_base)
    r_end = max(0.55 * spec.r_base, 0.0025) if spec.headed else r_tip
    spec = replace(spec, r_base=max(spec.r_base, r_end))
    up_turn = rng.uniform(0.3, 1.2) if spec.order == 0 else rng.uniform(0.8, 3.0)
    arch = rng.uniform(0.4, 1.6) * traits.spread if spec.order == 0 else rng.uniform(0.0, 1.2)
    wander = rng.uniform(0.04, 0.10)
    node_s, phi = _nodes(rng, spec, traits)
    zigzag = np.deg2rad(traits.zigzag_deg) * (0.6 if spec.order == 0 else 1.0) if spec.state != "dead" else 0.0
    pts, radii = _grow(rng, spec, r_end, up_turn, arch, wander, node_s, phi, zigzag)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    length = float(arc[-1])
    frac_all = arc / length
    ages = spec.age0 * ((1.0 - 0.45 * frac_all) if spec.headed else (1.0 - frac_all) ** 0.8)
    palette = _palette(rng, spec.order) if spec.state == "healthy" else 0
    young, old = _colour_of(spec.state, palette, rng.uniform(0.85, 1.12))
    node_s = node_s[node_s < length - 0.01]
    phi = phi[: len(node_s)]
    # Geometry of every node at once: position, radius, tangent and bud direction.
    pos = np.column_stack([np.interp(node_s, arc, pts[:, k]) for k in range(3)])
    rad = np.interp(node_s, arc, radii)
    seg = np.clip(np.searchsorted(arc, node_s, side="right") - 1, 0, len(arc) - 2)
    tan = _unit_rows(pts[seg + 1] - pts[seg]) if len(seg) else np.zeros((0, 3))
    age_at = np.interp(node_s, arc, ages)
    buds: list[Bud] = []
    leaves: list[Leaf] = []
    stubs: list[Branch] = []
    last_lateral = 0.0
    top_from = node_s[-min(3, len(node_s))] if spec.headed and len(node_s) else np.inf
    for k, s in enumerate(node_s):
        p, r, t = pos[k], float(rad[k]), tan[k]
        n, b = _perp_frame(t)
        dirn = np.cos(phi[k]) * n + np.sin(phi[k]) * b
        radial = p[:2] if np.linalg.norm(p[:2]) > 0.02 else spec.outward[:2]
        facing = "outward" if float(np.dot(dirn[:2], radial)) >= 0 else "inward"
        frac = s / length
        top = s >= top_from
        ramp = _smoothstep(frac, 0.1, 0.6) if spec.order == 0 else _smoothstep(frac, 0.05, 0.45)
        p_lat = 0.9 if top else _LATERAL_P.get(spec.order, 0.0) * ramp
        if facing == "inward":
            p_lat *= 0.25 + 1.5 * traits.inward
        if spec.state != "healthy":
            p_lat *= 0.5
        lateral = None
        if (spec.order < traits.max_order and rng.random() < p_lat and r >= 0.0018
                and n_done + len(queue) + len(stubs) < traits.max_branches):
            lateral = _lateral_spec(rng, spec, traits, s, length, p, r, t, dirn, facing, float(age_at[k]), next_id,
                                    top)
        if lateral is not None:
            queue.append(lateral)
            next_id += 1
            last_lateral = s
        elif (spec.order < traits.max_order and age_at[k] >= 0.35 and r >= 0.002 and rng.random() < traits.stub_prob
              and n_done + len(queue) + len(stubs) < traits.max_branches):
            stubs.append(_stub(rng, spec, s, p, r, t, dirn, facing, float(age_at[k]), next_id))
            next_id += 1
            last_lateral = s
        else:
            buds.append(Bud(s=float(s), position=p + r * dirn, direction=_unit(0.8 * dirn + 0.6 * t), facing=facing))
        p_leaf = traits.leaf_density * min(1.0, max(0.0, 1.6 - 1.1 * age_at[k]))
        if spec.state == "healthy" and p_leaf > 0 and leaf_rng.random() < p_leaf:
            leaves.append(_leaf(leaf_rng, traits, spec.id, s, frac, p, r, t, dirn))
    branch = Branch(id=spec.id, parent=spec.parent, order=spec.order, attach_s=spec.attach_s, points=pts,
                    radii=radii, state=spec.state, facing=spec.facing, rgba=young, buds=tuple(buds),
                    cut_end=spec.headed, ages=ages, rgba_old=old)
    out = [branch]
    # Dieback: the snag above a headed cane's top bud, or the last few cm of a healthy shoot tip.
    s_dead = None
    if spec.headed and spec.state != "dead" and len(node_s) and rng.random() < 0.6:
        s_dead = min(float(node_s[-1]) + 0.004, length - 0.008)
    elif spec.state == "healthy" and not spec.headed and rng.random() < traits.dieback_prob:
        s_dead = length - rng.uniform(0.03, 0.12) * traits.internode
        if s_dead < max(last_lateral + 0.01, 0.3 * length):
            s_dead = None
    if s_dead is not None and s_dead > last_lateral + 0.002 and n_done + len(queue) + len(stubs) < traits.max_branches:
        living, dead = _split_dieback(rng, branch, s_dead, next_id, spec.headed)
        next_id += 1
        out = [living, dead]
        leaves = [lf for lf in leaves if lf.s < s_dead]
    return out + stubs, leaves, next_id


def _flowers(rng: np.random.Generator, branches: list[Branch], count: int, kind: str) -> list[Flower]:
    """Return ``count`` blooms, buds or hips (``kind``) on the tips of healthy shoots without children."""
    parents = {b.parent for b in branches}
    tips = [b for b in branches if b.state == "healthy" and b.order >= 1 and b.kind == "shoot" and not b.cut_end
            and b.id not in parents]
    colour = _BLOOM_COLOURS[int(rng.integers(len(_BLOOM_COLOURS)))] if kind != "hip" else _HIP_COLOUR
    chosen = rng.permutation(len(tips))[: min(count, len(tips))] if tips else []
    out = []
    for i in sorted(int(c) for c in chosen):
        b = tips[i]
        if kind == "bloom":
            radius, petals = rng.uniform(0.025, 0.05), int(rng.integers(20, 41))
        elif kind == "bud":
            radius, petals = rng.uniform(0.007, 0.012), int(rng.integers(20, 41))
        else:
            radius, petals = rng.uniform(0.007, 0.012), 0
        out.append(Flower(branch_id=b.id, position=b.points[-1].copy(), axis=b.tangent_at(b.length), radius=radius,
                          kind=kind, rgba=colour, petals=petals))
    return out


def _scaled_to_height(branches: list[Branch], leaves: list[Leaf], flowers: list[Flower], height: float,
                      params: dict) -> PlantSkeleton:
    """Return the plant scaled uniformly so that its height is exactly ``height`` (m); radii keep their size."""
    scale = height / max(b.points[:, 2].max() for b in branches)

    def offsets(b: Branch, s: np.ndarray) -> np.ndarray:
        """Return (scale - 1) x the centreline points at arc lengths ``s``: radii do not scale, offsets keep."""
        arc = b.arc_length
        return (scale - 1.0) * np.column_stack([np.interp(s, arc, b.points[:, k]) for k in range(3)])

    leaves_of: dict[int, list[int]] = {}
    for k, lf in enumerate(leaves):
        leaves_of.setdefault(lf.branch_id, []).append(k)
    out_branches, out_leaves = [], list(leaves)
    for b in branches:
        buds = b.buds
        if buds:
            shift = offsets(b, np.array([u.s for u in buds]))
            buds = tuple(Bud(s=u.s * scale, position=u.position + d, direction=u.direction, facing=u.facing)
                         for u, d in zip(buds, shift, strict=True))
        out_branches.append(replace(b, attach_s=b.attach_s * scale, points=b.points * scale, buds=buds))
        own = leaves_of.get(b.id, [])
        if own:
            shift = offsets(b, np.array([leaves[k].s for k in own]))
            for k, d in zip(own, shift, strict=True):
                out_leaves[k] = replace(leaves[k], s=leaves[k].s * scale, position=leaves[k].position + d)
    return PlantSkeleton(
        branches=tuple(out_branches),
        leaves=tuple(out_leaves),
        flowers=tuple(replace(f, position=f.position * scale) for f in flowers),
        params=params,
    )


def generate_plant(
    rng: np.random.Generator,
    *,
    height: float | None = None,
    canes: int | None = None,
    max_order: int = 3,
    dead_prob: float | None = None,
    dry_prob: float | None = None,
    inward: float | None = None,
    leaf_density: float | None = None,
    flowers: int | None = None,
    thorn_density: float | None = None,
    max_branches: int = MAX_BRANCHES,
    season: str | float | None = None,
) -> PlantSkeleton:
    """Return a rose bush skeleton (plant frame, m) drawn from ``rng``; unset parameters are drawn too.

    ``height`` (m, default ~N(0.6, 0.2)), ``canes`` (basal canes, 3-10), ``max_order`` (1-4; 3: canes,
    laterals, sub-laterals and a 4th order), ``dead_prob`` / ``dry_prob`` (per cane), ``inward`` (0..1: how
    readily inward buds grow into shoots and canes lean across the centre), ``leaf_density`` (0..1: chance of a
    leaf at a node of young wood; default from the season), ``flowers`` (count of blooms, buds or hips, by
    season), ``thorn_density`` (prickles per metre), ``season`` (``SEASONS`` name or a foliage fraction 0..1).
    Phases: traits, basal canes and crown stumps, branches grown breadth first (nodes with buds, laterals,
    stubs and leaves; dieback tips), flowers on shoot tips, and a uniform scale to the exact height.
    """
    _check_arguments(rng, height, canes, max_order, dead_prob, dry_prob, inward, leaf_density, flowers,
                     thorn_density, max_branches, season)
    given = {"height": height, "canes": canes, "dead_prob": dead_prob, "dry_prob": dry_prob, "inward": inward,
             "leaf_density": leaf_density, "flowers": flowers, "thorn_density": thorn_density, "season": season}
    traits = _draw_traits(rng, given, max_order, max_branches)
    # Foliage and flowers draw from their own stream: a seed grows the same wood in every season.
    season_rng = np.random.default_rng(int(rng.integers(0, 2**63 - 1)))
    mesh_seed = int(rng.integers(0, 2**31 - 1))
    queue, branches = _basal_canes(rng, traits)
    leaves: list[Leaf] = []
    next_id = traits.canes + len(branches) + 1
    while queue:
        grown, branch_leaves, next_id = _grow_branch(rng, queue.popleft(), traits, queue, len(branches), next_id,
                                                     season_rng)
        branches.extend(grown)
        leaves.extend(branch_leaves)
    branches.sort(key=lambda b: b.id)
    flower_list = _flowers(season_rng, branches, traits.flowers, traits.flower_kind)
    params = {"height": traits.height, "canes": traits.canes, "max_order": max_order, "dead_prob": traits.dead_prob,
              "dry_prob": traits.dry_prob, "inward": traits.inward, "leaf_density": traits.leaf_density,
              "flowers": traits.flowers, "thorn_density": traits.thorn_density, "spread": traits.spread,
              "season": traits.season, "foliage": traits.foliage, "flower_kind": traits.flower_kind,
              "headed_frac": traits.headed_frac, "stub_prob": traits.stub_prob, "basal_stubs": traits.basal_stubs,
              "dieback_prob": traits.dieback_prob, "zigzag_deg": traits.zigzag_deg,
              "mesh_seed": mesh_seed, "generator": "rosebot.sim.plant/2"}
    return _scaled_to_height(branches, leaves, flower_list, traits.height, params)
