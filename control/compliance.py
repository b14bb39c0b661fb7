"""Wood the arm may push aside: how stiff a thin branch is where the arm would touch it, and how far it may go.

A branch is a cantilever clamped where it grows from its parent. Pushed sideways by ``delta`` (m) at arc
length ``s`` (m) from there, Euler-Bernoulli beam theory gives the force it pushes back with and the
bending strain at its clamp, where the strain is largest:

* stiffness ``k = 3 E I / s^3`` (N/m), ``I = pi r^4 / 4`` the second moment of area (m^4) of radius ``r``;
* strain ``eps = M r / (E I) = 3 r delta / s^2`` (the clamp moment ``M = k delta s``).

The estimate errs on the stiff side: it takes each capsule's end nearer the clamp (the stiffest point of it)
and the branch's radius at the clamp (a branch tapers, so it is nowhere stiffer), and treats the parent as rigid
(a real parent gives a little more); the strain is the clamp's, where the bending moment is largest. The planner
(:class:`rosebot.control.collision.CollisionWorld` with ``push`` limits) lets a link into such wood as long as
the force the pushed branches give back stays under ``PushLimits.max_force_n`` in all, every pushed branch stays
under ``PushLimits.strain_fraction`` of its breaking strain and none is pushed further than
``PushLimits.max_deflection_m`` (a soft twig 0.5 m long gives back under 1 N when swept 40 cm aside: a beam
model says nothing there). Forces in N, lengths in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rosebot.control.errors import ControlError

__all__ = ["Compliance", "Push", "PushLimits", "cantilever_compliance"]


def _positive(cls: str, name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not (
            np.isfinite(v) and v > 0):
        raise ControlError(f"{cls}.{name} must be a finite number > 0, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Compliance:
    """How a pushable capsule yields: N per m of deflection, clamp strain per m of deflection, breaking strain."""

    stiffness_n_per_m: float
    strain_per_m: float
    break_strain: float

    def __post_init__(self) -> None:
        for name in ("stiffness_n_per_m", "strain_per_m", "break_strain"):
            object.__setattr__(self, name, _positive("Compliance", name, getattr(self, name)))


@dataclass(frozen=True)
class PushLimits:
    """How hard the planner may push wood: total force (N), the share of each branch's breaking strain, and how
    far any branch may be pushed (m: small deflections, where the beam model holds and twigs bend rather than
    being swept aside by a link passing through them)."""

    max_force_n: float = 3.0
    strain_fraction: float = 0.5
    max_deflection_m: float = 0.05

    def __post_init__(self) -> None:
        _positive("PushLimits", "max_force_n", self.max_force_n)
        _positive("PushLimits", "max_deflection_m", self.max_deflection_m)
        if not (np.isfinite(self.strain_fraction) and 0.0 < self.strain_fraction <= 1.0):
            raise ControlError(f"PushLimits.strain_fraction must be in (0, 1], got {self.strain_fraction!r}")


@dataclass(frozen=True)
class Push:
    """One branch pushed at a posture: its name, the deflection needed (m), its force (N) and clamp strain."""

    obstacle: str
    deflection_m: float
    force_n: float
    strain: float


def cantilever_compliance(s_m: float, radius_m: float, young_pa: float, break_strain: float) -> Compliance:
    """Return the Compliance of a branch of radius ``radius_m`` (m) pushed ``s_m`` (m) from its clamp, E in Pa."""
    s = _positive("cantilever_compliance", "s_m", s_m)
    r = _positive("cantilever_compliance", "radius_m", radius_m)
    e = _positive("cantilever_compliance", "young_pa", young_pa)
    inertia = np.pi * r**4 / 4.0
    return Compliance(3.0 * e * inertia / s**3, 3.0 * r / s**2, break_strain)
