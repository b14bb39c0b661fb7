"""Rose wood as an elastic material: Young's and shear moduli from wood age and state, density, rigidity, breaking.

The numbers (SI units: Pa, kg/m^3, m) and where they come from:

* **Young's modulus** E: living branches of woody plants measure 0.7-4.6 GPa in bending (``E_RANGE_PA``; green
  shoots at the low end, lignified old wood at the high end). A bush draws its own two ends from ``rng``
  (:func:`draw_wood`): this season's wood ``e_young`` uniform in 0.7-1.5 GPa and the oldest wood ``e_old`` in
  2.5-4.6 GPa, so bushes differ as cultivars and growing conditions do. A sample of wood age ``a`` (0 this
  season .. 1 oldest: ``Branch.ages``, drawn by :mod:`rosebot.sim.world.plant_generator`) has
  ``E = e_young + (e_old - e_young) a^0.7`` (lignification is fastest in the first season). Dry wood has lost
  its water and is ``DRY_STIFFENING`` = 1.15x stiffer, dead wood is decayed and ``DEAD_SOFTENING`` = 0.8x as
  stiff; every E is clipped to ``E_RANGE_PA``. A branch without ages reads as ``DEFAULT_AGE``.
* **Shear modulus** G = E / ``E_OVER_G`` (14): wood is strongly anisotropic, its longitudinal shear moduli are
  about 1/12-1/20 of E along the grain (USDA Wood Handbook, FPL-GTR-282, table 5-1, G_LR/E_L and G_LT/E_L of
  hardwoods), not the isotropic E / 2.6.
* **Density**: ``WOOD_DENSITY`` of :mod:`rosebot.sim.robot.pieces` (fresh wood, 900 kg/m^3), the one source.
* **Rigid above** ``RIGID_DIAMETER_M`` = 16 mm: wood at least that thick is built without joints (welded).
  Measured (``python -m rosebot.sim.world.cable_branch``): a cantilever of 16 mm wood 0.15 m long (the longest
  run of wood that thick on the canes of 30 generated bushes, seeds 0-29, is 0.16 m, the mean 7 mm) under the
  arm's typical push ``PUSH_FORCE_N`` = 5 N (the contact force the servo environment tolerates before it
  penalises, ``rosebot.sim.envs.rose_servo``) at E = 2 GPa (wood that thick is a cane's old base, age >= 0.6:
  E >= 1.96 GPa but for dead wood of the softest bushes) bends 0.88 mm at its tip, under half the jaws' least
  cut tolerance (2 mm, for a 10 mm branch); 0.5 % of the generated wood's segments are that thick.
* **Breaking**: green wood breaks when the stress of its outer fibre, E times the bending strain ``kappa r``
  (curvature times radius), reaches its modulus of rupture: the strain limit is ``MOR / E``. Living wood has
  ``MOR_HEALTHY_PA`` = 40 MPa (green hardwoods: 35-70 MPa, Wood Handbook table 5-3a); dry wood is brittle (0.6x)
  and dead wood decayed (0.35x). So a 1 GPa green shoot takes 4 % strain, 4 GPa old wood 1 %. The model
  does not break the wood itself: :func:`broken` names every place past its limit, and the caller reports it as
  a broken-branch event (see :func:`rosebot.sim.world.cable_branch.cable_breaks`); nothing passes silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rosebot.sim.errors import SimError, check_choice
from rosebot.sim.robot.pieces import WOOD_DENSITY
from rosebot.sim.world.plant_skeleton import BRANCH_STATES, Branch, PlantSkeleton

__all__ = ["DEAD_SOFTENING", "DEFAULT_AGE", "DRY_STIFFENING", "E_OLD_RANGE_PA", "E_OVER_G", "E_RANGE_PA",
           "E_YOUNG_RANGE_PA", "MOR_HEALTHY_PA", "PLANNED_MAX_DEFLECTION_M", "PLANNED_PUSH_FORCE_N",
           "PLANNED_STRAIN_FRACTION", "PUSH_DIAMETER_M", "PUSH_FORCE_N", "RIGID_DIAMETER_M", "WOOD_DENSITY",
           "WoodMaterial",
           "branch_moduli", "break_strain", "broken", "bush_wood", "draw_wood", "second_moment", "shear_modulus",
           "young_modulus"]

#: Published Young's modulus of living branches (Pa): every E of the model lies in it.
E_RANGE_PA = (0.7e9, 4.6e9)
#: A bush's modulus of this season's wood is drawn uniform in this (Pa).
E_YOUNG_RANGE_PA = (0.7e9, 1.5e9)
#: A bush's modulus of its oldest wood is drawn uniform in this (Pa).
E_OLD_RANGE_PA = (2.5e9, 4.6e9)
#: E rises with wood age a as a**AGE_EXPONENT between the two.
AGE_EXPONENT = 0.7
#: Dry wood is this much stiffer than healthy wood of its age; dead (decayed) wood this much softer.
DRY_STIFFENING = 1.15
DEAD_SOFTENING = 0.8
#: Wood age read for a branch without ``ages`` (0 this season .. 1 oldest).
DEFAULT_AGE = 0.5
#: E over the longitudinal shear modulus G of wood (Wood Handbook: 12-20 for hardwoods).
E_OVER_G = 14.0
#: Modulus of rupture of living (green) wood (Pa); dry and dead wood keep these fractions of it.
MOR_HEALTHY_PA = 40e6
MOR_FRACTION = {"healthy": 1.0, "dry": 0.6, "dead": 0.35}
#: The arm's typical push on wood (N): the contact force the servo environment tolerates before it penalises.
PUSH_FORCE_N = 5.0
#: Wood at least this thick (m, diameter) is rigid: see the module docstring for the measurement.
RIGID_DIAMETER_M = 0.016
#: The planner may push branches thinner than this (m, diameter at their base) aside, within its push limits
#: (:mod:`rosebot.control.compliance`): all the wood the simulation makes compliant; thicker wood is rigid in the
#: simulation and stays an obstacle. The force and strain limits decide how far: a 15 mm cane of 3 GPa wood pushes
#: back with 1.8 N when pushed 1 cm at 0.5 m from the crown, with 14 N at 0.25 m (refused).
PUSH_DIAMETER_M = RIGID_DIAMETER_M
#: The planner's push limits: the force all pushed wood gives back (N, under the servo environment's
#: ``PUSH_FORCE_N``), the share of a pushed branch's breaking strain it may take, and how far it may go.
PLANNED_PUSH_FORCE_N = 3.0
PLANNED_STRAIN_FRACTION = 0.5
#: How far the planner may push any branch (m): measured, a 0.74 N planned push swept a 5 mm twig 0.56 m long
#: 0.42 m aside (seed 14), far outside small deflections.
PLANNED_MAX_DEFLECTION_M = 0.05


@dataclass(frozen=True)
class WoodMaterial:
    """One bush's wood: Young's modulus of this season's wood ``e_young`` and of its oldest wood ``e_old`` (Pa)."""

    e_young: float
    e_old: float

    def __post_init__(self) -> None:
        lo, hi = E_RANGE_PA
        for name in ("e_young", "e_old"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and lo <= float(v) <= hi):
                raise SimError(f"WoodMaterial.{name} must be in {lo:.3g}..{hi:.3g} Pa, got {v!r}")
        if self.e_old < self.e_young:
            raise SimError(f"WoodMaterial.e_old ({self.e_old:.3g} Pa) must be >= e_young ({self.e_young:.3g} Pa)")

    def to_dict(self) -> dict:
        """Return the material as a JSON-ready dict (Pa)."""
        return {"e_young": float(self.e_young), "e_old": float(self.e_old)}


