"""A seeded gusting wind on compliant wood: MuJoCo's ``option.wind`` with air drag, driven once a physics step.

Air (``AIR_DENSITY`` 1.204 kg/m^3, ``AIR_VISCOSITY`` 1.8e-5 Pa s, at 20 C) makes MuJoCo's fluid model act on
every body with mass: each is dragged as its equivalent inertia box moving through air (MuJoCo's inertia-based
model, quadratic and viscous drag). A twig segment is a slender box, as a real twig is a slender cylinder; its
leaves, riding on the segment, add their mass and so their area.

:class:`Wind` is a step hook (see :func:`rosebot.sim.robot.execution.execute_plan`). Before each step it sets
``model.opt.wind`` (world frame, m/s) to

* speed ``mean_mps * max(0, 1 + GUST_FRACTION * g(t))``, ``g`` an Ornstein-Uhlenbeck process of unit variance
  and time constant ``GUST_TIME_S`` (gusts of about 40 % of the mean, a few seconds long);
* horizontal, from a bearing drawn at the start, wandering by ``DIRECTION_WANDER_RAD`` times a second OU
  process of time constant ``WANDER_TIME_S``.

Both processes are advanced exactly (not by Euler steps) from one ``numpy.random.Generator``, so the same seed
gives the same wind. Still wood may not sleep in a wind (the wind would not wake it): a scene built with
``air=True`` (:func:`rosebot.sim.world.scene.build_scene`) keeps it awake and has the air. Wind makes sense on
compliant wood only; rigid wood does not move.
"""

from __future__ import annotations

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["AIR_DENSITY", "AIR_VISCOSITY", "DIRECTION_WANDER_RAD", "GUST_FRACTION", "GUST_TIME_S", "MAX_WIND_MPS",
           "WANDER_TIME_S", "Wind", "check_wind"]

AIR_DENSITY = 1.204
AIR_VISCOSITY = 1.8e-5
#: Gusts: the standard deviation of the speed over its mean, and their time constant (s).
GUST_FRACTION = 0.4
GUST_TIME_S = 2.0
#: How far the wind's bearing wanders (rad, standard deviation) and how slowly (s).
DIRECTION_WANDER_RAD = np.deg2rad(15.0)
WANDER_TIME_S = 5.0
#: The strongest mean wind accepted (m/s): a strong breeze (Beaufort 6); no one prunes in a gale.
MAX_WIND_MPS = 12.0


def check_wind(mean_mps: object, name: str = "wind") -> float:
    """Return ``mean_mps`` as a float (m/s) after checking it is a number in [0, MAX_WIND_MPS]."""
    if isinstance(mean_mps, bool) or not isinstance(mean_mps, (int, float, np.integer, np.floating)) or not (
            np.isfinite(mean_mps) and 0.0 <= mean_mps <= MAX_WIND_MPS):
        raise SimError(f"{name} must be a mean wind speed in [0, {MAX_WIND_MPS:g}] m/s, got {mean_mps!r}")
    return float(mean_mps)


class Wind:
    """Step hook: a seeded gusting horizontal wind of mean ``mean_mps`` (m/s), written to ``model.opt.wind``."""

    def __init__(self, mean_mps: float, rng: np.random.Generator) -> None:
        self.mean_mps = check_wind(mean_mps, "mean_mps")
        if not isinstance(rng, np.random.Generator):
            raise SimError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.rng = rng
        self.bearing_rad = float(rng.uniform(-np.pi, np.pi))
        self._gust = float(rng.standard_normal())
        self._wander = float(rng.standard_normal())
        self._t: float | None = None
        #: The most speed the wind reached (m/s).
        self.max_speed_mps = 0.0

    def velocity(self) -> np.ndarray:
        """Return the wind now (world frame, m/s)."""
        speed = self.mean_mps * max(0.0, 1.0 + GUST_FRACTION * self._gust)
        a = self.bearing_rad + DIRECTION_WANDER_RAD * self._wander
        return np.array([speed * np.cos(a), speed * np.sin(a), 0.0])

    def _advance(self, dt: float) -> None:
        for attr, tau in (("_gust", GUST_TIME_S), ("_wander", WANDER_TIME_S)):
            decay = np.exp(-dt / tau)
            setattr(self, attr, getattr(self, attr) * decay + np.sqrt(1.0 - decay**2) * self.rng.standard_normal())

    def __call__(self, scene, t: float) -> None:
        """Return None; as a step hook, advance the gusts to sim time ``t`` (s) and set the scene's wind."""
        if self._t is not None and t > self._t:
            self._advance(t - self._t)
        self._t = t
        v = self.velocity()
        self.max_speed_mps = max(self.max_speed_mps, float(np.linalg.norm(v)))
        scene.model.opt.wind[:] = v

    def to_dict(self) -> dict:
        """Return the wind's settings and what it did as a JSON-ready dict (m/s, rad)."""
        return {"mean_mps": self.mean_mps, "bearing_rad": self.bearing_rad, "gust_fraction": GUST_FRACTION,
                "gust_time_s": GUST_TIME_S, "max_speed_mps": self.max_speed_mps}
