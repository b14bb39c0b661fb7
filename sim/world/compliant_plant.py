"""A whole bush of compliant wood: every branch a cable (:mod:`rosebot.sim.world.cable_branch`), read back deformed.

:func:`add_compliant_plant` adds a ``PlantSkeleton`` to an ``MjSpec``: a fixed crown body at the plant frame's
pose, every basal cane hung from it, every side branch (lateral, stub, dieback tip) from the segment of its
parent that holds its attachment point, one cable a branch, parents before children. Junctions are rigid (the
side branch's first body is a child of its parent's segment); the wood's own bending at the base of each
branch is its first joint. Each branch's Young's and shear moduli come from its wood ages and state and the
bush's :class:`~rosebot.sim.world.wood.WoodMaterial`.

The generated skeleton is the bush as it stands, under gravity: :func:`prestress` sets every joint's spring
reference so that the built shape is in equilibrium under gravity (exact at the built shape: the spring
torque equals the gravity load there), so the bush does not sag when the simulation starts; without it the
bush sags to its own equilibrium. :func:`deformed_skeleton` is the ground truth where the wood is now: the same
branches, ids, parents, samples and radii, the samples (and buds, leaves and flowers) moved with their
segments, in the plant frame. :func:`plant_breaks` names the wood bent past its breaking strain.

In a scene (``build_scene(..., wood="compliant")``, :mod:`rosebot.sim.world.scene`): :func:`prestress` with
``spec=`` writes the spring references into the spec, so every recompile keeps them; :class:`WoodTable` holds a
plant's samples and joint nodes as flat arrays, read at every step (deflection from rest, bending strain, breaks)
for a fraction of a step's cost; :func:`segment_meshes` splits a branch's drawn surface among its segments.

**Measured** on ``generate_plant(default_rng(0))`` (157 branches, 1988 samples), wood ``draw_wood(default_rng(0))``
(E 1.21-3.07 GPa), 2 ms steps, gravity, this machine's 2 shared cores (timings vary 1.5x with the load):

* without :func:`prestress`, 2 s from the built shape (4 cm segments): stable, the wood sags at most 9.5 mm
  (the thin long laterals; 9.6 mm with 3 cm segments) and is nearly still (fastest wood 2.8 mm/s), no break;
  with it the built shape stands to 1e-15 m (residual joint accelerations 1e-10 rad/s^2), both methods.
* cost of a step by segment length (``max_segment_m``): 3 cm: 770 bodies, 2298 degrees of freedom, 3.5-6.3 ms;
  4 cm (the default): 570 bodies, 1698 dofs, 2.3-2.7 ms; 5 cm: 466 bodies, 1.4-2.1 ms; 8 cm: 303 bodies,
  0.9-1.1 ms; ``"ball"`` and ``"hinges"`` alike. The capsules are chords of the centreline: at 4 cm its samples
  lie within 2.3 mm of their chord (3.1 mm at 5 cm), while the read-back ground truth keeps every sample.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass

import mujoco
import numpy as np

from rosebot.sim.errors import SimError
from rosebot.sim.world.cable_branch import (
    DEFAULT_METHOD,
    DEFAULT_SEGMENT_M,
    Cable,
    WoodBreak,
    add_cable,
    cable_breaks,
)
from rosebot.sim.world.plant_skeleton import CROWN, PlantSkeleton
from rosebot.sim.world.wood import RIGID_DIAMETER_M, WoodMaterial, branch_moduli, broken

__all__ = ["WHOLE_PART_M", "WOOD_GEOM_PATTERN", "CompliantPlant", "SettleReport", "WoodTable", "add_compliant_plant",
           "build_compliant_plant", "deformed_skeleton", "joints_qpos", "plant_breaks", "prestress", "segment_meshes",
           "settle", "wood_dofs", "wood_joints", "wood_table"]

#: Name of a wood capsule (and its body) of a plant built with the default prefix: plant<i>/wood/<branch>.<segment>.
WOOD_GEOM_PATTERN = re.compile(r"^plant(\d+)/wood/(\d+)\.(\d+)$")


@dataclass(frozen=True)
class CompliantPlant:
    """A bush built by :func:`add_compliant_plant`: its rest skeleton (plant frame), pose, wood and cables by id."""

    skeleton: PlantSkeleton
    T_world_plant: np.ndarray
    material: WoodMaterial
    crown: str
    cables: dict[int, Cable]

    @property
    def bodies(self) -> list[str]:
        """Return the names of every wood body (segments), branch by branch."""
        return [b for c in self.cables.values() for b in c.bodies]


@dataclass(frozen=True)
class SettleReport:
    """What :func:`settle` saw: stable (finite, no MuJoCo warning), peak and final wood speed (m/s), breaks."""

    stable: bool
    seconds: float
    max_speed: float
    final_speed: float
    breaks: tuple[WoodBreak, ...]
    reason: str = ""


def _arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _order(skeleton: PlantSkeleton) -> list[int]:
    """Return the branch ids parents first (breadth first from the crown)."""
    out: list[int] = []
    frontier = [CROWN]
    while frontier:
        kids = [b.id for p in frontier for b in skeleton.children(p)]
        out.extend(kids)
        frontier = kids
    missing = sorted(set(skeleton.ids) - set(out))
    if missing:
        raise SimError(f"skeleton has branches not attached to the crown (detached or cyclic): {missing}")
    return out


def add_compliant_plant(
    spec: mujoco.MjSpec,
    skeleton: PlantSkeleton,
    material: WoodMaterial,
    *,
    T_world_plant: np.ndarray | None = None,
    prefix: str = "plant0/",
    method: str = DEFAULT_METHOD,
    max_segment_m: float = DEFAULT_SEGMENT_M,
    rigid_diameter_m: float = RIGID_DIAMETER_M,
    contype: int = 2,
    conaffinity: int = 1,
    crown: mujoco.MjsBody | None = None,
) -> CompliantPlant:
    """Return the CompliantPlant of ``skeleton`` added to ``spec``: a crown body at ``T_world_plant`` and its cables.

    Body names: ``<prefix>crown`` and ``<prefix>wood/<branch id>.<segment>``. The timestep is the spec's.
    ``crown``: an existing body of ``spec`` named ``<prefix>crown``, standing at ``T_world_plant``, to hang the
    canes from (a plant rebuilt after a cut), instead of a new one.
    """
    if not isinstance(spec, mujoco.MjSpec):
        raise SimError(f"spec must be a mujoco.MjSpec, got {type(spec).__name__}")
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    if not isinstance(material, WoodMaterial):
        raise SimError(f"material must be a WoodMaterial, got {type(material).__name__}")
    T = np.eye(4) if T_world_plant is None else np.asarray(T_world_plant, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise SimError(f"T_world_plant must be a finite 4x4 pose (m), got shape {T.shape}")
    order = _order(skeleton)
    if crown is None:
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).ravel())
        crown = spec.worldbody.add_body(name=f"{prefix}crown", pos=T[:3, 3], quat=quat)
    elif not (isinstance(crown, mujoco.MjsBody) and crown.name == f"{prefix}crown"):
        raise SimError(f"crown must be the spec body {prefix}crown, got {getattr(crown, 'name', crown)!r}")
    cables: dict[int, Cable] = {}
    bodies = {f"{prefix}crown": crown}
    timestep = float(spec.option.timestep)
    for bid in order:
        b = skeleton.branch(bid)
        if b.parent == CROWN:
            parent, T_parent = crown, np.eye(4)
        else:
            pc = cables[b.parent]
            j = pc.segment_at(b.attach_s)
            parent, T_parent = bodies[pc.bodies[j]], pc.rest_poses[j]
        E, G = branch_moduli(material, b)
        cable = add_cable(spec, parent, T_parent, b.points, b.radii, E, G, name=f"{prefix}wood/{bid}", method=method,
                          state=b.state, timestep=timestep, max_segment_m=max_segment_m,
                          rigid_diameter_m=rigid_diameter_m, contype=contype, conaffinity=conaffinity,
                          rgba=b.rgba)
        cables[bid] = cable
        for name in cable.bodies:
            bodies[name] = spec.body(name)
    T.setflags(write=False)
    return CompliantPlant(skeleton=skeleton, T_world_plant=T, material=material, crown=f"{prefix}crown",
                          cables=cables)


def wood_joints(model: mujoco.MjModel, plant: CompliantPlant) -> np.ndarray:
    """Return the joint ids (into ``model``) of every wood joint of ``plant``, cable by cable, base to tip."""
    try:
        return np.array([model.joint(jn).id for c in plant.cables.values() for names in c.joints for jn in names],
                        dtype=int)
    except KeyError as e:
        raise SimError(f"plant's wood is not in this model: no joint {e}") from e


def wood_dofs(model: mujoco.MjModel, plant: CompliantPlant) -> np.ndarray:
    """Return the degree-of-freedom addresses (into ``model``) of every wood joint of ``plant``."""
    out = []
    for j in wood_joints(model, plant):
        n = 3 if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL else 1
        out.extend(range(int(model.jnt_dofadr[j]), int(model.jnt_dofadr[j]) + n))
    return np.array(out, dtype=int)


def prestress(model: mujoco.MjModel, data: mujoco.MjData, plant: CompliantPlant, *,
              spec: mujoco.MjSpec | None = None, reset: bool = True) -> float:
    """Return the largest wood joint acceleration (rad/s^2) left at the built shape after setting spring references.

    Sets ``model.qpos_spring`` of every wood joint so that the spring torque at the built shape (``qpos0``)
    balances gravity there (computed on a scratch MjData). ``reset``: put ``data`` at the built shape at rest
    (else ``data`` is left as it is). ``spec``: also write the hinges' ``springref`` into the spec the model was
    compiled from, so that later compiles and ``MjSpec.recompile`` keep the prestress; without it (and for ball
    joints) call again after every recompile.
    """
    joints = wood_joints(model, plant)
    scratch = mujoco.MjData(model)
    scratch.qpos[:] = model.qpos0
    scratch.qvel[:] = 0.0
    model.qpos_spring[joints_qpos(model, joints)] = model.qpos0[joints_qpos(model, joints)]
    mujoco.mj_forward(model, scratch)
    bias = np.array(scratch.qfrc_bias)  # gravity at rest, generalised
    for j in joints:
        dof, qa, k = int(model.jnt_dofadr[j]), int(model.jnt_qposadr[j]), float(model.jnt_stiffness[j])
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            model.qpos_spring[qa] = model.qpos0[qa] + bias[dof] / k
            if spec is not None:
                spec.joint(model.joint(j).name).springref = float(model.qpos_spring[qa])
        elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
            q = np.array(model.qpos0[qa:qa + 4])
            mujoco.mju_quatIntegrate(q, bias[dof:dof + 3] / k, 1.0)
            model.qpos_spring[qa:qa + 4] = q
    mujoco.mj_forward(model, scratch)
    wood = wood_dofs(model, plant)
    if reset:
        data.qpos[:] = model.qpos0
        data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    return float(np.abs(scratch.qacc[wood]).max()) if len(wood) else 0.0


def joints_qpos(model: mujoco.MjModel, joints: np.ndarray) -> np.ndarray:
    """Return the qpos addresses of ``joints`` (ids into ``model``): 1 a hinge or slide, 4 a ball, 7 a free joint."""
    size = {int(mujoco.mjtJoint.mjJNT_HINGE): 1, int(mujoco.mjtJoint.mjJNT_SLIDE): 1,
            int(mujoco.mjtJoint.mjJNT_BALL): 4, int(mujoco.mjtJoint.mjJNT_FREE): 7}
    out = [a for j in joints for a in range(int(model.jnt_qposadr[j]),
                                             int(model.jnt_qposadr[j]) + size[int(model.jnt_type[j])])]
    return np.array(out, dtype=int)


def build_compliant_plant(skeleton: PlantSkeleton, material: WoodMaterial, *, timestep: float = 0.002,
                          gravity: bool = True, prestressed: bool = True, **kwargs: object
                          ) -> tuple[mujoco.MjSpec, mujoco.MjModel, mujoco.MjData, CompliantPlant]:
    """Return (spec, model, data, plant): ``skeleton`` alone in a fresh MjSpec at ``timestep`` (s), plant frame = world.

    ``prestressed``: the built shape is in equilibrium under gravity (:func:`prestress`); ``kwargs`` go to
    :func:`add_compliant_plant`.
    """
    if not (np.isfinite(timestep) and timestep > 0):
        raise SimError(f"timestep must be positive (s), got {timestep!r}")
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    if not gravity:
        spec.option.gravity = [0.0, 0.0, 0.0]
    plant = add_compliant_plant(spec, skeleton, material, **kwargs)  # type: ignore[arg-type]
    model = spec.compile()
    data = mujoco.MjData(model)
    if prestressed:
        prestress(model, data, plant)
    else:
        mujoco.mj_forward(model, data)
    return spec, model, data, plant


def _poses(model: mujoco.MjModel, data: mujoco.MjData, cable: Cable, T_plant_world: np.ndarray) -> np.ndarray:
    """Return (K, 4, 4) current poses of the cable's segments in the plant frame."""
    ids = np.array([model.body(b).id for b in cable.bodies])
    T = np.tile(np.eye(4), (len(ids), 1, 1))
    T[:, :3, :3] = np.asarray(data.xmat)[ids].reshape(-1, 3, 3)
    T[:, :3, 3] = np.asarray(data.xpos)[ids]
    return T_plant_world @ T


