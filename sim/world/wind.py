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

:func:`wind_bent` is a bush as a wind leaves it after a while: the bush alone (its own wood, gravity, air), blown
on with every step watched, read back as the deformed ``PlantSkeleton`` (``rosebot dataset make --wind``).
"""

from __future__ import annotations

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["AIR_DENSITY", "AIR_VISCOSITY", "DIRECTION_WANDER_RAD", "GUST_FRACTION", "GUST_TIME_S", "MAX_WIND_MPS",
           "WANDER_TIME_S", "Wind", "check_wind", "wind_bent"]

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


def wind_bent(skeleton, mean_mps: float, seconds: float, rng: np.random.Generator):
    """Return (the PlantSkeleton as ``seconds`` s of this wind leave it, plant frame; what the run showed).

    The bush stands in the episodes' compliant scene (:func:`rosebot.sim.world.scene.build_scene` with
    ``air=True``, the default garden: its own wood, prestressed under gravity, its leaves and flowers riding on
    the wood and dragged with it) and a :class:`Wind` of mean ``mean_mps`` (m/s) drawn from ``rng`` blows on it
    for ``seconds`` of simulated time, every step watched (:class:`rosebot.sim.robot.execution.PhysicsWatch`).
    What it showed (a JSON-ready dict): the wind's settings, its most speed (m/s), the largest deflection of any
    centreline sample from rest (m) and the ids of the branches bent past their breaking strain (the model's wood
    bends on: they stand as bent). The bent skeleton has the same branches, ids, radii and samples; its ``params``
    gain ``"wind"`` (that dict). SimError when the physics goes unstable.
    """
    import mujoco

    from rosebot.sim.robot.execution import PhysicsWatch
    from rosebot.sim.world.compliant_plant import deformed_skeleton
    from rosebot.sim.world.plant_mesh import plant_geometry
    from rosebot.sim.world.plant_skeleton import PlantSkeleton
    from rosebot.sim.world.scene import build_scene

    if not isinstance(skeleton, PlantSkeleton):
        raise SimError(f"skeleton must be a PlantSkeleton, got {type(skeleton).__name__}")
    mean_mps = check_wind(mean_mps, "mean_mps")
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float, np.integer, np.floating)) or not (
            np.isfinite(seconds) and 0.0 < seconds <= 60.0):
        raise SimError(f"seconds must be in (0, 60] s of simulated wind, got {seconds!r}")
    wind = Wind(mean_mps, rng)
    scene = build_scene([plant_geometry(skeleton)], wood="compliant", skeletons=[skeleton], air=True)
    watch = PhysicsWatch(scene)
    for _ in range(int(round(float(seconds) / scene.model.opt.timestep))):
        wind(scene, scene.data.time)
        mujoco.mj_step(scene.model, scene.data)
        problem = watch.check_step()
        if problem is not None:
            raise SimError(f"physics went unstable in a {mean_mps:g} m/s wind: {problem}")
    mujoco.mj_kinematics(scene.model, scene.data)
    bent = deformed_skeleton(scene.model, scene.data, scene.compliant[0])
    moved = max(float(np.linalg.norm(np.asarray(a.points) - np.asarray(b.points), axis=1).max())
                for a, b in zip(bent.branches, skeleton.branches, strict=True))
    branch_of = {c.name: int(bid) for bid, c in scene.compliant[0].cables.items()}
    broken = sorted({branch_of[w.cable] for w in watch.wood_breaks})
    shown = {**wind.to_dict(), "seconds": float(seconds), "max_deflection_m": moved, "broken_branches": broken}
    return PlantSkeleton(bent.branches, bent.leaves, bent.flowers, {**bent.params, "wind": shown}), shown
