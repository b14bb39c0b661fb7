"""What the arm does to compliant wood: contact force on the plant, branches touched, how far the wood moves.

:class:`PlantContactMeter` is a step hook (see :func:`rosebot.sim.robot.execution.execute_plan`) for scenes
built with ``wood="compliant"``. After every physics step it reads MuJoCo's contacts between the arm's geoms
(every body under ``arm/``: links, cutter, camera) and the wood's capsules (``plant<i>/wood/<branch>.<segment>``):

* the contact force on the plant: each contact's force (normal and friction, ``mj_contactForce``, N) summed
  over the arm-wood contacts of the step; the meter keeps the most of any step;
* the branches touched (plant index, branch id);
* the deflection of the wood: how far every centreline sample is from where it stands at rest (m), the most
  of any sample and, by branch, the most each branch moved; read at every step the arm touches the wood and
  every ``DEFLECTION_EVERY`` steps otherwise (the wood swings back at a few Hz: 10 ms misses little).

Contacts and poses after ``mj_step`` are those of the state the step started from (one step, 2 ms, behind).
:meth:`PlantContactMeter.reset` starts a new count (one cut); :meth:`summary` reports it. A cut, which
rebuilds the wood, keeps the maxima counted so far.
"""

from __future__ import annotations

import mujoco
import numpy as np

from rosebot.sim.errors import SimError
from rosebot.sim.world.compliant_plant import WOOD_GEOM_PATTERN, WoodTable, wood_table
from rosebot.sim.world.scene import ARM_PREFIX, Scene

__all__ = ["DEFLECTION_EVERY", "PlantContactMeter"]

#: Without contact, the wood's deflection is read every this many steps.
DEFLECTION_EVERY = 5


class PlantContactMeter:
    """Step hook measuring the arm's contact force on compliant wood, the branches it touches, the wood's deflection."""

    def __init__(self, scene: Scene) -> None:
        if not isinstance(scene, Scene):
            raise SimError(f"scene must be a Scene, got {type(scene).__name__}")
        if not scene.compliant:
            raise SimError("scene must have compliant wood (build_scene(..., wood='compliant')) to meter contacts")
        self.scene = scene
        self._model: mujoco.MjModel | None = None
        self._force = np.zeros(6)
        self._steps = 0
        self.reset()

    def reset(self) -> None:
        """Return None; start a new count: no force, nothing touched, no deflection."""
        self.max_force_n = 0.0
        self.touched: set[tuple[int, int]] = set()
        self._branch_max: dict[tuple[int, int], float] = {}
        self._sample_max: list[np.ndarray] = []
        if self._model is not None:
            self._sample_max = [np.zeros(len(t.rest_world)) for t in self._tables]

    def _refresh(self) -> None:
        m = self.scene.model
        if self._model is m:
            return
        if self._model is not None:
            self._fold()
        self._model = m
        self._tables: list[WoodTable] = [wood_table(m, cp) for cp in self.scene.compliant]
        self._sample_max = [np.zeros(len(t.rest_world)) for t in self._tables]
        body_arm = np.array([m.body(b).name.startswith(ARM_PREFIX) for b in range(m.nbody)])
        self._arm = body_arm[np.asarray(m.geom_bodyid)]
        self._wood = np.full((m.ngeom, 2), -1, dtype=int)
        for g in range(m.ngeom):
            hit = WOOD_GEOM_PATTERN.match(m.geom(g).name)
            if hit:
                self._wood[g] = (int(hit.group(1)), int(hit.group(2)))

    def _fold(self) -> None:
        """Fold the per-sample maxima into the per-branch ones (before the samples change)."""
        for i, (t, mx) in enumerate(zip(self._tables, self._sample_max, strict=True)):
            for bid in np.unique(t.sample_branch):
                key = (i, int(bid))
                self._branch_max[key] = max(self._branch_max.get(key, 0.0), float(mx[t.sample_branch == bid].max()))

    def __call__(self, scene: Scene, t: float) -> None:
        """Return None; as a step hook, count this step's arm-wood contacts and the wood's deflection."""
        self._refresh()
        m, d = scene.model, scene.data
        total = 0.0
        if d.ncon:
            geoms = np.asarray(d.contact.geom)[: d.ncon]
            a, b = geoms[:, 0], geoms[:, 1]
            on_arm, on_wood = self._arm[a] | self._arm[b], (self._wood[a, 0] >= 0) | (self._wood[b, 0] >= 0)
            for k in np.flatnonzero(on_arm & on_wood):
                mujoco.mj_contactForce(m, d, int(k), self._force)
                total += float(np.linalg.norm(self._force[:3]))
                g = a[k] if self._wood[a[k], 0] >= 0 else b[k]
                self.touched.add((int(self._wood[g, 0]), int(self._wood[g, 1])))
        self.max_force_n = max(self.max_force_n, total)
        self._steps += 1
        if total == 0.0 and self._steps % DEFLECTION_EVERY:
            return
        for mx, table in zip(self._sample_max, self._tables, strict=True):
            if table.awake(d):  # asleep, it has not moved since it was last read
                np.maximum(mx, table.deflections(d), out=mx)

    def branch_deflections(self, plant_index: int = 0) -> dict[int, float]:
        """Return {branch id: the most any of its samples moved from rest (m)} of plant ``plant_index`` so far."""
        self._refresh()
        self._fold()
        return {bid: v for (i, bid), v in self._branch_max.items() if i == plant_index}

    def summary(self, target_branch_id: int | None = None, plant_index: int = 0) -> dict:
        """Return the count so far as a JSON-ready dict: N, m, the branches touched and the target's deflection."""
        defl = self.branch_deflections(plant_index)
        worst = max(defl, key=defl.get) if defl else None
        return {"max_contact_force_n": float(self.max_force_n),
                "max_deflection_m": float(defl[worst]) if worst is not None else 0.0,
                "max_deflection_branch_id": worst,
                "target_deflection_m": (float(defl.get(int(target_branch_id), 0.0))
                                        if target_branch_id is not None else None),
                "branches_touched": sorted(bid for i, bid in self.touched if i == plant_index)}