def _moved(obj: object, **fields: object) -> object:
    """Return a copy of the frozen dataclass ``obj`` with ``fields`` set, without re-running its checks.

    Only for values made from the object's own checked ones by a rigid motion (a rotation keeps a unit vector
    unit, a point stays finite), so the checks would pass; they cost most of :func:`deformed_skeleton`.
    """
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    for k, v in fields.items():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
        object.__setattr__(new, k, v)
    return new


def deformed_skeleton(model: mujoco.MjModel, data: mujoco.MjData, plant: CompliantPlant) -> PlantSkeleton:
    """Return the PlantSkeleton where the wood is now (plant frame, m): same branches, samples moved with the wood.

    Reads the body poses MuJoCo last computed (after ``mj_step``: the state before the step). Buds, leaves and
    flowers move with the segment holding them.
    """
    T_pw = np.linalg.inv(plant.T_world_plant)
    moved: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # id -> (rotations, translations, node arcs)
    branches = []
    for b in plant.skeleton.branches:
        c = plant.cables[b.id]
        now = _poses(model, data, c, T_pw)
        rest = c.rest_poses
        R = np.einsum("kij,klj->kil", now[:, :3, :3], rest[:, :3, :3])  # rest -> now, per segment
        t = now[:, :3, 3] - np.einsum("kij,kj->ki", R, rest[:, :3, 3])
        arc_nodes = _arc(c.points)[c.nodes]
        moved[b.id] = (R, t, arc_nodes.tolist())
        pts = now[c.segment_of, :3, :3] @ c.local[:, :, None]
        pts = pts[:, :, 0] + now[c.segment_of, :3, 3]
        buds = b.buds
        if buds:
            j = _segments_at(arc_nodes, np.array([u.s for u in buds]))
            pos = np.einsum("nij,nj->ni", R[j], np.array([u.position for u in buds])) + t[j]
            dirs = np.einsum("nij,nj->ni", R[j], np.array([u.direction for u in buds]))
            buds = tuple(_moved(u, position=p, direction=dr) for u, p, dr in zip(buds, pos, dirs, strict=True))
        branches.append(_moved(b, points=pts, buds=buds))
    lengths = {b.id: b.length for b in plant.skeleton.branches}

    def carry(items: tuple, s: list[float], vecs: tuple[str, ...]) -> tuple:
        out = []
        for item, si in zip(items, s, strict=True):
            R, t, arc_nodes = moved[item.branch_id]
            j = min(max(bisect.bisect_right(arc_nodes, si) - 1, 0), len(arc_nodes) - 2)
            fields = {"position": R[j] @ item.position + t[j]}
            fields.update({v: R[j] @ getattr(item, v) for v in vecs})
            out.append(_moved(item, **fields))
        return tuple(out)

    sk = plant.skeleton
    leaves = carry(sk.leaves, [lf.s for lf in sk.leaves], ("axis", "normal"))
    flowers = carry(sk.flowers, [lengths[f.branch_id] for f in sk.flowers], ("axis",))
    return PlantSkeleton(tuple(branches), leaves, flowers, dict(sk.params))


