"""The exact ground truth of a rose bush: branches as 3D polylines with a radius per sample, buds, leaves.

Frames and units: every position is in the *plant frame* (metres): origin at the crown on the ground,
z up; a scene places the plant frame in the world with ``PlantGeometry.position`` and ``yaw`` (see
:func:`plant_pose`). Branch ids are >= 1; a basal cane's parent is ``CROWN`` (0); the root piece of a
part cut off the plant has parent ``DETACHED`` (-1). ``attach_s`` is the arc length (m) along the parent
where a branch starts; its first point lies on the parent's centreline there.

Every piece of wood is a branch with its ``state``: an old pruning stub is a short branch of kind ``"stub"``
ending in a cut (``cut_end``), usually dead or dry; a dieback tip is a dead branch of kind ``"dieback"`` that
continues its living parent from the parent's last point (``attach_s`` = the parent's length, same order), so
the pruning rules see dead wood where it is and the segmentation labels it with its own id.

Saved as JSON (``rosebot.plant/2``) with :meth:`PlantSkeleton.save` / :meth:`PlantSkeleton.load`; files of
``rosebot.plant/1`` (before kinds, cut ends, wood ages and flower petals) still load, with the defaults.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rosebot.control.accuracy import project_to_centreline
from rosebot.sim.errors import SimError, check_choice

__all__ = [
    "BRANCH_KINDS",
    "BRANCH_STATES",
    "FLOWER_KINDS",
    "CROWN",
    "DETACHED",
    "FACINGS",
    "Branch",
    "Bud",
    "Flower",
    "Leaf",
    "PlantSkeleton",
    "plant_pose",
]

CROWN = 0
DETACHED = -1
#: Health of a branch: healthy (green to red-brown), dry (tan, brittle) or dead (dark brown/grey).
BRANCH_STATES = ("healthy", "dry", "dead")
#: What a branch is: a growing shoot (cane, lateral, ...), an old pruning stub, or the dead tip of a shoot.
BRANCH_KINDS = ("shoot", "stub", "dieback")
#: Which way a bud (or the shoot grown from it) points relative to the plant's vertical axis.
FACINGS = ("outward", "inward", "basal")
#: What sits at a shoot tip: an open bloom, a flower bud (spring), or a hip (autumn, winter).
FLOWER_KINDS = ("bloom", "hip", "bud")
FORMAT = "rosebot.plant/2"
#: Older formats :meth:`PlantSkeleton.from_dict` still reads.
READ_FORMATS = ("rosebot.plant/1", FORMAT)


def _vec3(v: object, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SimError(f"{name} must be a finite 3-vector (m), got {a!r}")
    return a


def _unit(v: object, name: str) -> np.ndarray:
    a = _vec3(v, name)
    n = float(np.linalg.norm(a))
    if n < 1e-9:
        raise SimError(f"{name} must be a non-zero direction, got {a!r}")
    return a if abs(n - 1.0) < 1e-12 else a / n  # idempotent, so JSON round trips are exact


def _rgba(v: object, name: str) -> tuple[float, float, float, float]:
    a = tuple(float(x) for x in v)  # type: ignore[union-attr]
    if len(a) != 4 or not all(0.0 <= x <= 1.0 for x in a):
        raise SimError(f"{name} must be 4 floats in [0, 1] (r, g, b, a), got {a!r}")
    return a  # type: ignore[return-value]


@dataclass(frozen=True)
class Bud:
    """A dormant bud on a branch: position on the bark and facing direction (plant frame, m)."""

    s: float
    position: np.ndarray
    direction: np.ndarray
    facing: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, "Bud.position"))
        object.__setattr__(self, "direction", _unit(self.direction, "Bud.direction"))
        check_choice("Bud.facing", self.facing, FACINGS[:2])
        if not np.isfinite(self.s) or self.s < 0:
            raise SimError(f"Bud.s must be a non-negative arc length (m), got {self.s!r}")

    def to_dict(self) -> dict:
        """Return the bud as a JSON-ready dict (m)."""
        return {"s": float(self.s), "position": self.position.tolist(), "direction": self.direction.tolist(),
                "facing": self.facing}

    @classmethod
    def from_dict(cls, d: dict) -> Bud:
        """Return a Bud from :meth:`to_dict`'s dict."""
        return cls(s=float(d["s"]), position=d["position"], direction=d["direction"], facing=d["facing"])