def draw_wood(rng: np.random.Generator) -> WoodMaterial:
    """Return a bush's WoodMaterial drawn from ``rng``: E (Pa) of young and of old wood, uniform in their ranges."""
    if not isinstance(rng, np.random.Generator):
        raise SimError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    e_young = float(rng.uniform(*E_YOUNG_RANGE_PA))
    e_old = float(rng.uniform(*E_OLD_RANGE_PA))
    return WoodMaterial(e_young=e_young, e_old=max(e_old, e_young))


def bush_wood(skeleton: PlantSkeleton) -> WoodMaterial:
    """Return the bush's own WoodMaterial (Pa), drawn from its ``mesh_seed``: the same wood in every scene."""
    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    return draw_wood(np.random.default_rng([int(skeleton.params.get("mesh_seed", 0)), 21]))


def _ages(ages: object) -> np.ndarray:
    a = np.atleast_1d(np.asarray(ages, dtype=np.float64))
    if a.ndim != 1 or not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1):
        raise SimError(f"ages must be wood ages in [0, 1] (0 this season .. 1 oldest), got {np.asarray(ages)!r}")
    return a


def young_modulus(material: WoodMaterial, ages: object, state: str = "healthy") -> np.ndarray:
    """Return Young's modulus (Pa) of wood of ``ages`` (array, 0..1) and ``state`` (``BRANCH_STATES``) of a bush."""
    if not isinstance(material, WoodMaterial):
        raise SimError(f"material must be a WoodMaterial, got {type(material).__name__}")
    check_choice("state", state, BRANCH_STATES)
    a = _ages(ages)
    e = material.e_young + (material.e_old - material.e_young) * a**AGE_EXPONENT
    if state == "dry":
        e = e * DRY_STIFFENING
    elif state == "dead":
        e = e * DEAD_SOFTENING
    return np.clip(e, *E_RANGE_PA)