def _segments_at(arc_nodes: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Return the segment index holding each arc length ``s`` (m), as :meth:`Cable.segment_at` (clamped)."""
    return np.clip(np.searchsorted(arc_nodes, s, side="right") - 1, 0, len(arc_nodes) - 2)


def plant_breaks(model: mujoco.MjModel, data: mujoco.MjData, plant: CompliantPlant) -> list[WoodBreak]:
    """Return every place of the bush bent past its breaking strain now (empty when all the wood holds)."""
    return [x for c in plant.cables.values() for x in cable_breaks(model, data, c)]


def settle(model: mujoco.MjModel, data: mujoco.MjData, plant: CompliantPlant, seconds: float) -> SettleReport:
    """Return what ``seconds`` (s) of simulation of ``data`` showed: stable or why not, wood speeds (m/s), breaks."""
    if not (np.isfinite(seconds) and seconds > 0):
        raise SimError(f"seconds must be positive (s), got {seconds!r}")
    ids = np.array([model.body(b).id for b in plant.bodies])
    steps = int(round(seconds / model.opt.timestep))
    warn0 = int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
    peak = speed = 0.0
    for k in range(steps):
        mujoco.mj_step(model, data)
        if not np.all(np.isfinite(data.qpos)) or int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) > warn0:
            return SettleReport(False, k * model.opt.timestep, peak, float("nan"), (),
                                f"physics unstable at t = {data.time:.3f} s (non-finite or bad acceleration)")
        speed = float(np.linalg.norm(np.asarray(data.cvel)[ids, 3:], axis=1).max())
        peak = max(peak, speed)
    mujoco.mj_kinematics(model, data)
    return SettleReport(True, seconds, peak, speed, tuple(plant_breaks(model, data, plant)))


@dataclass(frozen=True)
class WoodTable:
    """A compliant plant's wood as flat arrays, read at every step: samples and joint nodes (ids into one model).

    ``sample_body`` (N,) is the body of every centreline sample's segment, ``sample_local`` (N, 3) the sample in
    that body's frame (m), ``sample_branch`` (N,) its branch id, ``rest_world`` (N, 3) the sample at rest in the
    world frame (m). Node ``k`` (every segment of every cable) is body ``node_body[k]`` hanging from
    ``node_parent[k]``, whose rest axis in the parent's frame is ``node_rest_z[k]``; its bending strain is the bend
    angle times ``node_scale[k]`` (radius / span, 1/m x m), breaking above ``node_limit[k]``. ``dofs`` are the
    wood joints' degrees of freedom, ``trees`` MuJoCo's kinematic trees (canes) that hold them.
    """

    sample_body: np.ndarray
    sample_local: np.ndarray
    sample_branch: np.ndarray
    rest_world: np.ndarray
    node_body: np.ndarray
    node_parent: np.ndarray
    node_rest_z: np.ndarray
    node_scale: np.ndarray
    node_limit: np.ndarray
    node_cable: tuple[str, ...]
    node_index: np.ndarray
    node_s: np.ndarray
    dofs: np.ndarray
    trees: np.ndarray

    def awake(self, data: mujoco.MjData) -> bool:
        """Return True unless every tree of this wood is asleep (MuJoCo's sleeping: then nothing of it moved)."""
        return bool(np.asarray(data.tree_awake)[self.trees].any()) if len(self.trees) else False

    def points(self, data: mujoco.MjData) -> np.ndarray:
        """Return (N, 3) every sample where its segment is now (world frame, m; the poses MuJoCo last computed)."""
        R = np.asarray(data.xmat)[self.sample_body].reshape(-1, 3, 3)
        return np.asarray(data.xpos)[self.sample_body] + np.matmul(R, self.sample_local[:, :, None])[:, :, 0]

    def deflections(self, data: mujoco.MjData) -> np.ndarray:
        """Return (N,) how far (m) every sample is from where it stands at rest."""
        return np.linalg.norm(self.points(data) - self.rest_world, axis=1)

    def strains(self, data: mujoco.MjData) -> np.ndarray:
        """Return (K,) the bending strain (outer fibre) at every node: as :func:`cable_strains`, all cables at once."""
        xmat = np.asarray(data.xmat).reshape(-1, 3, 3)
        z_world = xmat[self.node_body][:, :, 2]  # the segment's axis now, and its rest axis seen from above
        rest_world = np.matmul(xmat[self.node_parent], self.node_rest_z[:, :, None])[:, :, 0]
        cos = (z_world * rest_world).sum(axis=1)
        return np.arccos(np.clip(cos, -1.0, 1.0)) * self.node_scale

    def breaks(self, data: mujoco.MjData) -> list[WoodBreak]:
        """Return every node bent past its breaking strain now (empty when the wood holds)."""
        strain = self.strains(data)
        return [WoodBreak(self.node_cable[k], int(self.node_index[k]), float(self.node_s[k]), float(strain[k]),
                          float(self.node_limit[k])) for k in broken(strain, self.node_limit)]


def wood_table(model: mujoco.MjModel, plant: CompliantPlant) -> WoodTable:
    """Return the WoodTable of ``plant`` in ``model`` (rebuild it after every compile that changes the plant)."""
    sb, sl, sbr, rest, nb, npar, nz, nsc, nlim, ncab, nidx, ns = ([] for _ in range(12))
    T = plant.T_world_plant
    R = np.zeros(9)
    for bid, c in plant.cables.items():
        try:
            ids = np.array([model.body(b).id for b in c.bodies])
        except KeyError as e:
            raise SimError(f"cable {c.name!r} is not in this model: no body {e}") from e
        sb.append(ids[c.segment_of])
        sl.append(np.asarray(c.local))
        sbr.append(np.full(len(c.points), bid))
        rest.append(c.points @ T[:3, :3].T + T[:3, 3])
        nb.append(ids)
        npar.append(np.asarray(model.body_parentid)[ids])
        for b in ids:
            mujoco.mju_quat2Mat(R, np.asarray(model.body_quat[b], dtype=np.float64))
            nz.append(R.reshape(3, 3)[:, 2].copy())
        nsc.append(c.radii[c.nodes[:-1]] / c.span)
        nlim.append(c.break_limit)
        ncab.extend([c.name] * c.n_segments)
        nidx.append(np.arange(c.n_segments))
        ns.append(_arc(c.points)[c.nodes[:-1]])
    cat = np.concatenate
    trees = np.unique(np.asarray(model.body_treeid)[cat(nb)])
    trees = trees[trees >= 0]  # welded (rigid) wood belongs to no tree
    return WoodTable(sample_body=cat(sb), sample_local=cat(sl), sample_branch=cat(sbr), rest_world=cat(rest),
                     node_body=cat(nb), node_parent=cat(npar), node_rest_z=np.array(nz), node_scale=cat(nsc),
                     node_limit=cat(nlim), node_cable=tuple(ncab), node_index=cat(nidx), node_s=cat(ns),
                     dofs=wood_dofs(model, plant), trees=trees)


#: A connected piece of a drawn surface smaller than this across (m) rides whole on one segment.
WHOLE_PART_M = 0.02


def _components(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Return the connected component (by shared vertices) of every face, (F,) ints."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces)
    rows = np.repeat(np.arange(len(f)), 3)
    graph = coo_matrix((np.ones(len(rows)), (rows, f.ravel() + len(f))), shape=(len(f) + n_vertices,) * 2)
    _, labels = connected_components(graph, directed=False)
    return labels[: len(f)]


def segment_meshes(cable: Cable, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray | None = None
                   ) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray | None]]:
    """Return [(segment j, vertices (V, 3) in segment j's rest frame (m), faces (F, 3), uv (V, 2) or None)].

    Splits a branch's surface (``vertices`` in the cable's build frame, m) among the segments that carry it:
    every face goes to the segment holding the centreline point nearest its centroid, so the surface moves with
    the wood; a small closed part (a bud, a prickle: a connected piece less than ``WHOLE_PART_M`` across) goes
    whole to the segment most of its faces are on; a segment left with fewer than 4 vertices (MuJoCo's least
    mesh) gives its faces to its neighbour below (or above); a segment without faces is left out.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or (len(f) and f.max() >= len(v)):
        raise SimError(f"vertices (V, 3) and faces (F, 3) into them are needed, got {v.shape} and {f.shape}")
    centroids = v[f].mean(axis=1)
    a, b = cable.points[:-1], cable.points[1:]
    ab = b - a
    t = np.clip(np.einsum("fni,ni->fn", centroids[:, None] - a[None], ab) / np.einsum("ni,ni->n", ab, ab), 0.0, 1.0)
    dist = np.linalg.norm(centroids[:, None] - (a[None] + t[..., None] * ab[None]), axis=2)
    k = np.argmin(dist, axis=1)  # the centreline piece nearest each face, and the arc length there
    s = _arc(cable.points)[k] + t[np.arange(len(f)), k] * np.linalg.norm(ab[k], axis=1)
    seg = _segments_at(_arc(cable.points)[cable.nodes], s)
    parts = _components(f, len(v))
    for c in np.unique(parts):
        faces_c = parts == c
        pts = v[np.unique(f[faces_c])]
        if np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)) < WHOLE_PART_M:
            seg[faces_c] = np.bincount(seg[faces_c]).argmax()
    for j in range(cable.n_segments):  # no sliver meshes: MuJoCo needs 4 vertices
        here = seg == j
        if here.any() and len(np.unique(f[here])) < 4:
            others = np.unique(seg[~here])
            if len(others):
                seg[here] = others[np.argmin(np.abs(others - j) + 0.5 * (others > j))]
    out = []
    for j in np.unique(seg):
        fj = f[seg == j]
        used, inverse = np.unique(fj.ravel(), return_inverse=True)
        T = cable.rest_poses[j]
        local = (v[used] - T[:3, 3]) @ T[:3, :3]
        out.append((int(j), local, inverse.reshape(-1, 3), None if uv is None else np.asarray(uv)[used]))
    return out