@dataclass(frozen=True)
class Leaf:
    """A compound rose leaf at arc length ``s`` of a branch: petiole base, axis and blade normal (m)."""

    branch_id: int
    s: float
    position: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    length: float
    leaflets: int
    rgba: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, "Leaf.position"))
        object.__setattr__(self, "axis", _unit(self.axis, "Leaf.axis"))
        object.__setattr__(self, "normal", _unit(self.normal, "Leaf.normal"))
        object.__setattr__(self, "rgba", _rgba(self.rgba, "Leaf.rgba"))
        if not (self.length > 0):
            raise SimError(f"Leaf.length must be positive (m), got {self.length!r}")
        if int(self.leaflets) not in (1, 3, 5, 7):
            raise SimError(f"Leaf.leaflets must be one of 1, 3, 5, 7, got {self.leaflets!r}")

    def to_dict(self) -> dict:
        """Return the leaf as a JSON-ready dict (m)."""
        return {"branch_id": int(self.branch_id), "s": float(self.s), "position": self.position.tolist(),
                "axis": self.axis.tolist(), "normal": self.normal.tolist(), "length": float(self.length),
                "leaflets": int(self.leaflets), "rgba": list(self.rgba)}

    @classmethod
    def from_dict(cls, d: dict) -> Leaf:
        """Return a Leaf from :meth:`to_dict`'s dict."""
        return cls(branch_id=int(d["branch_id"]), s=float(d["s"]), position=d["position"], axis=d["axis"],
                   normal=d["normal"], length=float(d["length"]), leaflets=int(d["leaflets"]),
                   rgba=tuple(d["rgba"]))


@dataclass(frozen=True)
class Flower:
    """A bloom, flower bud or hip (``kind``, see ``FLOWER_KINDS``) at a branch tip: centre, axis, radius (m).

    ``petals`` is the bloom's petal count (a bud's when it opens); hips have none left.
    """

    branch_id: int
    position: np.ndarray
    axis: np.ndarray
    radius: float
    kind: str
    rgba: tuple[float, float, float, float]
    petals: int = 17

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, "Flower.position"))
        object.__setattr__(self, "axis", _unit(self.axis, "Flower.axis"))
        object.__setattr__(self, "rgba", _rgba(self.rgba, "Flower.rgba"))
        check_choice("Flower.kind", self.kind, FLOWER_KINDS)
        if not (self.radius > 0):
            raise SimError(f"Flower.radius must be positive (m), got {self.radius!r}")
        if isinstance(self.petals, bool) or not isinstance(self.petals, (int, np.integer)) or self.petals < 0:
            raise SimError(f"Flower.petals must be a non-negative integer, got {self.petals!r}")

    def to_dict(self) -> dict:
        """Return the flower as a JSON-ready dict (m)."""
        return {"branch_id": int(self.branch_id), "position": self.position.tolist(), "axis": self.axis.tolist(),
                "radius": float(self.radius), "kind": self.kind, "rgba": list(self.rgba), "petals": int(self.petals)}

    @classmethod
    def from_dict(cls, d: dict) -> Flower:
        """Return a Flower from :meth:`to_dict`'s dict (``rosebot.plant/1`` dicts have no petals: 17)."""
        return cls(branch_id=int(d["branch_id"]), position=d["position"], axis=d["axis"],
                   radius=float(d["radius"]), kind=d["kind"], rgba=tuple(d["rgba"]), petals=int(d.get("petals", 17)))


