"""Bark colours of rose wood: young to old along each branch, by health, and where they sit in the bark atlas.

A generated branch's colour at each centreline sample is ``mix(young, old, age) * brightness``: ``age`` is the
wood's age in [0, 1] (0: this season's shoot, 1: the oldest wood at the base of an old cane), ``young`` one of
the palettes below (healthy shoots: fresh green to red, the colours rose shoots take; dry wood tan; dead wood
blackened brown for a dieback tip), ``old`` the state's old-wood colour (healthy: olive brown; dry: brown;
dead: grey) and ``brightness`` a per-branch factor. Healthy colours keep an HSV saturation >= 0.60 and dry or
dead ones <= 0.49 at every age, so the pruning rule ``dry_by_colour`` reads health from colour alone.

The bark atlas (texture ``bark_atlas`` of :mod:`rosebot.sim.world.textures`) draws every palette as one
column: ``ATLAS_COLUMN_PX`` wide, rows from age 0 (v = 0) to age 1 (v = 1), with streaks, lenticels and, on
old wood, grey flecks and fissures; a branch mesh maps round-the-tube to the middle half of its column and
its age to v, so the rendered bark follows the same gradient (columns are power-of-two aligned, so mipmaps
never blend two palettes until the branch is under half a pixel wide).
"""

from __future__ import annotations

import numpy as np

from rosebot.sim.errors import SimError

__all__ = [
    "ATLAS_COLUMNS",
    "ATLAS_COLUMN_PX",
    "ATLAS_GAIN",
    "ATLAS_ROWS",
    "DEAD_COLUMN",
    "DRY_COLUMN",
    "HEALTHY_PALETTES",
    "OLD_COLOURS",
    "YOUNG_COLOURS",
    "bark_colours",
    "column_of",
]

#: Young healthy bark, fresh green (palette 0) to the red of vigorous new shoots (palette 5).
HEALTHY_PALETTES = 6
_GREEN = np.array([0.32, 0.50, 0.14])
_RED = np.array([0.52, 0.16, 0.10])
#: Young colour of every atlas column: the healthy palettes, then dry (tan) and dead (blackened brown).
YOUNG_COLOURS: tuple[tuple[float, float, float], ...] = (
    *(tuple(float(x) for x in np.round(_GREEN + (_RED - _GREEN) * k / (HEALTHY_PALETTES - 1), 4))
      for k in range(HEALTHY_PALETTES)),
    (0.56, 0.45, 0.29),
    (0.19, 0.14, 0.10),
)
#: Old-wood colour of each state (age 1).
OLD_COLOURS: dict[str, tuple[float, float, float]] = {
    "healthy": (0.36, 0.30, 0.14),
    "dry": (0.46, 0.36, 0.24),
    "dead": (0.37, 0.35, 0.33),
}
DRY_COLUMN = HEALTHY_PALETTES
DEAD_COLUMN = HEALTHY_PALETTES + 1
ATLAS_COLUMNS = HEALTHY_PALETTES + 2
#: Atlas column width and height (px); 8 columns of 32 px make a 256 x 1024 texture.
ATLAS_COLUMN_PX = 32
ATLAS_ROWS = 1024
#: The atlas stores colour x ATLAS_GAIN (headroom for a geom tint <= 1 that carries the branch's brightness).
ATLAS_GAIN = 1.4


def column_of(state: str, palette: int = 0) -> int:
    """Return the atlas column of a branch in ``state`` (healthy: its ``palette``, 0..HEALTHY_PALETTES-1)."""
    if state == "healthy":
        if not (0 <= int(palette) < HEALTHY_PALETTES):
            raise SimError(f"palette must be in [0, {HEALTHY_PALETTES - 1}], got {palette!r}")
        return int(palette)
    if state == "dry":
        return DRY_COLUMN
    if state == "dead":
        return DEAD_COLUMN
    raise SimError(f"state must be one of healthy, dry, dead, got {state!r}")


def _old_of(column: int) -> np.ndarray:
    state = "healthy" if column < HEALTHY_PALETTES else ("dry" if column == DRY_COLUMN else "dead")
    return np.asarray(OLD_COLOURS[state])


def bark_colours(column: int, ages: np.ndarray, brightness: float = 1.0) -> np.ndarray:
    """Return the (N, 3) RGB bark colours (0..1) of atlas ``column`` at wood ``ages`` (N,) in [0, 1]."""
    a = np.clip(np.asarray(ages, dtype=float), 0.0, 1.0)[:, None]
    young = np.asarray(YOUNG_COLOURS[int(column)])
    return np.clip(((1.0 - a) * young + a * _old_of(int(column))) * float(brightness), 0.0, 1.0)
