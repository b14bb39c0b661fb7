"""pytest helpers for rule authors: seeded plants with known features, ``assert_cuts`` and ``assert_agrees``.

A rule author tests a rule in their own repository, without the simulator::

    import my_rules  # noqa: F401  (registers the rule "shorten_canes")
    from rosebot.pruning.testing import assert_cuts, dead_cane, tall_cane

    def test_the_tall_cane_is_shortened():
        plant = tall_cane(seed=3)
        cane = plant.branch(plant.roles["tall"])
        assert_cuts("shorten_canes", plant, expect=[(cane.id, 2 / 3 * cane.length)])

    def test_a_dead_cane_is_left_to_the_dead_wood_rule():
        assert_cuts("shorten_canes", dead_cane(seed=3), expect="none")

The plants are hand-made, small and exact: :func:`crossing_pair`, :func:`inward_shoot`, :func:`dead_cane`,
:func:`tall_cane` and :func:`sample_bush` (all four features at once). Each is a :class:`Plant` (it satisfies
:class:`rosebot.pruning.PlantModel` with every feature: parent, state, buds, colour) in the plant frame (z up,
crown on the ground at the origin, metres) and carries ``expected``: the cuts a correct rule for its feature
makes, in the built-in rules' conventions (a basal cane is removed ``ROOT_CUT_M`` = 4 cm above the crown, a
shoot 25 mm out from its parent's surface, a tall cane where it first rises above 0.55 m). The seed varies
their size, lean and yaw, never the feature.

:func:`assert_agrees` compares a rule's cuts on a reconstruction with its cuts on the ground truth the way
``rosebot rules check`` does: every cut is placed on the ground-truth branch whose centreline passes nearest
its point, and two cuts are the same when on the same branch within ``MATCH_ALONG_M`` (3 cm) of arc.
:func:`like_reconstruction` makes a reconstruction-like copy of a plant (jittered, renumbered, knowing only
the branch tree and the colour) to run it on without the vision pipeline.

Pure: numpy only (no simulator, no pytest import); failures are ``AssertionError``s with readable messages.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rosebot.pruning.agreement import MATCH_ALONG_M, agreement, place_cut
from rosebot.pruning.bush import ROOT_CUT_M
from rosebot.pruning.cut import Cut, RuleResult, Tool
from rosebot.pruning.errors import PruningError
from rosebot.pruning.geometry import arc_length
from rosebot.pruning.plant import FEATURES, PlantModel
from rosebot.pruning.registry import run_rule
from rosebot.pruning.rule_set import RuleSet, RuleSetResult, load_rule_set, run_rule_set

__all__ = ["DEFAULT_TOOL", "HEIGHT_LIMIT_M", "MATCH_ALONG_M", "REMOVAL_OFFSET_M", "Branch", "Bud", "ExpectedCut",
           "Plant", "agreement", "assert_agrees", "assert_cuts", "crossing_pair", "dead_cane", "inward_shoot",
           "like_reconstruction", "moved", "place_cut", "run_cuts", "sample_bush", "tall_cane"]

#: Two cuts are the same cut when on the same ground-truth branch within this arc length (m).
#: The robot's cutter: 14 mm jaws, 1.5 mm lateral tolerance to spare.
DEFAULT_TOOL = Tool(0.014)
#: Where the tall cane's expected cut is: where it first rises above this height (m), height_limit's default.
HEIGHT_LIMIT_M = 0.55
#: A shoot is removed this far (m) out from its parent's surface (the built-in rules' ``offset_m``).
REMOVAL_OFFSET_M = 0.025
#: Centreline sample spacing of the hand-made plants (m).
STEP_M = 0.01
#: Bark colours (RGB 0..1): healthy is saturated green-brown, dead is grey-brown (dry_by_colour tells them apart).
HEALTHY_RGB = (0.36, 0.42, 0.14)
DEAD_RGB = (0.38, 0.34, 0.30)


# -- plants -----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Bud:
    """A dormant bud: arc length ``s`` (m) along its branch, ``position`` on the bark (m), ``facing``."""

    s: float
    position: np.ndarray
    facing: str  # "outward" or "inward" (relative to the bush's vertical axis)


@dataclass(frozen=True)
class Branch:
    """One branch: id, centreline (N, 3) m, radii (N,) m, colours (N, 3) RGB 0..1, parent id (0: the crown)."""

    id: int
    points: np.ndarray
    radii: np.ndarray
    colours: np.ndarray
    parent: int | None = 0
    state: str = "healthy"
    buds: tuple[Bud, ...] = ()

    def __post_init__(self) -> None:
        for name in ("points", "radii", "colours"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "buds", tuple(self.buds))

    @property
    def arc(self) -> np.ndarray:
        """Return the (N,) arc length (m) of every centreline sample from the branch's base."""
        return arc_length(self.points)

    @property
    def length(self) -> float:
        """Return the branch's length along its centreline (m)."""
        return float(self.arc[-1])

    @property
    def top(self) -> float:
        """Return the highest z of the centreline (m, the plant's frame)."""
        return float(self.points[:, 2].max())

    def point_at(self, s: float) -> np.ndarray:
        """Return the centreline point (3,) (m, the plant's frame) at arc length ``s`` (m, clamped)."""
        arc = self.arc
        s = float(np.clip(s, 0.0, arc[-1]))
        return np.array([np.interp(s, arc, self.points[:, k]) for k in range(3)])

    def radius_at(self, s: float) -> float:
        """Return the radius (m) at arc length ``s`` (m)."""
        return float(np.interp(s, self.arc, self.radii))