@dataclass(frozen=True)
class Branch:
    """One branch: centreline ``points`` (N, 3) in the plant frame (m), ``radii`` (N,) (m), topology, state.

    ``order`` is 0 for a basal cane, 1 for a lateral, 2 for a sub-lateral, ... (a dieback tip has its parent's
    order: it is the same axis); ``facing`` says whether the bud it grew from faced outward or inward
    (``'basal'`` for canes); ``kind`` is one of ``BRANCH_KINDS``; ``cut_end`` is True when the branch ends in
    a pruning cut instead of a tapering tip. ``rgba`` is its bark colour where its wood is youngest;
    ``ages`` (N,), when given, is the wood age of every sample in [0, 1] (0: this season's growth, 1: the
    oldest wood) and ``rgba_old`` the bark colour at age 1: the colour of a sample is their mix (see
    :attr:`colours`). Without ``ages`` the branch has one colour.
    """

    id: int
    parent: int
    order: int
    attach_s: float
    points: np.ndarray
    radii: np.ndarray
    state: str = "healthy"
    facing: str = "basal"
    rgba: tuple[float, float, float, float] = (0.4, 0.3, 0.15, 1.0)
    buds: tuple[Bud, ...] = ()
    kind: str = "shoot"
    cut_end: bool = False
    ages: np.ndarray | None = None
    rgba_old: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        r = np.asarray(self.radii, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise SimError(f"Branch {self.id}: points must have shape (N>=2, 3) (m), got {pts.shape}")
        if r.shape != (len(pts),):
            raise SimError(f"Branch {self.id}: radii must have shape ({len(pts)},) (m), got {r.shape}")
        if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(r)) and np.all(r > 0)):
            raise SimError(f"Branch {self.id}: points must be finite and radii positive")
        if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) <= 0):
            raise SimError(f"Branch {self.id}: consecutive points must be distinct")
        if int(self.id) < 1:
            raise SimError(f"Branch.id must be >= 1, got {self.id}")
        if int(self.parent) < DETACHED or int(self.parent) == int(self.id):
            raise SimError(f"Branch {self.id}: parent must be {CROWN} (crown), {DETACHED} (detached) or "
                               f"another branch's id, got {self.parent}")
        if int(self.order) < 0:
            raise SimError(f"Branch {self.id}: order must be >= 0, got {self.order}")
        check_choice(f"Branch {self.id} state", self.state, BRANCH_STATES)
        check_choice(f"Branch {self.id} facing", self.facing, FACINGS)
        check_choice(f"Branch {self.id} kind", self.kind, BRANCH_KINDS)
        if not isinstance(self.cut_end, (bool, np.bool_)):
            raise SimError(f"Branch {self.id}: cut_end must be True or False, got {self.cut_end!r}")
        if self.ages is not None:
            ages = np.asarray(self.ages, dtype=np.float64)
            if ages.shape != (len(pts),) or not np.all((ages >= 0) & (ages <= 1)):
                raise SimError(f"Branch {self.id}: ages must be {len(pts)} values in [0, 1], got shape {ages.shape}")
            ages.setflags(write=False)
            object.__setattr__(self, "ages", ages)
        if self.rgba_old is not None:
            object.__setattr__(self, "rgba_old", _rgba(self.rgba_old, f"Branch {self.id} rgba_old"))
        pts.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "rgba", _rgba(self.rgba, f"Branch {self.id} rgba"))
        object.__setattr__(self, "cut_end", bool(self.cut_end))
        object.__setattr__(self, "buds", tuple(self.buds))

    @property
    def arc_length(self) -> np.ndarray:
        """Return the (N,) cumulative arc length (m) of every point from the branch's base."""
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))])

    @property
    def length(self) -> float:
        """Return the branch's length along its centreline (m)."""
        return float(self.arc_length[-1])

    def point_at(self, s: float) -> tuple[np.ndarray, float]:
        """Return the centreline point (plant frame, m) and radius (m) at arc length ``s`` (clamped)."""
        arc = self.arc_length
        s = float(np.clip(s, 0.0, arc[-1]))
        p = np.array([np.interp(s, arc, self.points[:, k]) for k in range(3)])
        return p, float(np.interp(s, arc, self.radii))

    def tangent_at(self, s: float) -> np.ndarray:
        """Return the unit centreline tangent (plant frame) at arc length ``s``."""
        arc = self.arc_length
        i = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(arc) - 2))
        d = self.points[i + 1] - self.points[i]
        return d / np.linalg.norm(d)

    def project(self, point: np.ndarray) -> tuple[float, float]:
        """Return (arc length s (m), distance (m)) of the centreline point nearest to ``point`` (plant frame).

        The one centreline projection of rosebot: :func:`rosebot.control.accuracy.project_to_centreline`.
        """
        s, dist, _ = project_to_centreline(self.points, self.radii, _vec3(point, "point"))
        return s, dist

    @property
    def colours(self) -> np.ndarray:
        """Return the bark colour of every centreline sample, (N, 3) RGB in [0, 1]: young to old wood by ``ages``."""
        young = np.asarray(self.rgba[:3], dtype=float)
        if self.ages is None:
            return np.tile(young, (len(self.points), 1))
        old = np.asarray((self.rgba_old or self.rgba)[:3], dtype=float)
        a = self.ages[:, None]
        return (1.0 - a) * young + a * old

    def to_dict(self) -> dict:
        """Return the branch as a JSON-ready dict (m)."""
        d = {"id": int(self.id), "parent": int(self.parent), "order": int(self.order),
             "attach_s": float(self.attach_s), "state": self.state, "facing": self.facing,
             "rgba": list(self.rgba), "points": self.points.tolist(), "radii": self.radii.tolist(),
             "buds": [b.to_dict() for b in self.buds], "kind": self.kind, "cut_end": bool(self.cut_end)}
        if self.ages is not None:
            d["ages"] = self.ages.tolist()
        if self.rgba_old is not None:
            d["rgba_old"] = list(self.rgba_old)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Branch:
        """Return a Branch from :meth:`to_dict`'s dict (``rosebot.plant/1`` dicts: a shoot, one colour)."""
        return cls(id=int(d["id"]), parent=int(d["parent"]), order=int(d["order"]), attach_s=float(d["attach_s"]),
                   points=np.asarray(d["points"], dtype=np.float64), radii=np.asarray(d["radii"], dtype=np.float64),
                   state=d["state"], facing=d["facing"], rgba=tuple(d["rgba"]),
                   buds=tuple(Bud.from_dict(b) for b in d.get("buds", [])), kind=d.get("kind", "shoot"),
                   cut_end=bool(d.get("cut_end", False)),
                   ages=None if d.get("ages") is None else np.asarray(d["ages"], dtype=np.float64),
                   rgba_old=None if d.get("rgba_old") is None else tuple(d["rgba_old"]))