def shear_modulus(young: object) -> np.ndarray:
    """Return the longitudinal shear modulus G (Pa) of wood of Young's modulus ``young`` (Pa): E / ``E_OVER_G``."""
    e = np.asarray(young, dtype=np.float64)
    if not (np.all(np.isfinite(e)) and np.all(e > 0)):
        raise SimError(f"young must be positive Young's moduli (Pa), got {e!r}")
    return e / E_OVER_G


def branch_moduli(material: WoodMaterial, branch: Branch) -> tuple[np.ndarray, np.ndarray]:
    """Return (E (N,), G (N,)) in Pa at every centreline sample of ``branch``, from its ages and state."""
    if not isinstance(branch, Branch):
        raise SimError(f"branch must be a Branch, got {type(branch).__name__}")
    ages = branch.ages if branch.ages is not None else np.full(len(branch.points), DEFAULT_AGE)
    e = young_modulus(material, ages, branch.state)
    return e, shear_modulus(e)


def second_moment(radius: object) -> np.ndarray:
    """Return the second moment of area I = pi r^4 / 4 (m^4) of a round section of ``radius`` (m)."""
    r = np.asarray(radius, dtype=np.float64)
    if not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise SimError(f"radius must be positive (m), got {r!r}")
    return np.pi * r**4 / 4.0


def break_strain(young: object, state: str = "healthy") -> np.ndarray:
    """Return the bending strain (outer fibre, dimensionless) at which wood of ``young`` (Pa) and ``state`` breaks."""
    check_choice("state", state, BRANCH_STATES)
    e = np.asarray(young, dtype=np.float64)
    if not (np.all(np.isfinite(e)) and np.all(e > 0)):
        raise SimError(f"young must be positive Young's moduli (Pa), got {e!r}")
    return MOR_HEALTHY_PA * MOR_FRACTION[state] / e


def broken(strain: object, limit: object) -> np.ndarray:
    """Return the indices where the bending ``strain`` (array) exceeds its breaking ``limit`` (same shape)."""
    s = np.asarray(strain, dtype=np.float64)
    lim = np.broadcast_to(np.asarray(limit, dtype=np.float64), s.shape)
    if not np.all(np.isfinite(s)):
        raise SimError("strain must be finite: the wood's state is not (the physics went unstable?)")
    return np.flatnonzero(s > lim)
