"""One branch as an elastic chain of capsule segments in an ``MjSpec``, and its deformed centreline read back.

A branch's centreline samples (``points`` (N, 3), ``radii`` (N,), m) are joined into chords of at most
``max_segment_m``; each chord is a body holding a capsule, hung from the one below by an elastic joint at their
common node, the first from the given parent body (the crown for a cane, the parent's segment for a side
branch). :func:`cable_centreline` reads every sample back from where its segment is now (world frame): that is the
ground truth that follows the wood. :func:`cable_breaks` names the nodes bent past the wood's breaking strain.

**Why joints and not MuJoCo's cable.** The ``mujoco.elasticity.cable`` plugin does not exist in the installed
MuJoCo 4.2.0: 4.0.0 removed it with ``composite`` (changelog, breaking change 9), superseded by 1D ``flexcomp``
discrete elastic rods. Those rods were measured (a 20-edge clamped rod, tip load for 3 % of L, E = 2 GPa,
``edge equality``, 2 ms): under the scene's ``Euler`` integrator every one diverged within 0.02-0.22 s, and rod
elasticity is not supported under ``implicit``/``implicitfast``; under ``integrator="discrete"`` they settle
but the 3 mm rod bends 2.03x Euler-Bernoulli (6 mm: 1.10x, 10 mm: 1.02x: the edge constraints' softness), and
that integrator would change the arm's whole simulation. So both methods here are joint chains:

* ``"ball"``: one ball joint a node, stiffness ``k = 1 / integral(ds / (E I))`` over the wood the node stands for
  (E I / L for uniform wood), isotropic: twist is as stiff as bending, 7x stiffer than wood's G J
  (``E_OVER_G`` = 14 in :mod:`rosebot.sim.world.wood`).
* ``"hinges"`` (the default): three hinges a node, two bending (E I) and one twist (G J, J = 2 I): the same
  degrees of freedom, wood's own twist. Bends a node are small (a segment is a few cm), far from the hinges'
  gimbal lock at 90 degrees.

**Stability without armature.** The joints are damped in proportion to their stiffness (Rayleigh damping,
``b = tau k``, ``tau`` = the timestep by default): MuJoCo's Euler integrates joint damping implicitly, and a
semi-implicit Euler step of a mode of any frequency is stable when ``tau >= dt / 2`` (the amplification
matrix's condition ``dt^2 w^2 < 4 + 2 dt tau w^2``), so no armature (extra inertia) is needed; the damping ratio
of a mode of angular frequency w is ``w tau / 2``: 3 % for a 0.3 m, 2 mm twig's first mode (4.6 Hz), more for
stiff short wood and the chain's fast modes, which die at once.

**Measured** (``python -m rosebot.sim.world.cable_branch``, MuJoCo 4.2.0, this machine's 2 shared cores):

* Euler-Bernoulli, horizontal cantilever clamped at its base, gravity off, tip load for a deflection of 3 % of
  L, 20 segments, 2 ms, 3 s settling: d = 3 mm, L = 0.10 m: 3.001 mm vs 3.000 mm; d = 6 mm, 0.20 m: 6.002 vs
  6.000 mm; d = 10 mm, 0.30 m: 9.003 vs 9.000 mm: ratio 1.0003 for both methods (the chain's discretisation
  error is 1 / (2 n^2) of the compliance, less the 3 % bend's geometric stiffening).
* Cost of a 2 ms step, one straight chain under gravity (ms): ball 10 / 20 / 50 / 150 segments: 0.009 / 0.027 /
  0.20 / 5.3; hinges 0.014 / 0.036 / 0.25 / 5.6-8.0 (same degrees of freedom, the spread is the shared
  machine). A chain's mass matrix is dense (every joint moves all above it), so a step grows with the cube of a
  chain's length (factorised twice a step: inertia and the implicit damping): short segments cost, and a bush is
  many short chains, not one long one (``DEFAULT_SEGMENT_M`` = 4 cm: a 0.6 m cane is 15 segments; a whole
  bush's cost: :mod:`rosebot.sim.world.compliant_plant`).
* Stability at 2 ms: stable (finite, no MuJoCo warning) for 150 segments of 2 mm wood 2 mm long, tip load,
  3 s, both methods; 2 mm x 5 cm in 10 segments, 4 mm x 0.6 m and 10 mm x 0.3 m in 150, 16 mm x 0.15 m in 5, with
  ``tau`` = 1 and 2 ms, all stable.
* Rigid wood: a 16 mm (``RIGID_DIAMETER_M``) cantilever 0.15 m long under 5 N at E = 2 GPa bends 0.88 mm at its
  tip (Euler-Bernoulli: 0.87 mm).

So ``"hinges"`` is the default: as accurate and as cheap as ``"ball"``, and it twists like wood.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from rosebot.sim.errors import SimError, check_choice
from rosebot.sim.world.wood import (
    BRANCH_STATES,
    RIGID_DIAMETER_M,
    WOOD_DENSITY,
    break_strain,
    broken,
    second_moment,
)

__all__ = ["DEFAULT_METHOD", "DEFAULT_SEGMENT_M", "METHODS", "Cable", "WoodBreak", "add_cable", "cable_breaks",
           "cable_centreline", "cable_strains", "measure_cantilever"]

#: How a branch's joints bend: one ball joint a node (isotropic: twist as stiff as bending), or three hinges a
#: node (two bending axes E I / L, the twist axis G J / L with J = 2 I).
METHODS = ("ball", "hinges")
DEFAULT_METHOD = "hinges"
#: Segments are at most this long (m) unless asked otherwise: the centreline's samples are joined into chords
#: (the capsule length of falling pieces, :func:`rosebot.sim.robot.pieces.piece_capsules`).
DEFAULT_SEGMENT_M = 0.04


@dataclass(frozen=True)
class Cable:
    """A branch built by :func:`add_cable`: its bodies (base to tip), joints and rest geometry.

    ``points`` (N, 3) and ``radii`` (N,) are the centreline it was built from, in the frame the caller gave
    (``T_parent``'s frame, "build frame"); ``nodes`` (K + 1,) are the indices of the points where segments
    start and end (``nodes[0] = 0``, ``nodes[-1] = N - 1``); segment ``j`` is body ``bodies[j]`` with its
    origin at ``points[nodes[j]]`` and its z axis along the chord to ``points[nodes[j + 1]]``.
    ``rest_poses`` (K, 4, 4) are the bodies' poses in the build frame; ``local`` (N, 3) every point in the
    frame of its segment ``segment_of`` (N,). Joint ``j`` sits at node ``j`` (``joints[j]`` its joint names,
    empty where the wood is rigid); ``span`` (K,) is the length of wood it stands for (m),
    ``stiffness`` (K,) its bending stiffness (N m / rad), ``break_limit`` (K,) the bending strain that breaks it.
    """

    name: str
    method: str
    parent: str
    bodies: tuple[str, ...]
    joints: tuple[tuple[str, ...], ...]
    points: np.ndarray
    radii: np.ndarray
    nodes: np.ndarray
    segment_of: np.ndarray
    local: np.ndarray
    rest_poses: np.ndarray
    span: np.ndarray
    stiffness: np.ndarray
    break_limit: np.ndarray

    @property
    def n_segments(self) -> int:
        """Return the number of segments (bodies)."""
        return len(self.bodies)

    def segment_at(self, s: float) -> int:
        """Return the index of the segment holding arc length ``s`` (m) of the rest centreline (clamped)."""
        arc = _arc(self.points)[self.nodes]
        return int(np.clip(np.searchsorted(arc, float(s), side="right") - 1, 0, self.n_segments - 1))


@dataclass(frozen=True)
class WoodBreak:
    """Wood bent past its breaking strain: cable ``cable``, node ``node`` at arc length ``s`` (m), strain, limit."""

    cable: str
    node: int
    s: float
    strain: float
    limit: float

    def to_dict(self) -> dict:
        """Return the break as a JSON-ready dict (m, dimensionless strains)."""
        return {"cable": self.cable, "node": int(self.node), "s": float(self.s), "strain": float(self.strain),
                "limit": float(self.limit)}


def _arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _check_inputs(points: object, radii: object, young: object, shear: object, method: str, timestep: float,
                  max_segment_m: float, damping_tau_s: float | None) -> tuple[np.ndarray, ...]:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2 or not np.all(np.isfinite(pts)):
        raise SimError(f"points must be a finite (N>=2, 3) array (m), got shape {pts.shape}")
    if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) <= 1e-9):
        raise SimError("points must be distinct consecutive centreline samples (m)")
    r = np.asarray(radii, dtype=np.float64)
    if r.shape != (len(pts),) or not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise SimError(f"radii must be {len(pts)} positive radii (m), got shape {r.shape}")
    moduli = []
    for name, v in (("young", young), ("shear", shear)):
        a = np.broadcast_to(np.asarray(v, dtype=np.float64), (len(pts),)).copy() if np.ndim(v) == 0 else \
            np.asarray(v, dtype=np.float64)
        if a.shape != (len(pts),) or not (np.all(np.isfinite(a)) and np.all(a > 0)):
            raise SimError(f"{name} must be a positive modulus (Pa) or {len(pts)} of them, got {np.asarray(v)!r}")
        moduli.append(a)
    check_choice("method", method, METHODS)
    if not (np.isfinite(timestep) and timestep > 0):
        raise SimError(f"timestep must be positive (s), got {timestep!r}")
    if not (np.isfinite(max_segment_m) and max_segment_m > 0):
        raise SimError(f"max_segment_m must be positive (m), got {max_segment_m!r}")
    if damping_tau_s is not None and not (np.isfinite(damping_tau_s) and damping_tau_s >= 0.5 * timestep):
        raise SimError(f"damping_tau_s must be >= timestep / 2 = {0.5 * timestep} s (stability), got {damping_tau_s!r}")
    return pts, r, moduli[0], moduli[1]


#: A last segment shorter than this fraction of ``max_segment_m`` joins the one below (a stump cut just above a
#: sample would otherwise end in a sliver of wood of almost no inertia).
MIN_LAST_SEGMENT = 0.25


def _nodes(arc: np.ndarray, max_segment_m: float) -> np.ndarray:
    """Return the sample indices where segments start and end: chords of at most ``max_segment_m`` where possible."""
    nodes = [0]
    for i in range(1, len(arc)):
        if i == len(arc) - 1 or arc[i + 1] - arc[nodes[-1]] > max_segment_m:
            nodes.append(i)
    if len(nodes) > 2 and arc[nodes[-1]] - arc[nodes[-2]] < MIN_LAST_SEGMENT * max_segment_m:
        del nodes[-2]
    return np.asarray(nodes)


def _frames(chords: np.ndarray, z_first: np.ndarray | None) -> np.ndarray:
    """Return (K, 3, 3) rotations whose z axes are the chords, x axes parallel-transported (no rest twist)."""
    z = chords / np.linalg.norm(chords, axis=1, keepdims=True)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0, 0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    if z_first is not None:  # start from the parent's frame where it can: x perpendicular to both
        c = np.cross(z_first, z[0])
        ref = c if np.linalg.norm(c) > 1e-6 else ref
    x = ref - np.dot(ref, z[0]) * z[0]
    out = np.empty((len(z), 3, 3))
    for j in range(len(z)):
        if j > 0:
            x = x - np.dot(x, z[j]) * z[j]
        x = x / np.linalg.norm(x)
        out[j] = np.column_stack([x, np.cross(z[j], x), z[j]])
    return out


def _integrate(arc: np.ndarray, f: np.ndarray, a: float, b: float) -> float:
    """Return the integral of the piecewise-linear samples ``f`` over arc length [a, b] (trapezoid, exact knots)."""
    inner = arc[(arc > a) & (arc < b)]
    s = np.concatenate([[a], inner, [b]])
    return float(np.trapezoid(np.interp(s, arc, f), s))


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def add_cable(
    spec: mujoco.MjSpec,
    parent: mujoco.MjsBody,
    T_parent: np.ndarray,
    points: object,
    radii: object,
    young: object,
    shear: object,
    *,
    name: str,
    method: str = DEFAULT_METHOD,
    state: str = "healthy",
    density: float = WOOD_DENSITY,
    timestep: float = 0.002,
    max_segment_m: float = DEFAULT_SEGMENT_M,
    rigid_diameter_m: float = RIGID_DIAMETER_M,
    damping_tau_s: float | None = None,
    armature: float = 0.0,
    contype: int = 2,
    conaffinity: int = 1,
    group: int = 3,
    rgba: tuple[float, float, float, float] = (0.45, 0.35, 0.2, 1.0),
) -> Cable:
    """Return the Cable of a branch added to ``spec`` under ``parent``: capsule segments joined by elastic joints.

    ``points`` (N, 3) and ``radii`` (N,) are the centreline (m) in a build frame where the parent body's pose
    is ``T_parent`` (4x4); ``young`` and ``shear`` (Pa) are scalars or one per point. The first segment hangs
    from ``parent`` by a joint standing for the first half segment of wood (its base bends as wood does; the
    junction itself is rigid). Joint ``j`` has bending stiffness 1 / integral(ds / (E I)) over the wood it stands
    for (half the segments either side), ``I = pi r^4 / 4``; with ``"hinges"`` the twist hinge has the same with
    G J, J = 2 I. Nodes at least ``rigid_diameter_m`` thick get no joint. Damping is stiffness-proportional
    (Rayleigh, ``b = tau k`` with ``tau = damping_tau_s``, default ``timestep``): with MuJoCo's implicit joint
    damping this keeps every mode stable at ``timestep`` without armature (see the module docstring). Segments
    are chords of at most ``max_segment_m`` between centreline samples; mass and inertia are the wood's
    (``density``). Capsules collide with ``contype``/``conaffinity`` (default: with the arm and the ground,
    not with other wood).
    """
    pts, r, E, G = _check_inputs(points, radii, young, shear, method, timestep, max_segment_m, damping_tau_s)
    check_choice("state", state, BRANCH_STATES)
    if not isinstance(spec, mujoco.MjSpec):
        raise SimError(f"spec must be a mujoco.MjSpec, got {type(spec).__name__}")
    if not isinstance(parent, mujoco.MjsBody):
        raise SimError(f"parent must be a body of spec (mujoco.MjsBody), got {type(parent).__name__}")
    T_parent = np.asarray(T_parent, dtype=np.float64)
    if T_parent.shape != (4, 4) or not np.all(np.isfinite(T_parent)):
        raise SimError(f"T_parent must be a finite 4x4 pose (m), got shape {T_parent.shape}")
    if not (isinstance(name, str) and name):
        raise SimError(f"name must be a non-empty string, got {name!r}")
    if not (np.isfinite(density) and density > 0):
        raise SimError(f"density must be positive (kg/m^3), got {density!r}")
    if not (np.isfinite(rigid_diameter_m) and rigid_diameter_m > 0):
        raise SimError(f"rigid_diameter_m must be positive (m), got {rigid_diameter_m!r}")
    if not (np.isfinite(armature) and armature >= 0):
        raise SimError(f"armature must be >= 0 (kg m^2), got {armature!r}")
    tau = float(timestep if damping_tau_s is None else damping_tau_s)

    arc = _arc(pts)
    nodes = _nodes(arc, max_segment_m)
    K = len(nodes) - 1
    chords = pts[nodes[1:]] - pts[nodes[:-1]]
    lengths = np.linalg.norm(chords, axis=1)
    R_parent = T_parent[:3, :3]
    rot = _frames(chords, R_parent[:, 2])
    poses = np.tile(np.eye(4), (K, 1, 1))
    poses[:, :3, :3] = rot
    poses[:, :3, 3] = pts[nodes[:-1]]

    compliance = 1.0 / (E * second_moment(r))  # 1 / (E I) at every sample, 1 / (N m^2)
    compliance_t = 1.0 / (G * 2.0 * second_moment(r))
    s_nodes = arc[nodes]
    s_mid = 0.5 * (s_nodes[:-1] + s_nodes[1:])
    lo = np.concatenate([[0.0], s_mid[:-1]])  # joint j stands for the wood from mid-segment j-1 to mid-segment j
    hi = s_mid
    k_bend = np.array([1.0 / _integrate(arc, compliance, a, b) for a, b in zip(lo, hi, strict=True)])
    k_twist = np.array([1.0 / _integrate(arc, compliance_t, a, b) for a, b in zip(lo, hi, strict=True)])
    rigid = 2.0 * r[nodes[:-1]] >= rigid_diameter_m
    limit = break_strain(E[nodes[:-1]], state)

    body_names: list[str] = []
    joint_names: list[tuple[str, ...]] = []
    prev, T_prev = parent, T_parent
    for j in range(K):
        rel = np.linalg.solve(T_prev, poses[j])
        bname = f"{name}.{j}"
        b = prev.add_body(name=bname, pos=rel[:3, 3], quat=_quat(rel[:3, :3]))
        i0, i1 = int(nodes[j]), int(nodes[j + 1])
        L = float(lengths[j])
        r_seg = float(np.mean(r[i0:i1 + 1]))
        mass = density * np.pi * _integrate(arc, r**2, arc[i0], arc[i1])
        b.mass = mass
        b.ipos = [0.0, 0.0, 0.5 * L]
        transverse = mass * (3.0 * r_seg**2 + L**2) / 12.0
        b.inertia = [transverse, transverse, 0.5 * mass * r_seg**2]
        b.explicitinertial = True
        b.add_geom(name=f"{name}.{j}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, 0, L],
                   size=[r_seg, 0, 0], density=0.0, contype=contype, conaffinity=conaffinity, group=group,
                   rgba=list(rgba))
        names: tuple[str, ...] = ()
        if not rigid[j]:
            if method == "ball":
                names = (f"{name}.{j}",)
                b.add_joint(name=names[0], type=mujoco.mjtJoint.mjJNT_BALL, stiffness=[float(k_bend[j]), 0, 0],
                            damping=[tau * float(k_bend[j]), 0, 0], armature=armature)
            else:
                names = (f"{name}.{j}x", f"{name}.{j}y", f"{name}.{j}t")
                for jn, axis, k in zip(names, ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
                                       (k_bend[j], k_bend[j], k_twist[j]), strict=True):
                    b.add_joint(name=jn, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(axis),
                                stiffness=[float(k), 0, 0], damping=[tau * float(k), 0, 0], armature=armature)
        body_names.append(bname)
        joint_names.append(names)
        prev, T_prev = b, poses[j]

    segment_of = np.clip(np.searchsorted(nodes, np.arange(len(pts)), side="right") - 1, 0, K - 1)
    local = np.einsum("nji,nj->ni", poses[segment_of, :3, :3], pts - poses[segment_of, :3, 3])
    for a in (pts, r, nodes, segment_of, local, poses, hi, k_bend, limit):
        a.setflags(write=False)
    return Cable(name=name, method=method, parent=parent.name, bodies=tuple(body_names), joints=tuple(joint_names),
                 points=pts, radii=r, nodes=nodes, segment_of=segment_of, local=local, rest_poses=poses,
                 span=hi - lo, stiffness=k_bend, break_limit=limit)


def _body_ids(model: mujoco.MjModel, cable: Cable) -> np.ndarray:
    try:
        return np.array([model.body(b).id for b in cable.bodies])
    except KeyError as e:
        raise SimError(f"cable {cable.name!r} is not in this model: no body {e}") from e


def cable_centreline(model: mujoco.MjModel, data: mujoco.MjData, cable: Cable) -> tuple[np.ndarray, np.ndarray]:
    """Return (points (N, 3) in the world frame (m), radii (N,) (m)): the cable's centreline where its bodies are now.

    Every built sample moves with its segment (the sample's coordinates in its segment's frame are kept), so
    the samples are those of the built centreline and lie exactly on it at rest. Reads the body poses MuJoCo
    last computed: after ``mj_step`` those of the state before the step; ``mj_kinematics`` brings them to ``qpos``.
    """
    ids = _body_ids(model, cable)[cable.segment_of]
    R = np.asarray(data.xmat)[ids].reshape(-1, 3, 3)
    p = np.asarray(data.xpos)[ids] + np.einsum("nij,nj->ni", R, cable.local)
    return p, np.array(cable.radii)


def cable_strains(model: mujoco.MjModel, data: mujoco.MjData, cable: Cable) -> np.ndarray:
    """Return the bending strain (outer fibre, dimensionless) at every joint node (K,): bend angle / span * radius.

    The bend angle at node ``j`` is the angle between segment ``j``'s axis now and at rest, both seen from the
    body it hangs from (the parent for ``j = 0``); twist is not bending and is left out.
    """
    ids = _body_ids(model, cable)
    xmat = np.asarray(data.xmat).reshape(-1, 3, 3)
    R_up = xmat[np.asarray(model.body_parentid)[ids]]
    z_now = np.einsum("nji,nj->ni", R_up, xmat[ids][:, :, 2])
    z_rest = np.empty_like(z_now)
    R = np.zeros(9)
    for j, b in enumerate(ids):  # the rest axis in the frame above: the body's offset as built
        mujoco.mju_quat2Mat(R, np.asarray(model.body_quat[b], dtype=np.float64))
        z_rest[j] = R.reshape(3, 3)[:, 2]
    angle = np.arccos(np.clip(np.einsum("ni,ni->n", z_now, z_rest), -1.0, 1.0))
    return angle / cable.span * cable.radii[cable.nodes[:-1]]


def cable_breaks(model: mujoco.MjModel, data: mujoco.MjData, cable: Cable) -> list[WoodBreak]:
    """Return every node of ``cable`` bent past its breaking strain now (empty when the wood holds)."""
    strain = cable_strains(model, data, cable)
    arc = _arc(cable.points)[cable.nodes[:-1]]
    return [WoodBreak(cable.name, int(j), float(arc[j]), float(strain[j]), float(cable.break_limit[j]))
            for j in broken(strain, cable.break_limit)]


def measure_cantilever(diameter: float, length: float, *, method: str = DEFAULT_METHOD, young: float = 2.0e9,
                       force: float | None = None, segments: int = 20, timestep: float = 0.002,
                       seconds: float = 3.0, damping_tau_s: float | None = None) -> dict:
    """Return a horizontal cantilever's tip deflection (m) under a tip load against Euler-Bernoulli, and its cost.

    A straight cable of ``diameter`` and ``length`` (m) along world x, clamped to the world at its base,
    gravity off, pulled down at the tip by ``force`` (N; default: the load that bends it 3 % of ``length``
    by Euler-Bernoulli) and let settle for ``seconds``. Returns ``deflection``, ``euler_bernoulli`` (m),
    ``ratio``, ``residual_speed`` (m/s at the tip), ``stable`` and ``step_ms`` (wall time per step, ms).
    """
    from rosebot.sim.world.wood import shear_modulus

    r = 0.5 * diameter
    EI = young * float(second_moment(r))
    force = 0.03 * length * 3.0 * EI / length**3 if force is None else force
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    spec.option.gravity = [0.0, 0.0, 0.0]
    n = segments + 1
    pts = np.column_stack([np.linspace(0.0, length, n), np.zeros(n), np.full(n, 1.0)])
    cable = add_cable(spec, spec.worldbody, np.eye(4), pts, np.full(n, r), young, float(shear_modulus(young)),
                      name="c", method=method, timestep=timestep, max_segment_m=length / segments * 1.0001,
                      rigid_diameter_m=1.0, damping_tau_s=damping_tau_s)
    m = spec.compile()
    d = mujoco.MjData(m)
    tip = m.body(cable.bodies[-1]).id
    steps = int(round(seconds / timestep))
    stable = True
    t0 = time.perf_counter()
    L_tip = float(np.linalg.norm(pts[-1] - pts[-2]))
    load = np.array([0.0, 0.0, -force])
    for _ in range(steps):
        d.qfrc_applied[:] = 0.0  # the load acts at the tip point, wherever the tip is now
        tip_point = d.xpos[tip] + d.xmat[tip].reshape(3, 3)[:, 2] * L_tip
        mujoco.mj_applyFT(m, d, load, np.zeros(3), tip_point, tip, d.qfrc_applied)
        mujoco.mj_step(m, d)
        if not np.all(np.isfinite(d.qpos)) or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            stable = False
            break
    step_ms = (time.perf_counter() - t0) / steps * 1e3
    mujoco.mj_forward(m, d)
    p, _ = cable_centreline(m, d, cable)
    eb = force * length**3 / (3.0 * EI)
    defl = float(1.0 - p[-1, 2])
    return {"deflection": defl, "euler_bernoulli": eb, "ratio": defl / eb, "stable": stable,
            "residual_speed": float(np.linalg.norm(d.cvel[tip, 3:])), "step_ms": step_ms, "force": force}


def chain_step_ms(segments: int, *, method: str = DEFAULT_METHOD, steps: int = 200) -> float:
    """Return the wall time (ms) of one 2 ms step of a straight 0.3 m, 4 mm cable of ``segments`` under gravity."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    n = segments + 1
    pts = np.column_stack([np.linspace(0.0, 0.3, n), np.zeros(n), np.ones(n)])
    cable = add_cable(spec, spec.worldbody, np.eye(4), pts, np.full(n, 0.002), 2e9, 2e9 / 14, name="c",
                      method=method, max_segment_m=0.3 / segments * 1.0001, rigid_diameter_m=1.0)
    m = spec.compile()
    d = mujoco.MjData(m)
    for _ in range(20):
        mujoco.mj_step(m, d)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    if not np.all(np.isfinite(d.qpos)):
        raise SimError(f"cable {cable.name!r} went unstable")
    return (time.perf_counter() - t0) / steps * 1e3


def _main() -> None:
    """Print the measurements quoted in the module docstring."""
    print("Euler-Bernoulli, horizontal cantilever, tip load for 3 % of L, 20 segments, 2 ms step, 3 s settle:")
    for method in METHODS:
        for dia, length in ((0.003, 0.1), (0.006, 0.2), (0.010, 0.3)):
            r = measure_cantilever(dia, length, method=method)
            print(f"  {method:7s} d = {dia * 1e3:4.1f} mm L = {length:.2f} m F = {r['force']:.3f} N: "
                  f"{r['deflection'] * 1e3:.3f} mm vs {r['euler_bernoulli'] * 1e3:.3f} mm (ratio {r['ratio']:.4f}), "
                  f"stable {r['stable']}, tip speed {r['residual_speed']:.1e} m/s")
    print("cost of a step (ms), straight 0.3 m cable under gravity:")
    for method in METHODS:
        print(f"  {method:7s}", "  ".join(f"{n} seg {chain_step_ms(n, method=method):.3f}" for n in (10, 20, 50, 150)))
    print("stability at 2 ms, 150 segments, 2 mm, 0.3 m, tip load, 3 s:")
    for method in METHODS:
        r = measure_cantilever(0.002, 0.3, method=method, segments=150)
        print(f"  {method:7s} stable {r['stable']}, ratio {r['ratio']:.4f}")
    r = measure_cantilever(RIGID_DIAMETER_M, 0.15, force=5.0, young=2.0e9, segments=10)
    print(f"rigid threshold: {RIGID_DIAMETER_M * 1e3:.0f} mm, 0.15 m, 5 N, E 2 GPa: tip {r['deflection'] * 1e3:.2f} mm")


if __name__ == "__main__":
    _main()
