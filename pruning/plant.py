"""What a pruning rule reads: a plant as branches with centrelines, radii and colours, in one stated z-up frame.

Both the simulator's ground truth (``rosebot.sim.world.plant_skeleton.PlantSkeleton``) and the vision
pipeline's ``rosebot.vision.reconstruction.Reconstruction`` (once moved out of the camera frame with
``Reconstruction.transformed``) satisfy :class:`PlantModel`. Rules use only what the protocol names, so
they run on either, and on a real robot's reconstructions.

A plant model's frame is right-handed with **z up** (the plant frame: crown at the origin, or the world
frame: ground at z = 0); all lengths are metres. ``features`` says what the model knows beyond geometry:

* ``"parent"``: each branch's parent is known (``parent`` is the id of another branch of the plant, any
  other value, e.g. 0, -1 or None, means a root: it grows from the crown or its parent is unknown);
* ``"state"``: each branch has ``state`` in ``{"healthy", "dry", "dead"}`` (the simulator knows it;
  vision estimates colour instead);
* ``"buds"``: each branch has ``buds`` with ``s`` (arc length, m), ``position`` and ``facing``
  (``"outward"`` / ``"inward"``);
* ``"colour"``: ``colours`` per centreline sample are observed (RGB in [0, 1]).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from rosebot.pruning.errors import PruningError

__all__ = ["FEATURES", "PlantBranch", "PlantModel", "branch_by_id", "check_plant", "parent_of"]

#: Plant features a rule may need (see the module docstring).
FEATURES = ("parent", "state", "buds", "colour")


@runtime_checkable
class PlantBranch(Protocol):
    """One branch: id, centreline (N, 3) m, radius per sample (N,) m, colour per sample (N, 3) RGB 0..1, parent."""

    @property
    def id(self) -> int: ...

    @property
    def points(self) -> np.ndarray: ...

    @property
    def radii(self) -> np.ndarray: ...

    @property
    def colours(self) -> np.ndarray: ...

    @property
    def parent(self) -> int | None: ...


@runtime_checkable
class PlantModel(Protocol):
    """A plant: its branches, the name of its z-up frame, and the features it knows."""

    @property
    def branches(self) -> Sequence[PlantBranch]: ...

    @property
    def frame(self) -> str: ...

    @property
    def features(self) -> frozenset[str]: ...


def check_plant(plant: object, name: str = "plant") -> PlantModel:
    """Return ``plant`` after checking it is a z-up PlantModel with well-formed branches; raise PruningError."""
    for attr in ("branches", "frame", "features"):
        if not hasattr(plant, attr):
            raise PruningError(f"{name} must be a plant model (branches, frame, features), e.g. a PlantSkeleton "
                               f"or a Reconstruction in a z-up frame; {type(plant).__name__} has no {attr!r}")
    if not getattr(plant, "z_up", True):
        raise PruningError(f"{name} is in the frame {plant.frame!r}, which is not z-up; move it to the world or "
                           "plant frame first (Reconstruction.transformed)")
    unknown = set(plant.features) - set(FEATURES)
    if unknown:
        raise PruningError(f"{name}.features has unknown names {sorted(unknown)}; known: {list(FEATURES)}")
    ids = set()
    for b in plant.branches:
        for attr in ("id", "points", "radii", "colours", "parent"):
            if not hasattr(b, attr):
                raise PruningError(f"{name}: a branch ({type(b).__name__}) has no {attr!r}")
        p, r = np.asarray(b.points), np.asarray(b.radii)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1 or r.shape != (len(p),):
            raise PruningError(f"{name}: branch {b.id} needs points (N, 3) m and radii (N,) m, got {p.shape} and "
                               f"{r.shape}")
        if int(b.id) in ids:
            raise PruningError(f"{name}: branch id {b.id} appears twice")
        ids.add(int(b.id))
    return plant


def branch_by_id(plant: PlantModel) -> dict[int, PlantBranch]:
    """Return {branch id: branch} of ``plant``."""
    return {int(b.id): b for b in plant.branches}


def parent_of(branch: PlantBranch, ids: set[int] | dict) -> int | None:
    """Return the id of ``branch``'s parent among ``ids``, or None when it is a root (crown, or unknown)."""
    p = branch.parent
    return int(p) if p is not None and int(p) in ids and int(p) != int(branch.id) else None