@dataclass(frozen=True)
class PlantSkeleton:
    """A whole plant: its branches (ids >= 1), leaves and flowers, and how it was generated."""

    branches: tuple[Branch, ...]
    leaves: tuple[Leaf, ...] = ()
    flowers: tuple[Flower, ...] = ()
    #: Generator parameters (JSON-ready), e.g. seed, height, thorn density.
    params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        branches = tuple(self.branches)
        if len(branches) == 0:
            raise SimError("PlantSkeleton.branches is empty: a plant needs at least one branch")
        for i, b in enumerate(branches):
            if not isinstance(b, Branch):
                raise SimError(f"PlantSkeleton.branches[{i}] must be a Branch, got {type(b).__name__}")
        ids = [b.id for b in branches]
        if len(set(ids)) != len(ids):
            raise SimError(f"PlantSkeleton.branches has duplicate ids: {sorted(ids)}")
        known = set(ids) | {CROWN, DETACHED}
        for b in branches:
            if b.parent not in known:
                raise SimError(f"branch {b.id}: parent {b.parent} is not a branch of this plant; "
                                   f"ids are {sorted(ids)} (or {CROWN} crown, {DETACHED} detached)")
        object.__setattr__(self, "branches", branches)
        object.__setattr__(self, "leaves", tuple(self.leaves))
        object.__setattr__(self, "flowers", tuple(self.flowers))
        object.__setattr__(self, "params", dict(self.params))

    # -- the pruning layer's plant model (rosebot.pruning.PlantModel) ----------------------------------

    @property
    def frame(self) -> str:
        """Return the name of the frame the plant's points are in: the plant frame (z up, crown at the origin)."""
        return "plant"

    @property
    def features(self) -> frozenset[str]:
        """Return what the ground truth knows beyond geometry: parents, health state, buds, colour."""
        return frozenset({"parent", "state", "buds", "colour"})

    # -- lookups --------------------------------------------------------------------------------------

    @property
    def ids(self) -> list[int]:
        """Return the branch ids in storage order."""
        return [b.id for b in self.branches]

    def branch(self, branch_id: int) -> Branch:
        """Return the branch with id ``branch_id``."""
        for b in self.branches:
            if b.id == branch_id:
                return b
        raise SimError(f"branch_id={branch_id!r} is not a branch of this plant; ids are {self.ids}")

    def children(self, branch_id: int) -> list[Branch]:
        """Return the branches whose parent is ``branch_id`` (0 for the basal canes)."""
        return [b for b in self.branches if b.parent == branch_id]

    def descendants(self, branch_id: int) -> list[int]:
        """Return the ids of every branch below ``branch_id`` in the tree (children, their children, ...)."""
        out: list[int] = []
        stack = [branch_id]
        while stack:
            kids = [b.id for b in self.children(stack.pop())]
            out.extend(kids)
            stack.extend(kids)
        return out

    @property
    def height(self) -> float:
        """Return the plant's height: the highest centreline point above the crown (m)."""
        return float(max(b.points[:, 2].max() for b in self.branches))

    @property
    def max_order(self) -> int:
        """Return the highest branching order (0 = canes only)."""
        return max(b.order for b in self.branches)

    def points(self) -> np.ndarray:
        """Return all centreline samples as an (N, 5) array: x, y, z (plant frame, m), radius (m), branch id."""
        rows = [np.column_stack([b.points, b.radii, np.full(len(b.radii), b.id, dtype=np.float64)])
                for b in self.branches]
        return np.concatenate(rows, axis=0)

    def crossing_pairs(self, clearance: float = 0.005) -> list[tuple[int, int]]:
        """Return branch-id pairs (not parent/child) whose surfaces come within ``clearance`` (m) of each other."""
        from scipy.spatial import cKDTree

        pts = self.points()
        tree = cKDTree(pts[:, :3])
        max_r = float(pts[:, 3].max())
        pairs = tree.query_pairs(2 * max_r + clearance, output_type="ndarray")
        if len(pairs) == 0:
            return []
        a, b = pts[pairs[:, 0]], pts[pairs[:, 1]]
        close = np.linalg.norm(a[:, :3] - b[:, :3], axis=1) < a[:, 3] + b[:, 3] + clearance
        parent = {br.id: br.parent for br in self.branches}
        found: set[tuple[int, int]] = set()
        for ia, ib in zip(a[close, 4].astype(int), b[close, 4].astype(int), strict=True):
            if ia == ib or parent.get(ia) == ib or parent.get(ib) == ia:
                continue
            found.add((min(ia, ib), max(ia, ib)))
        return sorted(found)

    # -- editing --------------------------------------------------------------------------------------

    def cut(self, branch_id: int, point: Sequence[float], tolerance: float = 0.02
            ) -> tuple[PlantSkeleton, PlantSkeleton]:
        """Return (plant left standing, detached part) after cutting ``branch_id`` at ``point`` (plant frame, m).

        The branch is split at the centreline point nearest to ``point`` (which must lie within
        ``tolerance`` m of it): the lower piece keeps the id and ends at the cut; the upper piece (same
        id, parent ``DETACHED``) and every branch attached above the cut, with their descendants,
        leaves, flowers and buds, form the detached part.
        """
        b = self.branch(branch_id)
        s_cut, dist = b.project(np.asarray(point, dtype=np.float64))
        if dist > tolerance:
            raise SimError(f"point is {dist:.4f} m from branch {branch_id}'s centreline; it must be within "
                               f"tolerance={tolerance} m")
        arc = b.arc_length
        eps = 1e-4
        if s_cut >= arc[-1] - eps:
            raise SimError(f"point is at the tip of branch {branch_id} (s={s_cut:.4f} of {arc[-1]:.4f} m); "
                               "nothing would be cut off")
        p_cut, r_cut = b.point_at(s_cut)
        whole = s_cut <= eps  # cut at the very base: the whole branch and everything on it comes off
        removed = {c.id for c in self.children(branch_id) if whole or c.attach_s > s_cut}
        for cid in list(removed):
            removed.update(self.descendants(cid))
        upper_idx = arc > s_cut + eps
        a_cut = None if b.ages is None else float(np.interp(s_cut, arc, b.ages))
        upper = replace(b, parent=DETACHED, attach_s=0.0,
                        points=np.vstack([p_cut, b.points[upper_idx]]),
                        radii=np.concatenate([[r_cut], b.radii[upper_idx]]),
                        buds=tuple(replace(u, s=u.s - s_cut) for u in b.buds if u.s > s_cut),
                        ages=None if a_cut is None else np.concatenate([[a_cut], b.ages[upper_idx]]))
        keep_branches: list[Branch] = []
        if not whole:
            lower_idx = arc < s_cut - eps
            lower = replace(b, points=np.vstack([b.points[lower_idx], p_cut]),
                            radii=np.concatenate([b.radii[lower_idx], [r_cut]]),
                            buds=tuple(u for u in b.buds if u.s <= s_cut), cut_end=True,
                            ages=None if a_cut is None else np.concatenate([b.ages[lower_idx], [a_cut]]))
            keep_branches.append(lower)
        elif all(x.id == branch_id or x.id in removed for x in self.branches):
            raise SimError(f"cutting branch {branch_id} at its base would leave no branch on the plant")
        detached_branches: list[Branch] = [upper]
        for x in self.branches:
            if x.id == branch_id:
                continue
            (detached_branches if x.id in removed else keep_branches).append(x)

        def on_detached(bid: int, s: float) -> bool:
            return bid in removed or (bid == branch_id and s > s_cut)

        keep_leaves = tuple(lf for lf in self.leaves if not on_detached(lf.branch_id, lf.s))
        det_leaves = tuple(replace(lf, s=lf.s - s_cut) if lf.branch_id == branch_id else lf
                           for lf in self.leaves if on_detached(lf.branch_id, lf.s))
        tip_s = {x.id: x.length for x in self.branches}
        keep_flowers = tuple(f for f in self.flowers if not on_detached(f.branch_id, tip_s[f.branch_id]))
        det_flowers = tuple(f for f in self.flowers if on_detached(f.branch_id, tip_s[f.branch_id]))
        params = dict(self.params)
        cuts = list(params.get("cuts", []))
        cuts.append({"branch_id": int(branch_id), "s": float(s_cut)})
        params["cuts"] = cuts
        kept = PlantSkeleton(tuple(keep_branches), keep_leaves, keep_flowers, params)
        det_params = {k: self.params[k] for k in ("mesh_seed", "thorn_density") if k in self.params}
        det_params.update({"detached_from": int(branch_id), "cut_s": float(s_cut), "cut_point": p_cut.tolist()})
        detached = PlantSkeleton(tuple(detached_branches), det_leaves, det_flowers, det_params)
        return kept, detached

    # -- I/O ------------------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """Return the plant as a JSON-ready dict (plant frame, m)."""
        return {"format": FORMAT, "frame": "plant frame: crown at the origin, z up; metres",
                "params": self.params, "branches": [b.to_dict() for b in self.branches],
                "leaves": [lf.to_dict() for lf in self.leaves], "flowers": [f.to_dict() for f in self.flowers]}

    @classmethod
    def from_dict(cls, d: dict) -> PlantSkeleton:
        """Return a PlantSkeleton from :meth:`to_dict`'s dict."""
        if d.get("format") not in READ_FORMATS:
            raise SimError(f"plant format must be one of {list(READ_FORMATS)}, got {d.get('format')!r}")
        return cls(branches=tuple(Branch.from_dict(b) for b in d["branches"]),
                   leaves=tuple(Leaf.from_dict(x) for x in d.get("leaves", [])),
                   flowers=tuple(Flower.from_dict(x) for x in d.get("flowers", [])),
                   params=d.get("params", {}))

    def save(self, path: str | Path) -> None:
        """Write the plant as JSON at ``path``."""
        Path(path).write_text(json.dumps(self.to_dict(), separators=(",", ":")))

    @classmethod
    def load(cls, path: str | Path) -> PlantSkeleton:
        """Return the plant stored as JSON at ``path``."""
        p = Path(path)
        if not p.is_file():
            raise SimError(f"plant file {str(p)!r} does not exist")
        try:
            return cls.from_dict(json.loads(p.read_text()))
        except json.JSONDecodeError as e:
            raise SimError(f"plant file {str(p)!r} is not valid JSON: {e}") from e


def plant_pose(position: Iterable[float] = (0.55, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """Return the 4x4 pose of the plant frame in the world frame (m) for a crown at ``position``, ``yaw`` (rad)."""
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = _vec3(list(position), "position")
    return T