@dataclass(frozen=True)
class ExpectedCut:
    """A cut a correct rule makes: branch id, arc length ``s_m`` (m) from its base, the feature, and why."""

    branch_id: int
    s_m: float
    feature: str = ""
    why: str = ""


@dataclass(frozen=True)
class Plant:
    """A plant model (satisfies :class:`rosebot.pruning.PlantModel`): branches, z-up frame, features.

    The seeded plants also carry ``name`` (e.g. ``"tall_cane(seed=3)"``), ``roles`` (branch ids by what they
    are, e.g. ``{"tall": 1}``) and ``expected``: the cuts a correct rule for their feature makes.
    """

    branches: tuple[Branch, ...]
    frame: str = "plant"
    features: frozenset[str] = frozenset(FEATURES)
    name: str = "plant"
    roles: dict = field(default_factory=dict)
    expected: tuple[ExpectedCut, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "branches", tuple(self.branches))
        object.__setattr__(self, "features", frozenset(self.features))
        object.__setattr__(self, "roles", dict(self.roles))
        object.__setattr__(self, "expected", tuple(self.expected))

    def branch(self, branch_id: int) -> Branch:
        """Return the branch with id ``branch_id``; raise KeyError naming the ids otherwise."""
        for b in self.branches:
            if b.id == branch_id:
                return b
        raise KeyError(f"{self.name} has no branch {branch_id}; ids are {[b.id for b in self.branches]}")

    def expect(self, *features: str) -> tuple[ExpectedCut, ...]:
        """Return the expected cuts of the given features (all of them when none is given)."""
        return tuple(c for c in self.expected if not features or c.feature in features)

    def __repr__(self) -> str:
        return f"<Plant {self.name}: {len(self.branches)} branches, frame {self.frame!r}>"


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _curve(start: Sequence[float], end: Sequence[float], bow: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Return a centreline from ``start`` to ``end`` (m) bowed by ``bow`` at its middle, every ~STEP_M."""
    a, b, m = np.asarray(start, float), np.asarray(end, float), np.asarray(bow, float)
    ctrl = 0.5 * (a + b) + 2.0 * m  # a quadratic Bezier passing through the middle + bow
    n = max(3, int(np.ceil(np.linalg.norm(b - a) / STEP_M)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 2 * a + 2 * (1 - t) * t * ctrl + t ** 2 * b


def _buds(points: np.ndarray, radii: np.ndarray, every_m: float = 0.06) -> tuple[Bud, ...]:
    """Return buds every ``every_m`` along a centreline (plant frame), alternately facing out and in."""
    arc = arc_length(points)
    out = []
    for k, s in enumerate(np.arange(every_m, arc[-1] - 0.02, every_m)):
        p = np.array([np.interp(s, arc, points[:, i]) for i in range(3)])
        radial = np.array([p[0], p[1], 0.0])
        radial = radial / np.linalg.norm(radial) if np.linalg.norm(radial) > 1e-6 else np.array([1.0, 0.0, 0.0])
        facing = "outward" if k % 2 == 0 else "inward"
        d = radial if facing == "outward" else -radial
        out.append(Bud(float(s), p + float(np.interp(s, arc, radii)) * d, facing))
    return tuple(out)


class _Builder:
    """Collects branches in a local frame (outward = +x), turned by a yaw about the crown."""

    def __init__(self) -> None:
        self.branches: list[Branch] = []

    def add(self, points: np.ndarray, r0: float, r1: float, *, parent: int = 0, state: str = "healthy",
            yaw: float = 0.0, rgb: Sequence[float] | None = None) -> int:
        pts = np.asarray(points, dtype=float) @ _rot_z(yaw).T
        arc = arc_length(pts)
        radii = r0 + (r1 - r0) * arc / arc[-1]
        colour = np.asarray(rgb if rgb is not None else (HEALTHY_RGB if state == "healthy" else DEAD_RGB), float)
        bid = len(self.branches) + 1
        self.branches.append(Branch(bid, pts, radii, np.tile(colour, (len(pts), 1)), parent, state,
                                    _buds(pts, radii)))
        return bid

    def get(self, bid: int) -> Branch:
        return self.branches[bid - 1]


def _rng(seed: int) -> np.random.Generator:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PruningError(f"seed must be an integer >= 0, got {seed!r}")
    return np.random.default_rng(int(seed))


def _filler(b: _Builder, rng: np.random.Generator, yaw: float, height: float | None = None) -> int:
    """Add a healthy basal cane leaning outward (local +x), below 0.5 m; return its id."""
    h = float(rng.uniform(0.32, 0.46)) if height is None else height
    r0 = float(rng.uniform(0.0045, 0.0052))
    start = (0.045, 0.0, 0.0)
    end = (0.045 + float(rng.uniform(0.10, 0.16)), 0.0, h)
    return b.add(_curve(start, end, (0.01, 0.0, 0.0)), r0, 0.0022, yaw=yaw)


def _crossing_group(b: _Builder, rng: np.random.Generator, yaw: float) -> tuple[int, int, float]:
    """Add two basal canes that cross (the thinner rubs the thicker); return (strong id, weak id, weak's cut s)."""
    ra, rb = float(rng.uniform(0.0048, 0.0054)), float(rng.uniform(0.0033, 0.0038))
    ha, hb = float(rng.uniform(0.40, 0.47)), float(rng.uniform(0.36, 0.44))
    # Each cane lies in a vertical plane x = const (local frame), so where their side views cross the centrelines
    # pass exactly the planes' distance apart: just under the sum of their radii there (they rub).
    xa = 0.05
    a_pts = _curve((xa, -0.03, 0.0), (xa, 0.012, ha), (0.0, 0.004, 0.0))
    a = b.add(a_pts, ra, 0.0024, yaw=yaw)
    # The weak cane's radius where it meets the strong one is not known before its points: two passes.
    d = ra + rb - 0.0005
    for _ in range(2):
        b_pts = _curve((xa + d, 0.032, 0.0), (xa + d, -0.045, hb), (0.0, -0.004, 0.0))
        y_a = np.interp(b_pts[:, 2], a_pts[:, 2], a_pts[:, 1])
        k = int(np.argmin(np.abs(b_pts[:, 1] - y_a)))
        arc_b, arc_a = arc_length(b_pts), arc_length(a_pts)
        r_b = rb + (0.0022 - rb) * arc_b[k] / arc_b[-1]
        r_a = ra + (0.0024 - ra) * np.interp(b_pts[k, 2], a_pts[:, 2], arc_a) / arc_a[-1]
        d = float(r_a + r_b - 0.0005)
    weak = b.add(b_pts, rb, 0.0022, yaw=yaw)
    return a, weak, ROOT_CUT_M


def _inward_group(b: _Builder, rng: np.random.Generator, yaw: float) -> tuple[int, int, float]:
    """Add a cane leaning outward with a shoot growing from it toward the axis; return (cane, shoot, shoot's cut s)."""
    h = float(rng.uniform(0.40, 0.47))
    cane = b.add(_curve((0.045, 0.0, 0.0), (0.045 + float(rng.uniform(0.11, 0.14)), 0.0, h), (0.008, 0.0, 0.0)),
                 float(rng.uniform(0.0048, 0.0054)), 0.0024, yaw=yaw)
    parent = b.get(cane)
    s_att = float(rng.uniform(0.16, 0.21))
    base = parent.point_at(s_att)
    lean = np.deg2rad(float(rng.uniform(38.0, 55.0)))
    length = float(rng.uniform(0.12, 0.15))
    inward = -base[:2] / np.linalg.norm(base[:2])  # toward the crown, in the plant frame (already turned)
    tip = base + length * np.array([np.sin(lean) * inward[0], np.sin(lean) * inward[1], np.cos(lean)])
    shoot = b.add(_curve(base, tip), 0.0030, 0.0021, parent=cane)  # points already in the plant frame
    return cane, shoot, parent.radius_at(s_att) + REMOVAL_OFFSET_M


def _dead_group(b: _Builder, rng: np.random.Generator, yaw: float) -> tuple[int, float]:
    """Add a dead basal cane (grey bark, state dead); return (its id, its cut s)."""
    h = float(rng.uniform(0.30, 0.42))
    rgb = np.asarray(DEAD_RGB) + rng.uniform(-0.02, 0.02, 3)
    dead = b.add(_curve((0.045, 0.0, 0.0), (0.045 + float(rng.uniform(0.08, 0.13)), 0.0, h), (0.006, 0.0, 0.0)),
                 float(rng.uniform(0.0040, 0.0046)), 0.0023, state="dead", yaw=yaw, rgb=rgb)
    return dead, ROOT_CUT_M


def _tall_group(b: _Builder, rng: np.random.Generator, yaw: float) -> tuple[int, float]:
    """Add a basal cane rising above HEIGHT_LIMIT_M; return (its id, arc length where it first crosses it)."""
    h = float(rng.uniform(0.75, 0.90))
    tall = b.add(_curve((0.045, 0.0, 0.0), (0.045 + float(rng.uniform(0.05, 0.09)), 0.0, h), (0.01, 0.0, 0.0)),
                 float(rng.uniform(0.0052, 0.0058)), 0.0025, yaw=yaw)
    cane = b.get(tall)
    z, arc = cane.points[:, 2], cane.arc
    k = int(np.flatnonzero(z > HEIGHT_LIMIT_M)[0])
    s = float(arc[k - 1] + (HEIGHT_LIMIT_M - z[k - 1]) / (z[k] - z[k - 1]) * (arc[k] - arc[k - 1]))
    return tall, s


def crossing_pair(seed: int = 0) -> Plant:
    """Return a plant (plant frame, m) with two crossing basal canes; ``expected``: the thinner, 4 cm up."""
    rng = _rng(seed)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    b = _Builder()
    strong, weak, s = _crossing_group(b, rng, yaw)
    others = [_filler(b, rng, yaw + np.deg2rad(a)) for a in (130.0, 230.0)]
    return Plant(tuple(b.branches), name=f"crossing_pair(seed={seed})",
                 roles={"strong": strong, "weak": weak, "others": tuple(others)},
                 expected=(ExpectedCut(weak, s, "crossing", f"cane {weak} is the thinner of the two crossing canes "
                                                             f"({weak} and {strong}): removed at its base"),))


def inward_shoot(seed: int = 0) -> Plant:
    """Return a plant (plant frame, m) with a shoot growing toward the axis; ``expected``: it, 25 mm out."""
    rng = _rng(seed)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    b = _Builder()
    cane, shoot, s = _inward_group(b, rng, yaw)
    others = [_filler(b, rng, yaw + np.deg2rad(a)) for a in (120.0, 240.0)]
    return Plant(tuple(b.branches), name=f"inward_shoot(seed={seed})",
                 roles={"inward": shoot, "cane": cane, "others": tuple(others)},
                 expected=(ExpectedCut(shoot, s, "inward", f"shoot {shoot} grows from cane {cane} toward the bush's "
                                                           "axis: removed where it leaves the cane"),))


def dead_cane(seed: int = 0) -> Plant:
    """Return a plant (plant frame, m) with one dead basal cane; ``expected``: it, 4 cm above the crown."""
    rng = _rng(seed)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    b = _Builder()
    dead, s = _dead_group(b, rng, yaw)
    others = [_filler(b, rng, yaw + np.deg2rad(a)) for a in (120.0, 240.0)]
    return Plant(tuple(b.branches), name=f"dead_cane(seed={seed})", roles={"dead": dead, "others": tuple(others)},
                 expected=(ExpectedCut(dead, s, "dead", f"cane {dead} is dead: removed at its base"),))


def tall_cane(seed: int = 0) -> Plant:
    """Return a plant (plant frame, m) with one cane of 0.75-0.9 m, the rest below 0.5 m; ``expected``: at 0.55 m."""
    rng = _rng(seed)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    b = _Builder()
    tall, s = _tall_group(b, rng, yaw)
    others = [_filler(b, rng, yaw + np.deg2rad(a)) for a in (120.0, 240.0)]
    return Plant(tuple(b.branches), name=f"tall_cane(seed={seed})", roles={"tall": tall, "others": tuple(others)},
                 expected=(ExpectedCut(tall, s, "tall", f"cane {tall} rises to {b.get(tall).top:.3f} m: cut where "
                                                        f"it first crosses {HEIGHT_LIMIT_M} m"),))


def sample_bush(seed: int = 0) -> Plant:
    """Return a plant (plant frame, m) with all four features around its crown; ``expected``: one cut of each.

    Features ``"tall"``, ``"dead"``, ``"crossing"`` and ``"inward"`` (``plant.expect("tall")`` picks one). The
    shipped default rule set finds tall, inward and dead (by colour); the crossing pair is the gardener's.
    (Not ``test_bush``: pytest would collect an imported ``test_*`` function as a test.)
    """
    rng = _rng(seed)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    b = _Builder()
    tall, s_tall = _tall_group(b, rng, yaw)
    dead, s_dead = _dead_group(b, rng, yaw + np.deg2rad(72.0))
    strong, weak, s_weak = _crossing_group(b, rng, yaw + np.deg2rad(150.0))
    cane, shoot, s_shoot = _inward_group(b, rng, yaw + np.deg2rad(245.0))
    filler = _filler(b, rng, yaw + np.deg2rad(310.0))
    expected = (ExpectedCut(tall, s_tall, "tall", f"cane {tall} rises above {HEIGHT_LIMIT_M} m"),
                ExpectedCut(dead, s_dead, "dead", f"cane {dead} is dead"),
                ExpectedCut(weak, s_weak, "crossing", f"cane {weak} is the thinner of a crossing pair"),
                ExpectedCut(shoot, s_shoot, "inward", f"shoot {shoot} grows toward the axis"))
    return Plant(tuple(b.branches), name=f"sample_bush(seed={seed})",
                 roles={"tall": tall, "dead": dead, "strong": strong, "weak": weak, "cane": cane, "inward": shoot,
                        "others": (filler,)}, expected=expected)


def moved(plant: PlantModel, T: np.ndarray, frame: str = "world") -> Plant:
    """Return a copy of any plant model moved by ``T`` (4x4, plant frame -> ``frame``; keep z up), with its features."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise PruningError(f"T must be a 4x4 transform, got shape {T.shape}")
    R, t = T[:3, :3], T[:3, 3]

    def go(p: np.ndarray) -> np.ndarray:
        return np.asarray(p, dtype=float) @ R.T + t

    branches = []
    for br in plant.branches:
        buds = tuple(Bud(float(u.s), go(u.position), str(u.facing)) for u in getattr(br, "buds", ()) or ())
        branches.append(Branch(int(br.id), go(br.points), np.asarray(br.radii, float), np.asarray(br.colours, float),
                               br.parent, str(getattr(br, "state", "healthy")), buds))
    extra = {k: getattr(plant, k) for k in ("name", "roles", "expected") if isinstance(plant, Plant)}
    return Plant(tuple(branches), frame, frozenset(plant.features), **extra)


def like_reconstruction(plant: PlantModel, seed: int = 0, *, noise_m: float = 0.002, radius_noise: float = 0.1,
                        features: Iterable[str] = ("parent", "colour")) -> Plant:
    """Return a reconstruction-like copy (same frame, m): jittered points and radii, new ids, fewer features.

    Every centreline moves by a smooth seeded displacement of about ``noise_m`` (m): an offset plus two waves
    of 0.1-0.3 m along the branch (stereo errors are smooth after the skeleton is fitted; white noise per
    sample would lengthen every branch instead), every radius by a factor ``1 + N(0, radius_noise)``; ids are
    renumbered from 101 in a seeded order (so a test cannot lean on them) and ``features`` are those kept (a
    stereo reconstruction knows the branch tree and the colour).
    """
    rng = _rng(seed)
    keep = frozenset(features) & frozenset(plant.features)
    src = list(plant.branches)
    new_id = {int(src[i].id): 101 + k for k, i in enumerate(rng.permutation(len(src)))}
    branches = []
    for br in src:
        pts = np.asarray(br.points, float)
        arc = arc_length(pts)[:, None]
        wave = rng.normal(0.0, noise_m, 3)[None, :]
        for _ in range(2):
            wavelength, phase = rng.uniform(0.1, 0.3), rng.uniform(0.0, 2 * np.pi)
            wave = wave + np.sin(2 * np.pi * arc / wavelength + phase) * rng.normal(0.0, noise_m, 3)[None, :]
        pts = pts + wave
        radii = np.maximum(np.asarray(br.radii, float) * (1.0 + rng.normal(0.0, radius_noise, len(br.radii))), 5e-4)
        parent = new_id.get(int(br.parent), 0) if br.parent is not None else None
        branches.append(Branch(new_id[int(br.id)], pts, radii, np.asarray(br.colours, float), parent,
                               str(getattr(br, "state", "healthy")),
                               tuple(getattr(br, "buds", ()) or ()) if "buds" in keep else ()))
    name = getattr(plant, "name", "plant")
    return Plant(tuple(branches), str(plant.frame), keep, name=f"like_reconstruction({name}, seed={seed})")


# -- running a rule and judging its cuts --------------------------------------------------------------

def _resolve(rule: object, params: dict) -> tuple[str, RuleSet | None, str | None]:
    """Return (label, rule set or None, rule name or None) of a rule name, a RuleSet or a TOML path."""
    if isinstance(rule, RuleSet):
        if params:
            raise PruningError(f"parameters {sorted(params)} are for one rule; a rule set sets its own")
        return f"rule set {rule.name!r}", rule, None
    if isinstance(rule, Path) or (isinstance(rule, str) and (rule.endswith(".toml") or Path(rule).is_file())):
        if params:
            raise PruningError(f"parameters {sorted(params)} are for one rule; the rule set {str(rule)!r} sets its own")
        rs = load_rule_set(rule)
        return f"rule set {rs.name!r} ({rule})", rs, None
    if isinstance(rule, str):
        return f"rule {rule!r}", None, rule
    raise PruningError(f"rule must be a rule name, a RuleSet or a rule-set TOML path, got {type(rule).__name__}")


def run_cuts(rule: object, plant: PlantModel, tool: Tool | None = None, **params
             ) -> tuple[tuple[Cut, ...], RuleResult | RuleSetResult]:
    """Return (cuts in the plant's frame, the full result) of a rule name, a RuleSet or a rule-set TOML path."""
    _, rule_set, name = _resolve(rule, params)
    tool = DEFAULT_TOOL if tool is None else tool
    if rule_set is not None:
        result = run_rule_set(rule_set, plant, tool)
    else:
        result = run_rule(name, plant, tool, **params)
    return tuple(result.cuts), result


def _notes(result: RuleResult | RuleSetResult) -> list[str]:
    if isinstance(result, RuleSetResult):
        return [f"{r}: {'plant' if b is None else f'branch {b}'}: {t}" for r, b, t in result.notes]
    return [f"{'plant' if b is None else f'branch {b}'}: {t}" for b, t in result.notes]


def _describe(c: Cut) -> str:
    reason = c.reason if len(c.reason) <= 90 else c.reason[:87] + "..."
    return f"branch {c.branch_id} at s={c.s_m:.3f} m ({c.rule}: {reason})"


def _expected_items(expect: object) -> list[tuple[int, float | None]]:
    if expect is None or (isinstance(expect, str) and expect.lower() == "none"):
        return []
    if isinstance(expect, str):
        raise PruningError(f"expect must be branch ids, (branch id, s) pairs, ExpectedCuts or 'none', got {expect!r}")
    bare_pair = (isinstance(expect, tuple) and len(expect) == 2 and isinstance(expect[0], (int, np.integer))
                 and isinstance(expect[1], (float, np.floating)))  # (3, 0.21): one pair; (3, 5): two ids
    if isinstance(expect, (ExpectedCut, int, np.integer)) or bare_pair:
        expect = [expect]
    out: list[tuple[int, float | None]] = []
    for item in expect:
        if isinstance(item, ExpectedCut):
            out.append((int(item.branch_id), float(item.s_m)))
        elif isinstance(item, (int, np.integer)) and not isinstance(item, bool):
            out.append((int(item), None))
        elif isinstance(item, (tuple, list)) and len(item) == 2:
            out.append((int(item[0]), float(item[1])))
        else:
            raise PruningError(f"expect: {item!r} is not a branch id, a (branch id, s) pair or an ExpectedCut")
    return out


def assert_cuts(rule: object, plant: PlantModel, expect: object = "none", tool: Tool | None = None, *,
                along_m: float = MATCH_ALONG_M, **params) -> RuleResult | RuleSetResult:
    """Return the rule's result on ``plant`` after asserting it cuts exactly ``expect``; raise AssertionError.

    ``rule``: a registered rule's name (``params`` are its parameters), a :class:`RuleSet` or a rule-set TOML
    path. ``expect``: ``"none"``; branch ids (each cut once, anywhere on it); ``(branch id, s)`` pairs or
    :class:`ExpectedCut` s (a cut on that branch within ``along_m`` (m) of arc length ``s``). Every expected
    cut must be found and no other cut made; the message lists what was cut, what was expected, and the
    rule's notes. ``tool`` defaults to :data:`DEFAULT_TOOL` (14 mm jaws).
    """
    __tracebackhide__ = True  # pytest shows the failing test's line, not this helper's
    label, _, _ = _resolve(rule, params)
    wanted = _expected_items(expect)
    cuts, result = run_cuts(rule, plant, tool, **params)
    pairs = sorted((0.0 if s is None else abs(c.s_m - s), j, i) for j, (bid, s) in enumerate(wanted)
                   for i, c in enumerate(cuts) if c.branch_id == bid and (s is None or abs(c.s_m - s) <= along_m))
    used_c, used_w = set(), set()
    for _, j, i in pairs:
        if i not in used_c and j not in used_w:
            used_c.add(i)
            used_w.add(j)
    missing = [w for j, w in enumerate(wanted) if j not in used_w]
    extra = [c for i, c in enumerate(cuts) if i not in used_c]
    if not missing and not extra:
        return result
    name = getattr(plant, "name", type(plant).__name__)
    lines = [f"{label} on {name}: cut {len(cuts)}, expected {len(wanted) or 'none'}"]
    lines.append("  cut:" if cuts else "  cut: nothing")
    lines += [f"    {'ok ' if i in used_c else 'XX '} {_describe(c)}" for i, c in enumerate(cuts)]
    lines.append("  expected:" if wanted else "  expected: no cut")
    for j, (bid, s) in enumerate(wanted):
        where = "anywhere" if s is None else f"at s={s:.3f} +- {along_m:.3f} m"
        hint = ""
        if j not in used_w:
            near = sorted((abs(c.s_m - (s or 0.0)), c.s_m) for c in cuts if c.branch_id == bid)
            hint = (f"  <- missing; the nearest cut on branch {bid} is at s={near[0][1]:.3f} m"
                    if near and s is not None else "  <- missing: no cut on that branch")
        lines.append(f"    {'ok ' if j in used_w else 'XX '} branch {bid} {where}{hint}")
    if extra:
        lines.append(f"  unexpected: {', '.join(f'branch {c.branch_id} at s={c.s_m:.3f} m' for c in extra)}")
    notes = _notes(result)
    if notes:
        lines.append("  the rule's notes:")
        lines += [f"    {n}" for n in notes[:12]] + ([f"    ... {len(notes) - 12} more"] if len(notes) > 12 else [])
    raise AssertionError("\n".join(lines))


def assert_agrees(rule: object, ground_truth: PlantModel, reconstructed: PlantModel, min_f1: float = 0.8,
                  tool: Tool | None = None, *, T_truth_reconstructed: np.ndarray | None = None, **params) -> dict:
    """Return :func:`agreement` of the rule's cuts on ``reconstructed`` vs on ``ground_truth``; assert F1 >= min_f1.

    Both plants in z-up frames; ``T_truth_reconstructed`` (4x4) maps the reconstruction's frame into the ground
    truth's (identity by default). The AssertionError lists the cuts found on one side only, placed on the
    ground truth's branches (id, s in m).
    """
    __tracebackhide__ = True
    if not 0.0 <= float(min_f1) <= 1.0:
        raise PruningError(f"min_f1 must be in [0, 1], got {min_f1!r}")
    label, _, _ = _resolve(rule, params)
    chosen, _ = run_cuts(rule, reconstructed, tool, **params)
    truth, truth_result = run_cuts(rule, ground_truth, tool, **params)
    got = agreement(chosen, truth, ground_truth, T_truth_reconstructed)
    if got["f1"] >= float(min_f1):
        return got
    matched_a = {i for i, _ in got["matches"]}
    matched_b = {j for _, j in got["matches"]}
    name_r = getattr(reconstructed, "name", type(reconstructed).__name__)
    name_t = getattr(ground_truth, "name", type(ground_truth).__name__)

    def where(placed: tuple) -> str:
        return "no branch" if placed[0] is None else f"branch {placed[0]} at s={placed[1]:.3f} m"

    lines = [f"{label}: cuts on {name_r} agree with those on {name_t} at F1 {got['f1']:.2f} < {min_f1:.2f} "
             f"(precision {got['precision']:.2f}, recall {got['recall']:.2f}: {got['matched']} matched of "
             f"{got['chosen']} chosen and {got['truth']} on the ground truth; same cut = same ground-truth branch "
             f"within {MATCH_ALONG_M:.2f} m)"]
    only_r = [f"    {chosen[i].rule}: {where(p)} (off the centreline by {p[2]:.3f} m)"
              for i, p in enumerate(got["placed_chosen"]) if i not in matched_a]
    only_t = [f"    {truth[j].rule}: {where(p)}" for j, p in enumerate(got["placed_truth"]) if j not in matched_b]
    if only_r:
        lines += ["  cut on the reconstruction only:"] + only_r
    if only_t:
        lines += ["  cut on the ground truth only:"] + only_t
    raise AssertionError("\n".join(lines))
