"""Collision checks of the arm and cutter against obstacles the caller passes, with coal through Pinocchio.

The arm's geometry is Pinocchio's collision model built from the MJCF (``Robot.collision_model``); its
placements come from ``pinocchio.updateGeometryPlacements``. Obstacles are capsules (branch segments),
boxes (the mower) and half-spaces (the ground), all in the robot base frame (m). A cheap bounding-sphere
test picks the link/obstacle pairs that coal's narrow phase then decides. Static robot geometry (the base
cylinder, fixed to the universe) is not checked against obstacles: it cannot move into anything. Self
collisions are checked between the robot geoms MuJoCo would collide: those of different bodies neither
of which is the other's parent.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from rosebot.control.compliance import Compliance, Push, PushLimits, cantilever_compliance
from rosebot.control.errors import ControlError
from rosebot.control.robot import Robot

__all__ = [
    "CUTTER_JAW_GEOMS",
    "Box",
    "Capsule",
    "Collision",
    "CollisionWorld",
    "HalfSpace",
    "Obstacle",
    "Push",
    "PushLimits",
    "add_pushes",
    "branch_capsules",
    "transform_obstacle",
]

#: The two jaw geoms of the MJCF: the target branch must pass between them, so they may touch it.
CUTTER_JAW_GEOMS = ("fixed_jaw", "moving_blade")


def _vec3(name: str, value: object) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ControlError(f"{name} must be 3 finite numbers (m), got {value!r}")
    a.setflags(write=False)
    return a


def _check_name(cls: str, name: object) -> None:
    if not isinstance(name, str) or not name:
        raise ControlError(f"{cls}.name must be a non-empty string, got {name!r}")


@dataclass(frozen=True)
class Capsule:
    """A capsule obstacle: segment p0-p1 (base frame, m) swept by ``radius`` (m).

    With a ``compliance`` it is thin wood the arm may push aside, in a world with push limits
    (:class:`CollisionWorld`'s ``push``); without one, or in a world without limits, it is rigid.
    """

    name: str
    p0: np.ndarray
    p1: np.ndarray
    radius: float
    compliance: Compliance | None = None

    def __post_init__(self) -> None:
        _check_name("Capsule", self.name)
        object.__setattr__(self, "p0", _vec3("Capsule.p0", self.p0))
        object.__setattr__(self, "p1", _vec3("Capsule.p1", self.p1))
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ControlError(f"Capsule.radius must be positive (m), got {self.radius}")
        if self.compliance is not None and not isinstance(self.compliance, Compliance):
            raise ControlError(f"Capsule.compliance must be a Compliance or None, got "
                               f"{type(self.compliance).__name__}")

    def shape(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """Return the coal capsule and its placement in the base frame (z along p0 -> p1)."""
        d = self.p1 - self.p0
        length = float(np.linalg.norm(d))
        z = d / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
        return coal.Capsule(float(self.radius), length / 2), pin.SE3(R, (self.p0 + self.p1) / 2)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Return (centre (m), radius (m)) of a sphere holding the capsule."""
        return (self.p0 + self.p1) / 2, float(np.linalg.norm(self.p1 - self.p0) / 2 + self.radius)


@dataclass(frozen=True)
class Box:
    """A box obstacle: centre (base frame, m), half sizes (m), rotation (3x3, base frame)."""

    name: str
    center: np.ndarray
    half_size: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        _check_name("Box", self.name)
        object.__setattr__(self, "center", _vec3("Box.center", self.center))
        h = _vec3("Box.half_size", self.half_size)
        if not np.all(h > 0):
            raise ControlError(f"Box.half_size must be positive (m), got {h}")
        object.__setattr__(self, "half_size", h)
        R = np.array(self.rotation, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
            raise ControlError(f"Box.rotation must be a 3x3 rotation matrix, got {self.rotation!r}")
        R.setflags(write=False)
        object.__setattr__(self, "rotation", R)

    def shape(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """Return the coal box and its placement in the base frame."""
        return coal.Box(*(2 * self.half_size)), pin.SE3(np.array(self.rotation), np.array(self.center))

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Return (centre (m), radius (m)) of a sphere holding the box."""
        return np.array(self.center), float(np.linalg.norm(self.half_size))


@dataclass(frozen=True)
class HalfSpace:
    """A half-space obstacle: the solid points x with normal . x <= offset (base frame, m)."""

    name: str
    normal: np.ndarray
    offset: float

    def __post_init__(self) -> None:
        _check_name("HalfSpace", self.name)
        n = np.array(_vec3("HalfSpace.normal", self.normal))
        if np.linalg.norm(n) < 1e-9:
            raise ControlError("HalfSpace.normal must be a non-zero direction")
        n /= np.linalg.norm(n)
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)
        if not np.isfinite(self.offset):
            raise ControlError(f"HalfSpace.offset must be finite (m), got {self.offset}")

    def shape(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """Return the coal half-space and its (identity) placement."""
        return coal.Halfspace(np.array(self.normal), float(self.offset)), pin.SE3.Identity()


Obstacle = Capsule | Box | HalfSpace


def transform_obstacle(obstacle: Obstacle, T: np.ndarray) -> Obstacle:
    """Return ``obstacle`` in another frame: ``T`` (4x4, rigid) maps points of its frame into the new one (m)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9):
        raise ControlError(f"T must be a rigid 4x4 transform, got {T!r}")
    R, t = T[:3, :3], T[:3, 3]
    if isinstance(obstacle, Capsule):
        return Capsule(obstacle.name, R @ obstacle.p0 + t, R @ obstacle.p1 + t, obstacle.radius,
                       obstacle.compliance)
    if isinstance(obstacle, Box):
        return Box(obstacle.name, R @ obstacle.center + t, obstacle.half_size, R @ obstacle.rotation)
    if isinstance(obstacle, HalfSpace):
        n = R @ obstacle.normal
        return HalfSpace(obstacle.name, n, float(obstacle.offset + n @ t))
    raise ControlError(f"obstacle must be a Capsule, Box or HalfSpace, got {type(obstacle).__name__}")


def add_pushes(path: dict, pushes: Sequence[Push]) -> dict:
    """Return ``path`` (``{"max_force_n": N, "branches": {name: {deflection_m, force_n, strain}}}``, the most a path
    pushes so far) grown by the ``pushes`` of one more posture: the largest total force, each branch's largest."""
    path["max_force_n"] = max(path["max_force_n"], sum(p.force_n for p in pushes))
    for p in pushes:
        b = path["branches"].setdefault(p.obstacle, {"deflection_m": 0.0, "force_n": 0.0, "strain": 0.0})
        b["deflection_m"] = max(b["deflection_m"], p.deflection_m)
        b["force_n"] = max(b["force_n"], p.force_n)
        b["strain"] = max(b["strain"], p.strain)
    return path


@dataclass(frozen=True)
class Collision:
    """One contact found: the robot geom (``link``, an MJCF geom name) and the obstacle's name."""

    link: str
    obstacle: str

    def __str__(self) -> str:
        return f"{self.link} hits {self.obstacle}"


def branch_capsules(name: str, points: object, radii: object, transform: np.ndarray | None = None,
                    max_segments: int = 12, young_pa: float | None = None, break_strain: float | None = None,
                    min_push_arc_m: float = 0.01) -> list[Capsule]:
    """Return capsules (base frame, m) covering a branch centreline ``points`` (N, 3) with ``radii`` (N,).

    The polyline is resampled to at most ``max_segments`` pieces; each capsule takes the larger radius of
    its ends. ``transform`` (4x4) maps the points into the base frame first. All capsules share ``name``.
    With ``young_pa`` (Pa) and ``break_strain`` the branch is pushable wood clamped at ``points[0]``: each
    capsule starting at least ``min_push_arc_m`` from there gets the :func:`cantilever_compliance` of its start
    (the stiffest point of it) with the radius at the clamp (a tapered branch is no stiffer than that); nearer
    the clamp it stays rigid.
    """
    P = np.asarray(points, dtype=float)
    r = np.asarray(radii, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
        raise ControlError(f"points must be an (N >= 2, 3) array (m), got shape {P.shape}")
    if r.shape != (P.shape[0],) or not np.all(r > 0):
        raise ControlError(f"radii must be {P.shape[0]} positive radii (m), got shape {r.shape}")
    if (young_pa is None) != (break_strain is None):
        raise ControlError("young_pa and break_strain go together: give both (pushable wood) or neither (rigid)")
    if transform is not None:
        T = np.asarray(transform, dtype=float)
        if T.shape != (4, 4):
            raise ControlError(f"transform must be a 4x4 pose, got shape {T.shape}")
        P = P @ T[:3, :3].T + T[:3, 3]
    if max_segments < 1:
        raise ControlError(f"max_segments must be >= 1, got {max_segments}")
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    idx = np.unique(np.linspace(0, len(P) - 1, min(len(P), max_segments + 1)).round().astype(int))
    caps = []
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        compliance = None
        if young_pa is not None and arc[a] >= min_push_arc_m:
            compliance = cantilever_compliance(float(arc[a]), float(r[0]), young_pa, break_strain)
        caps.append(Capsule(name, P[a], P[b], float(r[a:b + 1].max()), compliance))
    return caps


def _geom_radius(g: coal.CollisionGeometry) -> float:
    """Return the radius (m) of a sphere about the geometry's origin that holds it."""
    if isinstance(g, coal.Capsule):
        return float(g.radius + g.halfLength)
    if isinstance(g, coal.Cylinder):
        return float(np.hypot(g.radius, g.halfLength))
    if isinstance(g, coal.Box):
        return float(np.linalg.norm(g.halfSide))
    if isinstance(g, coal.Sphere):
        return float(g.radius)
    g.computeLocalAABB()
    return float(max(np.linalg.norm(g.aabb_local.min_), np.linalg.norm(g.aabb_local.max_)))


def _tf(M: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(M.rotation, M.translation)


class CollisionWorld:
    """The arm's collision geometry against a fixed set of obstacles; ``check(q)`` lists what touches what."""

    def __init__(self, robot: Robot, obstacles: Sequence[Obstacle], margin: float = 0.0,
                 allowed: Iterable[tuple[str, str]] = (), self_collision: bool = True,
                 push: PushLimits | None = None) -> None:
        if not (np.isfinite(margin) and margin >= 0):
            raise ControlError(f"margin must be >= 0 (m), got {margin}")
        if push is not None and not isinstance(push, PushLimits):
            raise ControlError(f"push must be PushLimits or None, got {type(push).__name__}")
        #: With limits, capsules with a compliance may be pushed aside within them (see ``pushes``).
        self.push = push
        self.robot = robot
        self.margin = float(margin)
        self.self_collision = bool(self_collision)
        self.geom_model = robot.collision_model
        self.geom_data = pin.GeometryData(self.geom_model)
        objs = self.geom_model.geometryObjects
        #: Moving robot geoms (index into the geometry model, name, coal shape, bounding radius).
        self._links = [(i, o.name, o.geometry, _geom_radius(o.geometry))
                       for i, o in enumerate(objs) if o.parentJoint != 0]
        link_names = {name for _, name, _, _ in self._links}
        #: Robot geom pairs MuJoCo would collide: different bodies, neither the other's parent, not both static.
        body = [robot.model.frames[o.parentFrame].name for o in objs]
        parent = robot.body_parents
        pairs = [
            (a, b) for a in range(len(objs)) for b in range(a + 1, len(objs))
            if body[a] != body[b] and parent.get(body[a]) != body[b] and parent.get(body[b]) != body[a]
            and (objs[a].parentJoint != 0 or objs[b].parentJoint != 0)
        ] if self_collision else []
        self._geoms = [o.geometry for o in objs]
        self._names = [o.name for o in objs]
        radius = np.array([_geom_radius(g) for g in self._geoms])
        self._self_a = np.array([a for a, _ in pairs], dtype=int)
        self._self_b = np.array([b for _, b in pairs], dtype=int)
        self._self_reach = radius[self._self_a] + radius[self._self_b] if pairs else np.zeros(0)
        self._link_idx = np.array([i for i, _, _, _ in self._links], dtype=int)
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        for k, ob in enumerate(self.obstacles):
            if not isinstance(ob, (Capsule, Box, HalfSpace)):
                raise ControlError(f"obstacles[{k}] must be a Capsule, Box or HalfSpace, got {type(ob).__name__}")
        self.allowed = frozenset((str(a), str(b)) for a, b in allowed)
        for link, _ in self.allowed:
            if link not in link_names:
                raise ControlError(f"allowed link {link!r} is not a robot geom; geoms are {sorted(link_names)}")
        self._shapes = []
        #: Per obstacle: its Compliance where this world lets the arm push it, else None.
        self._soft: list[Compliance | None] = []
        centres, radii, planes = [], [], []
        for ob in self.obstacles:
            shape, M = ob.shape()
            self._shapes.append((ob.name, shape, _tf(M)))
            self._soft.append(ob.compliance if push is not None and isinstance(ob, Capsule) else None)
            if isinstance(ob, HalfSpace):
                centres.append(np.zeros(3))
                radii.append(np.inf)
                planes.append((np.array(ob.normal), ob.offset))
            else:
                c, r = ob.bounding_sphere()
                centres.append(c)
                radii.append(r)
                planes.append(None)
        self._centres = np.array(centres).reshape(-1, 3)
        self._radii = np.array(radii)
        self._plane_cols = [(j, p) for j, p in enumerate(planes) if p is not None]
        self._link_r = np.array([r for _, _, _, r in self._links])
        self._request = coal.CollisionRequest()
        self._request.security_margin = self.margin
        self._result = coal.CollisionResult()
        self._dist_request = coal.DistanceRequest()
        self._dist_result = coal.DistanceResult()

    def with_allowed(self, allowed: Iterable[tuple[str, str]]) -> CollisionWorld:
        """Return a copy of this world that also ignores the (robot geom, obstacle name) pairs ``allowed``."""
        return CollisionWorld(self.robot, self.obstacles, self.margin, set(self.allowed) | set(allowed),
                              self.self_collision, self.push)

    def with_margin(self, margin: float) -> CollisionWorld:
        """Return a copy of this world that keeps ``margin`` (m) of clearance instead of its own."""
        return CollisionWorld(self.robot, self.obstacles, margin, self.allowed, self.self_collision, self.push)

    def rigid(self) -> CollisionWorld:
        """Return this world with every obstacle rigid (no push limits): the arm may push nothing."""
        return CollisionWorld(self.robot, self.obstacles, self.margin, self.allowed, self.self_collision)

    def with_push(self, push: PushLimits | None) -> CollisionWorld:
        """Return this world with push limits ``push`` (None: every obstacle rigid)."""
        return CollisionWorld(self.robot, self.obstacles, self.margin, self.allowed, self.self_collision, push)

    @property
    def pushable(self) -> tuple[str, ...]:
        """Return the names of the obstacles this world lets the arm push (sorted)."""
        return tuple(sorted({name for (name, _, _), c in zip(self._shapes, self._soft, strict=True) if c}))

    def link_placements(self, q: object) -> dict[str, np.ndarray]:
        """Return {robot geom name: 4x4 pose in the base frame (m)} at joint angles ``q`` (rad)."""
        q = self.robot.check_q(q)
        pin.updateGeometryPlacements(self.robot.model, self.robot.data, self.geom_model, self.geom_data, q)
        return {name: self.geom_data.oMg[i].homogeneous for i, name, _, _ in self._links}

    def check(self, q: object, first_only: bool = False) -> list[Collision]:
        """Return every (robot geom, obstacle) contact at joint angles ``q`` (rad), closer than ``margin``.

        Pushable wood (with push limits) counts only when the push it takes is past the limits: then every
        link pushing a branch past its strain share or deflection limit, or every pushing link when the total
        force is too much.
        """
        hits, pushes = self._scan(q, first_only)
        if pushes and not (first_only and hits):
            hits += self._over_limits(pushes)
        return hits[:1] if first_only else hits

    def clearance(self, q: object, names: Iterable[str]) -> dict[str, float]:
        """Return {obstacle name: the least distance (m) from any moving robot geom to it} at ``q`` (rad), for
        each of ``names``; negative where they overlap (how deep, as far as the shapes can tell)."""
        q = self.robot.check_q(q)
        wanted = set(names)
        unknown = wanted - {name for name, _, _ in self._shapes}
        if unknown:
            raise ControlError(f"names must be obstacles of this world, got {sorted(unknown)}")
        pin.updateGeometryPlacements(self.robot.model, self.robot.data, self.geom_model, self.geom_data, q)
        oMg = self.geom_data.oMg
        out: dict[str, float] = {}
        for ob_name, ob_shape, ob_tf in self._shapes:
            if ob_name not in wanted:
                continue
            best = np.inf
            for i, _, shape, _ in self._links:
                self._dist_result.clear()
                best = min(best, float(coal.distance(shape, _tf(oMg[i]), ob_shape, ob_tf, self._dist_request,
                                                     self._dist_result)))
            out[ob_name] = best
        return out

    def pushes(self, q: object) -> list[Push]:
        """Return the branches the arm pushes at joint angles ``q`` (rad): deflection (m), force (N), clamp strain."""
        _, pushes = self._scan(q, first_only=False, hard=False)
        return self._per_branch(pushes)

    def push_path(self, qs: object) -> dict:
        """Return the most the (K, 6) joint path ``qs`` (rad) pushes wood: force in all (N), by branch (m, N)."""
        Q = np.asarray(qs, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != 6:
            raise ControlError(f"qs must be a (K, 6) array of joint angles (rad), got shape {Q.shape}")
        out = {"max_force_n": 0.0, "branches": {}}
        for q in Q:
            add_pushes(out, self.pushes(q))
        return out

    def _per_branch(self, pushes: list[tuple[str, str, float, Compliance]]) -> list[Push]:
        """Return one Push per branch: its largest deflection, force and strain over the capsules and links."""
        out: dict[str, Push] = {}
        for _, name, delta, c in pushes:
            f, e = c.stiffness_n_per_m * delta, c.strain_per_m * delta
            p = out.get(name)
            out[name] = Push(name, max(delta, p.deflection_m if p else 0.0), max(f, p.force_n if p else 0.0),
                             max(e, p.strain if p else 0.0))
        return list(out.values())

    def _over_limits(self, pushes: list[tuple[str, str, float, Compliance]]) -> list[Collision]:
        """Return the contacts of pushes past this world's limits (none when every push is within them)."""
        limits = self.push
        breaking = {name for _, name, delta, c in pushes
                    if c.strain_per_m * delta > limits.strain_fraction * c.break_strain
                    or delta > limits.max_deflection_m}
        too_hard = sum(p.force_n for p in self._per_branch(pushes)) > limits.max_force_n
        out, seen = [], set()
        for link, name, _, _ in pushes:
            if (too_hard or name in breaking) and (link, name) not in seen:
                seen.add((link, name))
                out.append(Collision(link, name))
        return out

    def _scan(self, q: object, first_only: bool, hard: bool = True) -> tuple[list[Collision], list]:
        """Return (contacts with rigid obstacles and the robot itself, pushes of pushable ones) at ``q`` (rad).

        A push is (robot geom, obstacle name, deflection needed to clear the margin (m), its Compliance).
        With ``hard`` False only the pushes are looked for.
        """
        q = self.robot.check_q(q)
        pin.updateGeometryPlacements(self.robot.model, self.robot.data, self.geom_model, self.geom_data, q)
        oMg = self.geom_data.oMg
        pos = np.array([M.translation for M in oMg])
        tfs: dict[int, coal.Transform3s] = {}

        def tf(i: int) -> coal.Transform3s:
            if i not in tfs:
                tfs[i] = _tf(oMg[i])
            return tfs[i]

        hits: list[Collision] = []
        pushes: list[tuple[str, str, float, Compliance]] = []
        if hard and len(self._self_a):
            d = np.linalg.norm(pos[self._self_a] - pos[self._self_b], axis=1)
            for k in np.nonzero(d <= self._self_reach + self.margin)[0]:
                a, b = int(self._self_a[k]), int(self._self_b[k])
                self._result.clear()
                if coal.collide(self._geoms[a], tf(a), self._geoms[b], tf(b), self._request, self._result):
                    hits.append(Collision(self._names[b], self._names[a]))
                    if first_only:
                        return hits, pushes
        if not self._shapes:
            return hits, pushes
        lp = pos[self._link_idx]
        near = np.linalg.norm(lp[:, None, :] - self._centres[None, :, :], axis=2) <= (
            self._link_r[:, None] + self._radii[None, :] + self.margin)
        for j, plane in self._plane_cols:
            near[:, j] = lp @ plane[0] - self._link_r <= plane[1] + self.margin
        seen: set[tuple[str, str]] = set()
        for a, j in zip(*np.nonzero(near), strict=True):
            i, link, shape, _ = self._links[a]
            ob_name, ob_shape, ob_tf = self._shapes[j]
            key = (link, ob_name)
            soft = self._soft[j]
            if key in self.allowed or (soft is None and (key in seen or not hard)):
                continue
            if soft is not None:
                self._dist_result.clear()
                dist = coal.distance(shape, tf(i), ob_shape, ob_tf, self._dist_request, self._dist_result)
                if dist < self.margin:
                    pushes.append((link, ob_name, float(self.margin - dist), soft))
                continue
            self._result.clear()
            if coal.collide(shape, tf(i), ob_shape, ob_tf, self._request, self._result):
                seen.add(key)
                hits.append(Collision(link, ob_name))
                if first_only:
                    break
        return hits, pushes

    def check_path(self, qs: object, first_only: bool = False) -> list[tuple[int, Collision]]:
        """Return (sample index, contact) for every distinct contact along the (K, 6) joint path ``qs`` (rad).

        With ``first_only`` the search stops at the first contact found, looking at every 8th sample
        before the others (a colliding path is then usually rejected after a few checks).
        """
        Q = np.asarray(qs, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != 6:
            raise ControlError(f"qs must be a (K, 6) array of joint angles (rad), got shape {Q.shape}")
        out: list[tuple[int, Collision]] = []
        seen: set[tuple[str, str]] = set()
        order = np.arange(len(Q))
        if first_only:
            coarse = np.zeros(len(Q), dtype=bool)
            coarse[::8] = True
            order = np.concatenate([order[coarse], order[~coarse]])
        for k in order:
            for c in self.check(Q[k], first_only=first_only):
                if (c.link, c.obstacle) not in seen:
                    seen.add((c.link, c.obstacle))
                    out.append((int(k), c))
            if first_only and out:
                break
        return out
