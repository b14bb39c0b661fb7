"""Cutting in the simulation: jaws that close on a branch sever it, in the physics and in the ground truth.

``PlantCutter`` is a step hook (see :func:`rosebot.sim.robot.execution.execute_plan`). When the moving jaw
reaches its closed angle it looks, in every plant's ground-truth skeleton, for the branch whose
centreline passes nearest the jaw centre (the ``cut_point`` site) inside the jaw opening, and decides
with the one cut definition of :mod:`rosebot.control.accuracy`:

* diameter larger than the jaw opening: ``refused`` (nothing happens);
* the whole cross-section inside the opening (lateral error <= (opening - diameter) / 2): ``severed``;
* otherwise, or no branch inside the opening, or the jaws at a branch tip: ``miss``.

Severing splits the skeleton with ``PlantSkeleton.cut`` (the part beyond the cut and everything on it
detach), records the cut (branch id, point in the plant frame, time) in the standing plant's
``params["cuts"]``, and edits the scene's ``MjSpec``: the cut branch's mesh is rebuilt to end at the
cut, the detached branches' geoms leave the plant, and (``detach="fall"``) they become one free body
that falls and collides with the ground only (the ground's ``conaffinity`` gains bit 2), or
(``detach="remove"``) they are removed. ``MjSpec.recompile`` keeps the state of everything else.
Detached geoms get segmentation label 0: they are no longer part of a plant.

**Compliant wood** (a scene built with ``wood="compliant"``): the ground truth follows the wood.
``PlantCutter.skeletons`` is then every plant's skeleton where its wood is now (read from the body poses of the
current state by :func:`rosebot.sim.world.compliant_plant.deformed_skeleton` after ``mj_kinematics`` on a
scratch copy of the state, cached until the state changes); ``rest_skeletons`` the same plants at rest, whose
samples they share one for one. The jaws are judged on the deformed branch; the cut splits the rest skeleton
at the same material point (same fraction between the same two samples) and the deformed one there. The piece
above falls as with rigid wood, from where it is (the deformed piece); the standing wood is built anew from the
rest skeleton left standing (every chain deleted and added again: :meth:`Scene.rebuild` compiles afresh and
carries the state over by joint name, so the standing wood keeps its deformed state), its drawn meshes (bark,
leaves, flowers, prickles on their segments) kept but for the cut branch's, which are made anew for the piece
left standing, and prestressed again so that its rest shape stands under gravity.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
import trimesh

from rosebot.control.accuracy import cut_error
from rosebot.control.cutter import CutterGeometry, load_cutter_geometry
from rosebot.control.frames import CUT_SITE
from rosebot.sim.errors import SimError, check_choice
from rosebot.sim.robot.pieces import piece_body
from rosebot.sim.world.compliant_plant import add_compliant_plant, deformed_skeleton, prestress
from rosebot.sim.world.environments import ensure_plant_material, extra_material
from rosebot.sim.world.plant_mesh import branch_mesh, plant_geometry
from rosebot.sim.world.plant_skeleton import CROWN, DETACHED, PlantSkeleton, plant_pose
from rosebot.sim.world.scene import (
    ARM_PREFIX,
    BRANCH_GEOM_PATTERN,
    BranchMesh,
    Scene,
    add_branch_meshes,
    add_segment_extras,
    branch_geom_name,
    extra_kinds,
    set_mesh_data,
)

__all__ = ["CUT_OUTCOMES", "DETACH_MODES", "CutEvent", "PlantCutter"]

CUT_OUTCOMES = ("severed", "miss", "refused")
DETACH_MODES = ("fall", "remove")
#: Collision bit shared by detached pieces and the ground only.
_PIECE_BIT = 2
#: Damping (N m s/rad on rotation, N s/m on translation) of a falling piece's free joint: soil and air stop a
#: twig spinning about its own axis, whose inertia (~1e-9 kg m^2) is too small for explicit gyroscopic terms.
PIECE_DAMPING = 2e-6
#: A falling piece is at rest below this speed (m/s; its spin below ten times it in rad/s) for PIECE_REST_S (s);
#: at rest, or after PIECE_MAX_FALL_S (s) of falling, it is frozen where it lies.
PIECE_REST_SPEED = 0.02
PIECE_REST_S = 0.2
PIECE_MAX_FALL_S = 3.0


@dataclass(frozen=True)
class CutEvent:
    """One closing of the jaws: time (s), outcome, jaw centre (world, m) and the branch it was judged on.

    ``branch_id`` is the branch whose centreline passed nearest the jaw centre within the opening (None
    when there was none); ``point_plant`` its nearest centreline point (plant frame, m); ``lateral_m``
    and ``diameter_m`` (m) the numbers the outcome was decided on; ``detached_ids`` the branches that
    came off (the cut branch's upper piece keeps its id). ``branch_points`` (N, 3) and ``branch_radii`` (N,)
    are that branch's centreline as it was judged, when the jaws closed (plant frame, m: deformed where the
    wood is compliant).
    """

    time_s: float
    outcome: str
    jaw_centre: np.ndarray
    plant_index: int | None = None
    branch_id: int | None = None
    point_plant: np.ndarray | None = None
    lateral_m: float | None = None
    diameter_m: float | None = None
    detached_ids: tuple[int, ...] = ()
    branch_points: np.ndarray | None = field(default=None, repr=False)
    branch_radii: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        check_choice("CutEvent.outcome", self.outcome, CUT_OUTCOMES)
        c = np.asarray(self.jaw_centre, dtype=float)
        if c.shape != (3,):
            raise SimError(f"CutEvent.jaw_centre must be a 3-vector (m), got shape {c.shape}")
        object.__setattr__(self, "jaw_centre", c)
        if (self.outcome == "severed") != bool(self.detached_ids):
            raise SimError("CutEvent.detached_ids must be non-empty exactly when the outcome is 'severed'")

    @property
    def severed_branch_id(self) -> int | None:
        """Return the id of the branch cut through, or None when nothing was severed."""
        return self.branch_id if self.outcome == "severed" else None


class PlantCutter:
    """Severs branches caught by the closing jaws; keeps every plant's ground truth and the cut events."""

    def __init__(self, scene: Scene, skeletons: Sequence[PlantSkeleton], detach: str = "fall",
                 cutter: CutterGeometry | None = None, closed_margin_rad: float = 0.03) -> None:
        check_choice("detach", detach, DETACH_MODES)
        if len(skeletons) != len(scene.plants):
            raise SimError(f"skeletons must give one PlantSkeleton per scene plant ({len(scene.plants)}), "
                               f"got {len(skeletons)}")
        for i, sk in enumerate(skeletons):
            if not isinstance(sk, PlantSkeleton):
                raise SimError(f"skeletons[{i}] must be a PlantSkeleton, got {type(sk).__name__}")
            if scene.compliant and sorted(sk.ids) != sorted(scene.compliant[i].skeleton.ids):
                raise SimError(f"skeletons[{i}] must be the skeleton the scene's compliant plant {i} was built from")
        self.scene = scene
        self.detach = detach
        self.cutter = cutter or load_cutter_geometry()
        if not (0 < closed_margin_rad < self.cutter.jaw_closed_rad - self.cutter.jaw_open_rad):
            raise SimError(f"closed_margin_rad must be in (0, jaw travel), got {closed_margin_rad}")
        #: Every plant's standing part at rest (plant frame); ``skeletons`` is where it is now.
        self._rest: list[PlantSkeleton] = list(skeletons)
        self._scratch: tuple[mujoco.MjModel, mujoco.MjData] | None = None
        self._truth: tuple[tuple, list[PlantSkeleton]] | None = None
        #: Every detached part: (plant index, skeleton, body name or None when removed).
        self.detached: list[tuple[int, PlantSkeleton, str | None]] = []
        self.events: list[CutEvent] = []
        self._closed_at = self.cutter.jaw_closed_rad - closed_margin_rad
        self._reopen_at = 0.5 * (self.cutter.jaw_open_rad + self.cutter.jaw_closed_rad)
        self._closed = self._jaw() >= self._closed_at
        self._mesh_version: dict[str, int] = {}
        #: Falling pieces still free: body name -> (sim time it was cut, sim time it came to rest or None).
        self._falling: dict[str, list] = {}
        #: Pieces that came to rest and were frozen in place (static, no contacts).
        self.frozen: list[str] = []

    @property
    def skeletons(self) -> list[PlantSkeleton]:
        """Return every plant's ground truth now (plant frame, m): the standing part, where its wood is now.

        Rigid wood: the skeletons as cut so far. Compliant wood: the same branches deformed as the body poses of
        the current state put them (:func:`~rosebot.sim.world.compliant_plant.deformed_skeleton`), cached
        until the state changes.
        """
        if not self.scene.compliant:
            return self._rest
        m, d = self.scene.model, self.scene.data
        key = (id(m), self.scene.version, float(d.time), d.qpos.tobytes(), d.mocap_pos.tobytes())
        if self._truth is None or self._truth[0] != key:
            data = self.truth_data()
            self._truth = (key, [deformed_skeleton(m, data, cp) for cp in self.scene.compliant])
        return list(self._truth[1])

    @property
    def rest_skeletons(self) -> list[PlantSkeleton]:
        """Return every plant's standing part at rest (plant frame, m); with rigid wood the same as ``skeletons``."""
        return list(self._rest)

    def truth_data(self) -> mujoco.MjData:
        """Return a scratch MjData of the scene's model holding the current state's body poses (mj_kinematics).

        The scene's own data is left as it is (after ``mj_step`` its poses are those before the step).
        """
        m, d = self.scene.model, self.scene.data
        if self._scratch is None or self._scratch[0] is not m:
            self._scratch = (m, mujoco.MjData(m))
        s = self._scratch[1]
        s.qpos[:] = d.qpos
        s.mocap_pos[:] = d.mocap_pos
        s.mocap_quat[:] = d.mocap_quat
        s.time = d.time
        mujoco.mj_kinematics(m, s)
        return s

    def plant_pose(self, index: int) -> np.ndarray:
        """Return the 4x4 world pose (m) of plant ``index``'s frame."""
        p = self.scene.plants[index]
        return plant_pose(p.position, p.yaw)

    def _jaw(self) -> float:
        return float(self.scene.data.qpos[self.scene.jaw_qpos_adr])

    def __call__(self, scene: Scene, t: float) -> None:
        """Return None; as a step hook, cut when the jaw angle first reaches its closed value (time: data.time).

        Also freezes every falling piece that has come to rest (see :meth:`settle`).
        """
        jaw = self._jaw()
        if not self._closed and jaw >= self._closed_at:
            self._closed = True
            self.close(float(scene.data.time))
        elif self._closed and jaw < self._reopen_at:
            self._closed = False
        if self._falling:
            self.settle(float(scene.data.time))

    def settle(self, t: float) -> list[str]:
        """Return the pieces frozen now: those at rest for ``PIECE_REST_S`` or falling for ``PIECE_MAX_FALL_S`` (s).

        A piece at rest moves slower than ``PIECE_REST_SPEED`` (m/s, and rad/s for its spin). Frozen, it stays
        where it lies as a static body without contacts: it has fallen, and a twig resting on the ground is
        where MuJoCo's contact on a body of ~1e-9 kg m^2 inertia can go unstable.
        """
        m, d = self.scene.model, self.scene.data
        done = []
        for name, state in self._falling.items():
            t_cut, t_rest = state
            v = d.qvel[m.jnt_dofadr[m.body(name).jntadr[0]]:][:6]
            resting = (float(np.linalg.norm(v[:3])) < PIECE_REST_SPEED
                       and float(np.linalg.norm(v[3:])) < 10 * PIECE_REST_SPEED)
            state[1] = (t_rest if t_rest is not None else t) if resting else None
            if (state[1] is not None and t - state[1] >= PIECE_REST_S) or t - t_cut >= PIECE_MAX_FALL_S:
                done.append(name)
        if done:
            spec = self.scene.spec
            for name in done:
                body = spec.body(name)
                b = m.body(name).id
                body.pos = d.xpos[b].tolist()
                body.quat = d.xquat[b].tolist()
                for j in list(body.joints):
                    spec.delete(j)
                for g in body.geoms:
                    g.contype = g.conaffinity = 0
                del self._falling[name]
                self.frozen.append(name)
            self._recompile()
        return done

    def _recompile(self) -> None:
        self.scene.recompile()

    @property
    def version(self) -> int:
        """Return the scene's model version (renderers built on an older model must be rebuilt)."""
        return self.scene.version

    def _nearest_branch(self, centre_world: np.ndarray):
        best = None
        for i, sk in enumerate(self.skeletons):
            p = (np.linalg.inv(self.plant_pose(i)) @ np.append(centre_world, 1.0))[:3]
            for b in sk.branches:
                if b.parent == DETACHED:
                    continue
                s, dist = b.project(p)
                if dist <= self.cutter.jaw_opening_m / 2 and (best is None or dist < best[0]):
                    best = (dist, i, b, s, p)
        return best

    def close(self, t: float) -> CutEvent:
        """Return the CutEvent of the jaws closing now at time ``t`` (s); sever the branch when caught."""
        data = self.truth_data() if self.scene.compliant else self.scene.data
        centre = data.site(ARM_PREFIX + CUT_SITE).xpos.copy()
        found = self._nearest_branch(centre)
        if found is None:
            return self._record(CutEvent(float(t), "miss", centre))
        _, i, b, s, p = found
        err = cut_error(p, b.points, b.radii, p, self.cutter.jaw_opening_m)
        point, _ = b.point_at(s)
        base = dict(time_s=float(t), jaw_centre=centre, plant_index=i, branch_id=int(b.id), point_plant=point,
                    lateral_m=err.lateral_m, diameter_m=err.diameter_m, branch_points=b.points.copy(),
                    branch_radii=b.radii.copy())
        if err.diameter_m > self.cutter.jaw_opening_m:
            return self._record(CutEvent(outcome="refused", **base))
        if not err.within_tolerance or s >= b.length - 1e-3:
            return self._record(CutEvent(outcome="miss", **base))
        if self.scene.compliant:
            kept, detached, point_rest = self._cut_compliant(i, b, s, point)
            extra = {"point_rest": point_rest.tolist()}
        else:
            kept, detached = self._rest[i].cut(b.id, point, tolerance=self.cutter.jaw_opening_m)
            extra = {}
        cuts = list(kept.params["cuts"])
        cuts[-1] = {**cuts[-1], "point": point.tolist(), "time_s": float(t), **extra}
        kept = replace(kept, params={**kept.params, "cuts": cuts})
        if self.scene.compliant:
            self._sever_compliant(i, kept, detached)
        else:
            self._sever(i, kept, detached)
        return self._record(CutEvent(outcome="severed", detached_ids=tuple(x.id for x in detached.branches),
                                     **base))

    def _cut_compliant(self, i: int, b, s: float, point: np.ndarray
                       ) -> tuple[PlantSkeleton, PlantSkeleton, np.ndarray]:
        """Return (rest skeleton left standing, deformed piece cut off, cut point at rest (plant frame, m)).

        The cut is at arc length ``s`` (m) of the deformed branch ``b``; at rest it is the same material point,
        the same fraction between the same two samples.
        """
        rest = self._rest[i]
        rb = rest.branch(b.id)
        arc_d, arc_r = b.arc_length, rb.arc_length
        k = int(np.clip(np.searchsorted(arc_d, s, side="right") - 1, 0, len(arc_d) - 2))
        f = (s - arc_d[k]) / max(arc_d[k + 1] - arc_d[k], 1e-12)
        point_rest, _ = rb.point_at(float(arc_r[k] + f * (arc_r[k + 1] - arc_r[k])))
        kept, detached_rest = rest.cut(b.id, point_rest, tolerance=self.cutter.jaw_opening_m)
        _, detached = self.skeletons[i].cut(b.id, point, tolerance=self.cutter.jaw_opening_m)
        if sorted(detached.ids) != sorted(detached_rest.ids):  # a side branch within microns of the cut
            detached = detached_rest  # the piece starts from its rest pose: nothing is lost, it moves a little
        return kept, detached, point_rest

    def _record(self, event: CutEvent) -> CutEvent:
        self.events.append(event)
        return event

    def _new_mesh(self, spec: mujoco.MjSpec, name: str, tm: trimesh.Trimesh) -> str:
        """Return the name of a fresh spec mesh holding ``tm`` (a new name: recompiled meshes keep stale data)."""
        k = self._mesh_version.get(name, 0) + 1
        self._mesh_version[name] = k
        mesh = spec.add_mesh()
        mesh.name = f"{name}@{k}"
        set_mesh_data(mesh, tm)
        return mesh.name

    def _sever(self, i: int, kept: PlantSkeleton, detached: PlantSkeleton) -> None:
        spec = self.scene.spec
        old = self._rest[i]
        seed = int(old.params.get("mesh_seed", 0))
        density = float(old.params.get("thorn_density", 0.0))
        cut_id = detached.branches[0].id
        # The standing piece of the cut branch gets a new mesh that ends at the cut (none: cut at its base).
        geom = spec.geom(branch_geom_name(i, cut_id))
        stale = spec.mesh(geom.meshname)
        if cut_id in kept.ids:
            lower = branch_mesh(kept.branch(cut_id), thorn_density=density,
                                rng=np.random.default_rng([seed, cut_id]))
            geom.meshname = self._new_mesh(spec, branch_geom_name(i, cut_id), lower)
        else:
            spec.delete(geom)
        spec.delete(stale)
        for b in detached.branches:
            if b.id != cut_id:
                g = spec.geom(branch_geom_name(i, b.id))
                mesh = spec.mesh(g.meshname)
                spec.delete(g)
                spec.delete(mesh)
        self._rebuild_extras(spec, i, kept, density)
        body_name = None
        if self.detach == "fall":
            body_name = self._add_piece(spec, i, detached, density)
        self._rest[i] = kept
        self.detached.append((i, detached, body_name))
        if body_name is not None:
            self._falling[body_name] = [float(self.scene.data.time), None]
        self._recompile()

    def _rebuild_extras(self, spec: mujoco.MjSpec, i: int, kept: PlantSkeleton, density: float) -> None:
        """Return None; rebuild plant ``i``'s leaves, prickles and flowers (static on its crown) for ``kept``."""
        # Leaves, prickles and flowers: the standing plant's are rebuilt (prickles are drawn per branch from its
        # base, so the cut branch keeps those below the cut); the detached ones go with the piece.
        crown = spec.body(f"plant{i}/crown")
        kept_geo = plant_geometry(kept, thorns=density > 0, crown=False)
        for g in list(crown.geoms):
            if not BRANCH_GEOM_PATTERN.match(g.name) and not g.name.endswith("/crown"):
                mesh = spec.mesh(g.meshname)
                spec.delete(g)
                if mesh is not None:
                    spec.delete(mesh)
        for name, tm, rgba in kept_geo.extras:
            g = crown.add_geom()
            g.name = f"plant{i}/{name}#{len(self.events)}"
            g.type = mujoco.mjtGeom.mjGEOM_MESH
            g.meshname = self._new_mesh(spec, g.name, tm)
            g.contype = g.conaffinity = 0
            g.group = 1
            g.rgba = list(rgba)
            if (mat := extra_material(name)) is not None:
                g.material = ensure_plant_material(spec, mat)

    def _sever_compliant(self, i: int, kept: PlantSkeleton, detached: PlantSkeleton) -> None:
        """Return None; rebuild plant ``i``'s compliant wood for ``kept`` (rest), ``detached`` (deformed) falls."""
        spec, old = self.scene.spec, self.scene.compliant[i]
        seed = int(old.skeleton.params.get("mesh_seed", 0))
        density = float(old.skeleton.params.get("thorn_density", 0.0))
        cut_id = detached.branches[0].id
        gone = set(detached.ids) | {cut_id}  # branches whose drawn meshes are not kept as they are
        drawn, cut_look = [], None  # the drawn geoms of the wood that stays: (body, name, mesh, rgba, material)
        for bid, c in old.cables.items():
            for body_name in c.bodies:
                for g in spec.body(body_name).geoms:
                    if g.type != mujoco.mjtGeom.mjGEOM_MESH:
                        continue
                    if bid not in gone:
                        drawn.append((body_name, g.name, g.meshname, list(g.rgba), g.material))
                    elif bid == cut_id and cut_look is None:
                        cut_look = (tuple(float(x) for x in g.rgba), g.material or None)
        for bid in old.skeleton.ids:
            if old.skeleton.branch(bid).parent == CROWN:
                spec.delete(spec.body(old.cables[bid].bodies[0]))  # the cane and all on it
        # The mesh assets of the wood that went stay in the spec, unused: deleting one costs ~40 ms (MjSpec),
        # an unused mesh nothing measurable at compile (186 of them: 0.26-0.29 s either way, seed 0).
        crown = spec.body(old.crown)
        plant = add_compliant_plant(spec, kept, old.material, T_world_plant=old.T_world_plant, prefix=f"plant{i}/",
                                    crown=crown)
        for body_name, name, meshname, rgba, material in drawn:
            g = spec.body(body_name).add_geom()
            g.name, g.type, g.meshname = name, mujoco.mjtGeom.mjGEOM_MESH, meshname
            g.contype = g.conaffinity = 0
            g.group = 1
            g.rgba = rgba
            if material:
                g.material = material
        if cut_id in kept.ids:
            lower = branch_mesh(kept.branch(cut_id), thorn_density=density, rng=np.random.default_rng([seed, cut_id]))
            rgba, material = cut_look if cut_look is not None else ((0.35, 0.25, 0.15, 1.0), None)
            k = self._mesh_version.get(branch_geom_name(i, cut_id), 0) + 1
            self._mesh_version[branch_geom_name(i, cut_id)] = k
            add_branch_meshes(spec, i, plant, BranchMesh(cut_id, lower, rgba=rgba, material=material), version=k)
            add_segment_extras(spec, i, plant, extra_kinds(self.scene.plants[i]), branch_ids=[cut_id], version=k)
        body_name = self._add_piece(spec, i, detached, density) if self.detach == "fall" else None
        self._rest[i] = kept
        self.detached.append((i, detached, body_name))
        if body_name is not None:
            self._falling[body_name] = [float(self.scene.data.time), None]
        self.scene.rebuild()
        self.scene.compliant[i] = plant
        prestress(self.scene.model, self.scene.data, plant, spec=spec, reset=False)
        self._truth = None

    def _add_piece(self, spec: mujoco.MjSpec, i: int, detached: PlantSkeleton, density: float) -> str:
        ground = spec.geom("ground")
        if ground is not None:
            ground.conaffinity |= _PIECE_BIT
        # The body frame is the piece's centre of mass with the plant frame's axes (a free body far from its
        # frame origin is badly conditioned); its geoms are placed relative to it.
        piece = piece_body(detached)
        T = self.plant_pose(i)
        body = spec.worldbody.add_body()
        body.name = f"plant{i}/cut{len(self.detached)}"
        body.pos = (T[:3, :3] @ piece.com + T[:3, 3]).tolist()
        body.quat = [float(np.cos(self.scene.plants[i].yaw / 2)), 0.0, 0.0,
                     float(np.sin(self.scene.plants[i].yaw / 2))]
        joint = body.add_freejoint()
        joint.damping = [PIECE_DAMPING, 0.0, 0.0]
        moments, iquat = piece.principal()
        body.explicitinertial = True
        body.mass = piece.mass
        body.ipos = [0.0, 0.0, 0.0]
        body.inertia = np.maximum(moments, 1e-12).tolist()
        body.iquat = iquat.tolist()
        # Contact: capsules along the piece, colliding with the ground only; drawn: the branch meshes.
        for k, (a, b, r) in enumerate(zip(piece.starts - piece.com, piece.ends - piece.com, piece.radii, strict=True)):
            g = body.add_geom()
            g.name = f"{body.name}/capsule{k}"
            g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            g.fromto = [*a.tolist(), *b.tolist()]
            g.size = [float(r), 0.0, 0.0]
            g.contype, g.conaffinity = _PIECE_BIT, 0
            g.group = 3
            g.rgba = [0.0, 0.0, 0.0, 0.0]
        geo = plant_geometry(detached, thorns=density > 0, crown=False)
        parts = [(f"branch{bm.branch_id}", bm.mesh, bm.rgba, bm.material) for bm in geo.branches]
        parts += [(name, tm, rgba, extra_material(name)) for name, tm, rgba in geo.extras]
        for name, tm, rgba, material in parts:
            g = body.add_geom()
            g.name = f"{body.name}/{name}"
            g.type = mujoco.mjtGeom.mjGEOM_MESH
            g.meshname = self._new_mesh(spec, g.name, tm)
            g.pos = (-piece.com).tolist()
            g.contype = g.conaffinity = 0
            g.group = 1
            g.rgba = list(rgba)
            if material is not None:
                g.material = ensure_plant_material(spec, material)
        return body.name
