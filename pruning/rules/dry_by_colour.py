"""``dry_by_colour``: remove branches whose bark looks dry or dead, judged by colour alone (HSV thresholds).

Healthy rose wood is green to red-brown: saturated, with a hue from red through green. Dry wood is tan and
dead wood dark brown to grey: both have lost saturation. A sample looks dry when its saturation is under
``min_saturation``, its hue is outside ``hue_min_deg``..``hue_max_deg`` (negative values wrap round red,
-20 is 340 deg), or it is darker than ``min_value``; a branch looks dry when at least ``min_fraction`` of
its samples do. Saturation does not change when the light dims, so the test holds in sun and shade.

It needs only the colour (``"colour"``), so it runs on a vision reconstruction as on the ground truth.
Dry-looking wood is removed like dead wood: the topmost dry branch of each dry part is cut just above where
it leaves a healthy-looking parent (or at the base of a cane), moving up at most ``max_stub_m`` when the
base is too thick for the jaws; dry branches below such a cut are removed on their own.
"""

from __future__ import annotations

import numpy as np

from rosebot.pruning.bush import Bush, removal_cuts
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.params import ParamError, check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["dry_by_colour", "dry_fraction", "looks_dry", "rgb_to_hsv"]

NAME = "dry_by_colour"


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """Return (N, 3) hue (deg, 0..360), saturation (0..1) and value (0..1) of (N, 3) RGB colours in 0..1."""
    c = np.clip(np.asarray(rgb, dtype=float).reshape(-1, 3), 0.0, 1.0)
    mx, mn = c.max(axis=1), c.min(axis=1)
    delta = mx - mn
    safe = np.where(delta > 0, delta, 1.0)
    r, g, b = c.T
    h = np.where(mx == r, ((g - b) / safe) % 6.0, np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0))
    h = np.where(delta > 0, 60.0 * h, 0.0)
    s = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return np.column_stack([h, s, mx])


def looks_dry(rgb: np.ndarray, *, min_saturation: float = 0.55, hue_min_deg: float = -20.0,
              hue_max_deg: float = 100.0, min_value: float = 0.05) -> np.ndarray:
    """Return an (N,) bool array: True where an RGB colour (0..1) looks like dry or dead bark."""
    hsv = rgb_to_hsv(rgb)
    hue = (hsv[:, 0] - hue_min_deg) % 360.0  # degrees past the start of the healthy range
    healthy_hue = hue <= (hue_max_deg - hue_min_deg)
    return (hsv[:, 1] < min_saturation) | ~healthy_hue | (hsv[:, 2] < min_value)


def dry_fraction(plant: PlantModel, **thresholds) -> dict[int, float]:
    """Return {branch id: fraction of its colour samples that look dry} (``thresholds`` as :func:`looks_dry`)."""
    return {int(b.id): float(np.mean(looks_dry(np.asarray(b.colours, dtype=float), **thresholds)))
            for b in plant.branches}


@rule(NAME, needs=("colour",))
def dry_by_colour(plant: PlantModel, tool: Tool, *, min_saturation: float = 0.55, hue_min_deg: float = -20.0,
                  hue_max_deg: float = 100.0, min_value: float = 0.05, min_fraction: float = 0.5,
                  offset_m: float = 0.025, max_stub_m: float = 0.2) -> RuleResult:
    """Cut the branches whose bark colour looks dry or dead (tan, brown, grey), just above healthy wood."""
    sat = check_number(NAME, "min_saturation", min_saturation, low=0.0, high=1.0)
    lo = check_number(NAME, "hue_min_deg", hue_min_deg, low=-180.0, high=360.0, unit="deg")
    hi = check_number(NAME, "hue_max_deg", hue_max_deg, low=-180.0, high=360.0, unit="deg")
    if not lo < hi <= lo + 360.0:
        raise ParamError(NAME, "hue_max_deg", f"must be above hue_min_deg ({lo:g}) and at most 360 deg past it, "
                                              f"got {hue_max_deg!r}")
    val = check_number(NAME, "min_value", min_value, low=0.0, high=1.0)
    frac = check_number(NAME, "min_fraction", min_fraction, low=0.0, high=1.0, low_open=True)
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    stub = check_number(NAME, "max_stub_m", max_stub_m, low=0.0, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    if "colour" not in bush.features:
        return RuleResult(NAME, notes=((None, "the plant's colours were not observed (feature 'colour'): dry wood "
                                              "not judged"),))
    thresholds = {"min_saturation": sat, "hue_min_deg": lo, "hue_max_deg": hi, "min_value": val}
    fractions = dry_fraction(plant, **thresholds)
    dry = {b for b, f in fractions.items() if f >= frac}
    cuts, notes = [], []
    for bid in bush.topological():
        if bid not in dry or bush.parent[bid] in dry:
            continue
        hsv = np.median(rgb_to_hsv(np.asarray(bush.branches[bid].colours, dtype=float)), axis=0)
        where = (f"just above where it leaves branch {bush.parent[bid]}" if bush.parent[bid] is not None
                 else "at its base")
        why = (f"looks dry: {fractions[bid]:.0%} of its samples are dry-coloured (median hue {hsv[0]:.0f} deg, "
               f"saturation {hsv[1]:.2f}, value {hsv[2]:.2f}; healthy bark has saturation >= {sat:.2f} and hue "
               f"{lo:g}..{hi:g} deg); cut {where}")
        more, more_notes = removal_cuts(bush, bid, tool, NAME, why, offset_m=offset, max_stub_m=stub,
                                        also_children=lambda c: c in dry, stuck_children=True)
        cuts += more
        notes += more_notes
    if not cuts and not notes:
        notes.append((None, f"no branch looks dry (saturation under {sat:.2f}, hue outside {lo:g}..{hi:g} deg)"))
    return RuleResult(NAME, tuple(cuts), tuple(notes))
