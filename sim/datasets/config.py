"""What a dataset is made of: ``DatasetConfig`` (plants, views, environments, season, folds, seeds) and its plants."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["DATASET_ENVIRONMENTS", "DISTANCE_RANGE", "ELEVATION_RANGE_DEG", "FORMAT", "N_FOLDS", "ROLL_DEG",
           "WIND_SECONDS", "DatasetConfig", "plant_setup"]

FORMAT = "rosebot.dataset/1"
#: The four environments of a default dataset (one fold each).
DATASET_ENVIRONMENTS = ("garden", "brick_wall", "fence", "rose_bed")
N_FOLDS = 4
#: View distances from the look-at point (m): how the robot looks, from its cutting range (the close look
#: stops 0.27 m from the cut point, the jaws 0.15 m in front of the camera) out to its survey range (0.4-0.7 m).
DISTANCE_RANGE = (0.18, 0.7)
ELEVATION_RANGE_DEG = (-5.0, 60.0)
ROLL_DEG = 15.0
#: With a wind, each bush is drawn as this many seconds (simulated) of its wind leave it.
WIND_SECONDS = 2.0


def _positive_int(name: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
        raise SimError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


@dataclass(frozen=True)
class DatasetConfig:
    """What ``dataset make`` renders: plants x views samples over ``envs``, from ``seed``, at ``width`` x ``height``.

    ``season``: every bush's season (a ``plant_generator.SEASONS`` name or a foliage fraction in [0, 1]); None
    (the default) lets the generator draw one per bush, and the params then record no season. ``wind`` (mean m/s,
    0: still air): every bush is drawn bent as ``WIND_SECONDS`` of a seeded gusting wind leave its compliant wood
    (:func:`rosebot.sim.world.wind.wind_bent`); labels, depth and the saved skeleton are the bent bush.
    """

    plants: int
    views: int
    seed: int = 0
    envs: tuple[str, ...] = DATASET_ENVIRONMENTS
    width: int | None = None
    height: int | None = None
    randomize: bool = True
    distance_range: tuple[float, float] = DISTANCE_RANGE
    cutter: bool = True
    #: Multisamples a pixel of the RGB images (0: none; 2, 4, 8 anti-alias thin branches, labels stay exact).
    msaa: int = 0
    season: str | float | None = None
    wind: float = 0.0

    def __post_init__(self) -> None:
        from rosebot.sim.world.environments import ENVIRONMENTS

        _positive_int("plants", self.plants)
        _positive_int("views", self.views)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise SimError(f"seed must be a non-negative integer, got {self.seed!r}")
        envs = tuple(self.envs)
        if not envs:
            raise SimError(f"envs must name at least one environment of {sorted(ENVIRONMENTS)}")
        for e in envs:
            if e not in ENVIRONMENTS:
                raise SimError(f"envs: {e!r} is not an environment; expected names from {sorted(ENVIRONMENTS)}")
        if len(set(envs)) != len(envs):
            raise SimError(f"envs must not repeat a name, got {list(envs)}")
        object.__setattr__(self, "envs", envs)
        if (self.width is None) != (self.height is None):
            raise SimError(f"width and height must be given together, got {self.width!r} x {self.height!r}")
        if self.width is not None:
            _positive_int("width", self.width)
            _positive_int("height", self.height)
        try:
            lo, hi = (float(x) for x in self.distance_range)
        except (TypeError, ValueError):
            raise SimError(f"distance_range must be (min, max) in metres, got {self.distance_range!r}") from None
        if not (0.15 <= lo < hi <= 3.0):
            raise SimError(f"distance_range must satisfy 0.15 <= min < max <= 3.0 m (the tool tip is 0.15 m in "
                               f"front of the camera), got {self.distance_range!r}")
        object.__setattr__(self, "distance_range", (lo, hi))
        from rosebot.sim.render.renderer import check_msaa

        object.__setattr__(self, "msaa", check_msaa(self.msaa))
        from rosebot.sim.world.wind import check_wind

        object.__setattr__(self, "wind", check_wind(self.wind, "wind"))
        if self.season is not None:
            from rosebot.sim.world.plant_generator import season_foliage

            season_foliage(self.season)  # one line naming the season
            if not isinstance(self.season, str):
                object.__setattr__(self, "season", float(self.season))

    @property
    def n_samples(self) -> int:
        """Return the number of samples (plants x views)."""
        return self.plants * self.views

    @property
    def folds(self) -> dict[str, list[str]]:
        """Return {fold index as str: environment names} (folds by environment, at most 4)."""
        n = min(N_FOLDS, len(self.envs))
        return {str(k): [e for j, e in enumerate(self.envs) if j % n == k] for k in range(n)}

    def env_of(self, plant: int) -> str:
        """Return the environment of plant ``plant``."""
        return self.envs[plant % len(self.envs)]

    def fold_of(self, plant: int) -> int:
        """Return the cross-validation fold of plant ``plant`` (its environment's)."""
        return (plant % len(self.envs)) % min(N_FOLDS, len(self.envs))

    def plant_seed(self, plant: int) -> int:
        """Return the seed of plant ``plant``'s generator (``numpy.random.default_rng(plant_seed)``)."""
        return int(np.random.SeedSequence([int(self.seed), int(plant), 0]).generate_state(1)[0])

    def scene_seed(self, plant: int) -> int:
        """Return the seed of plant ``plant``'s scene (environment layout and its yaw)."""
        return int(np.random.SeedSequence([int(self.seed), int(plant), 1]).generate_state(1)[0])

    def view_rng(self, plant: int, view: int) -> np.random.Generator:
        """Return the generator of view ``view`` of plant ``plant`` (pose, light, camera effects)."""
        return np.random.default_rng([int(self.seed), int(plant), int(view), 2])

    def sample_id(self, plant: int, view: int) -> str:
        """Return the id (folder name) of a sample."""
        return f"{plant * self.views + view:06d}"

    def to_dict(self) -> dict:
        """Return the config as a JSON-ready dict."""
        d = asdict(self)
        d["envs"] = list(self.envs)
        d["distance_range"] = list(self.distance_range)
        if not self.msaa:  # datasets made before anti-aliasing existed keep their recorded parameters
            del d["msaa"]
        if self.season is None:  # as msaa: a season drawn per bush, as in datasets made before --season
            del d["season"]
        if not self.wind:  # as msaa: still air, as in datasets made before --wind
            del d["wind"]
        return d



@lru_cache(maxsize=4)
def plant_setup(cfg: DatasetConfig, plant: int):
    """Return (PlantSkeleton, yaw in rad) of plant ``plant`` of ``cfg``: the bush (in ``cfg.season``, bent by
    ``cfg.wind``; plant frame) and its yaw."""
    from rosebot.sim.world.plant_generator import generate_plant

    skeleton = generate_plant(np.random.default_rng(cfg.plant_seed(plant)), season=cfg.season)
    if cfg.wind:
        from rosebot.sim.world.wind import wind_bent

        skeleton, _ = wind_bent(skeleton, cfg.wind, WIND_SECONDS, np.random.default_rng([cfg.seed, plant, 4]))
    yaw = float(np.random.default_rng([cfg.seed, plant, 3]).uniform(0.0, 2 * np.pi))
    return skeleton, yaw

