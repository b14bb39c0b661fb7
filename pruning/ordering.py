"""Combining the cuts of several rules and ordering them so that earlier cuts do not block later ones.

:func:`order_cuts` does three things, in this order:

1. **Merge**: cuts on the same branch within ``merge_m`` (m of arc) of the most proximal one of their group
   become that one cut; its reason gains the others' rules and reasons.
2. **Subsume**: a cut whose target another kept cut removes is dropped: a cut further up the same branch
   than a lower cut, or a cut on any branch growing (through any number of branches) from a branch cut
   below where that growth leaves it ("subsumed by <rule> on branch <id>"). Descendants need the tree
   (``"parent"``); without it only cuts on the same branch are subsumed.
3. **Order**: the kept cuts go high and outside first, then inward and lower: descending by height above
   the bush's ground plus distance from its vertical axis (m), ties by branch id and arc length. A piece
   cut off high and outside falls clear of the bush instead of onto branches still to be cut, and the
   outer branches, gone first, no longer stand between the jaws and the inner cuts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rosebot.pruning.bush import Bush
from rosebot.pruning.cut import Cut
from rosebot.pruning.errors import PruningError
from rosebot.pruning.plant import PlantModel, check_plant

__all__ = ["MERGE_M", "DroppedCut", "order_cuts", "order_key"]

#: Cuts on one branch closer than this (m of arc) are one cut.
MERGE_M = 0.03


@dataclass(frozen=True)
class DroppedCut:
    """A cut left out of the combined list: the cut, why, and the kept cut that took its place (rule, branch)."""

    cut: Cut
    reason: str
    by_rule: str | None = None
    by_branch: int | None = None

    def to_dict(self) -> dict:
        """Return the dropped cut as a JSON-ready dict (m)."""
        return {"cut": self.cut.to_dict(), "reason": self.reason, "by_rule": self.by_rule, "by_branch": self.by_branch}

    @classmethod
    def from_dict(cls, d: dict) -> DroppedCut:
        """Return a DroppedCut from :meth:`to_dict`'s dict."""
        try:
            by_branch = d.get("by_branch")
            return cls(Cut.from_dict(d["cut"]), str(d["reason"]), d.get("by_rule"),
                       None if by_branch is None else int(by_branch))
        except (KeyError, TypeError) as e:
            raise PruningError(f"not a dropped-cut dict: {e!r}") from e


def order_key(cut: Cut, bush: Bush) -> float:
    """Return how early ``cut`` goes (larger first): its height above the ground plus its distance from the axis (m)."""
    return bush.height(cut.point) + float(np.linalg.norm(bush.radial(cut.point)))


def _offset(ds: float, way: str) -> str:
    return "at the same place" if ds < 0.0005 else f"{1e3 * ds:.0f} mm {way}"


def _merge(cuts: list[Cut], merge_m: float) -> tuple[list[Cut], list[DroppedCut]]:
    by_branch: dict[int, list[Cut]] = {}
    for c in cuts:
        by_branch.setdefault(c.branch_id, []).append(c)
    kept, dropped = [], []
    for group in by_branch.values():
        group = sorted(group, key=lambda c: c.s_m)
        while group:
            first, rest = group[0], group[1:]
            near = [c for c in rest if c.s_m - first.s_m <= merge_m]
            group = [c for c in rest if c.s_m - first.s_m > merge_m]
            if near:
                extra = " | ".join(f"also {c.rule} ({_offset(c.s_m - first.s_m, 'higher')}): {c.reason}" for c in near)
                merged = Cut(first.branch_id, first.point, first.normal, first.diameter_m, first.rule,
                             f"{first.reason} | {extra}", first.frame, first.s_m, first.approach, first.window_m)
                dropped += [DroppedCut(c, f"merged into the {first.rule} cut on branch {c.branch_id} "
                                          f"({_offset(c.s_m - first.s_m, 'lower')})", first.rule, first.branch_id)
                            for c in near]
                first = merged
            kept.append(first)
    return kept, dropped


def order_cuts(cuts: Sequence[Cut], plant: PlantModel, *, merge_m: float = MERGE_M
               ) -> tuple[tuple[Cut, ...], tuple[DroppedCut, ...]]:
    """Return (the cuts to make, in order; the cuts dropped, with why): merged, subsumed, high and outside first."""
    check_plant(plant)
    if not (isinstance(merge_m, (int, float)) and not isinstance(merge_m, bool) and np.isfinite(merge_m)
            and merge_m >= 0):
        raise PruningError(f"merge_m must be a number >= 0 (m), got {merge_m!r}")
    bush = Bush(plant)
    cuts = list(cuts)
    for c in cuts:
        if not isinstance(c, Cut):
            raise PruningError(f"cuts must hold Cut objects, got {type(c).__name__}")
        if c.frame != bush.frame:
            raise PruningError(f"a {c.rule} cut is in the frame {c.frame!r}, the plant in {bush.frame!r}")
        if c.branch_id not in bush.branches:
            raise PruningError(f"a {c.rule} cut is on branch {c.branch_id}, which the plant does not have")
    merged, dropped = _merge(cuts, merge_m)
    lowest = {}
    for c in merged:  # after merging, the most proximal cut of each branch
        if c.branch_id not in lowest or c.s_m < lowest[c.branch_id].s_m:
            lowest[c.branch_id] = c
    cut_s = {b: c.s_m for b, c in lowest.items()}
    kept = []
    for c in merged:
        by = lowest[c.branch_id] if lowest[c.branch_id] is not c else None
        above = bush.removed_by(c.branch_id, cut_s)
        if above is not None:
            by = lowest[above]
        if by is None:
            kept.append(c)
        else:
            where = "lower on the same branch" if by.branch_id == c.branch_id else "below it"
            dropped.append(DroppedCut(c, f"subsumed by {by.rule} on branch {by.branch_id} ({where})", by.rule,
                                      by.branch_id))
    kept.sort(key=lambda c: (-order_key(c, bush), c.branch_id, c.s_m))
    return tuple(kept), tuple(dropped)
