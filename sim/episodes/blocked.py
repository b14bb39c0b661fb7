"""What a cut that could not be planned ran into: the obstacles of its last plan's collisions, by kind.

A cut pose or path is ruled out by what the arm or tool would touch (``Unreachable.collisions``). For a report
the obstacles are sorted into ``BLOCKERS``:

* ``target_cane``: wood of the plant planned on whose push would move the cut point
  (:func:`rosebot.sim.robot.obstacles.push_keep_out`: the target, its path to the crown and what grows from
  that path above its first thin wood); with compliant wood the planner may never push it;
* ``thick_wood``: other wood at least ``PUSH_DIAMETER_M`` (16 mm) thick at its base, an obstacle always;
* ``thin_wood``: other, thinner wood: with compliant wood the push it took was past the push limits;
* ``robot``: the arm against itself or the mower it stands on (the ``robot_geoms`` the caller names);
* ``scenery``: the ground and the garden's other static geoms.

Branch obstacles are named ``<prefix>/branch<id>`` (``plant0`` for the ground truth, ``model`` for the plant
model): their ids are the plant's the caller passes.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

import numpy as np

from rosebot.sim.robot.obstacles import push_keep_out
from rosebot.sim.world.wood import PUSH_DIAMETER_M

__all__ = ["BLOCKERS", "blocked_by"]

BLOCKERS = ("target_cane", "thick_wood", "thin_wood", "robot", "scenery")
_BRANCH = re.compile(r"^(?:plant\d+|model)/branch(-?\d+)$")


def blocked_by(collisions: Iterable, plant, branch_id: int | None, robot_geoms: Iterable[str]) -> dict | None:
    """Return {kind: sorted obstacle names} (kinds of ``BLOCKERS`` with any) of ``collisions`` (``Collision``s),
    or None when there are none (no cut pose converged, or only singular ones).

    ``plant`` is the skeleton or plant model the branch obstacles come from (its ``branches`` with ``id``,
    ``parent``, ``points`` and ``radii``), ``branch_id`` the id in it of the branch being cut (None: unknown,
    then no wood counts as its cane), ``robot_geoms`` the names of the robot's own geoms and its mower's.
    """
    collisions = list(collisions)
    if not collisions:
        return None
    robot = set(robot_geoms)
    branches = {int(b.id): b for b in plant.branches} if plant is not None else {}
    cane = (push_keep_out(plant, branch_id) if plant is not None and branch_id is not None
            and int(branch_id) in branches else frozenset())
    out: dict[str, set[str]] = {}
    for c in collisions:
        name = str(c.obstacle)
        m = _BRANCH.match(name)
        if m is not None:
            bid = int(m.group(1))
            b = branches.get(bid)
            r0 = float(np.nan_to_num(np.asarray(b.radii, dtype=float)[0], nan=0.0)) if b is not None else 0.0
            kind = "target_cane" if bid in cane else ("thick_wood" if 2.0 * r0 >= PUSH_DIAMETER_M else "thin_wood")
        else:
            kind = "robot" if name in robot else "scenery"
        out.setdefault(kind, set()).add(name)
    return {k: sorted(out[k]) for k in BLOCKERS if k in out}
