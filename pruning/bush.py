"""What the rules share: a :class:`Bush` (the tree, the ground, the axis of a plant model) and how cuts are made.

A ``Bush`` is a read-only view of a :class:`~rosebot.pruning.plant.PlantModel` in the model's own z-up frame
(m): branch lengths, the tree (only when the plant knows ``"parent"``; otherwise every branch is a root),
where each branch leaves its parent (arc length on the parent), the **ground** (the lowest centreline
point: the crown on the ground) and the bush's **axis**, the vertical line through the centroid of the
roots' first points (the crown of a ground-truth plant).

Cuts are made only where the tool can make them (:func:`cut_fits`) and only inside the branch, between its
base and 5 mm short of its tip; :func:`removal_cuts` removes a branch (and what grows on it) at its base.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from rosebot.pruning.cut import Cut, Tool
from rosebot.pruning.geometry import arc_length, point_at, project_point, tangent_at
from rosebot.pruning.plant import PlantModel

__all__ = ["REMOVAL_WINDOW_M", "ROOT_CUT_M", "TIP_MARGIN_M", "Bush", "approach_at", "base_s", "cut_fits", "jaws",
           "make_cut", "removal_cuts", "removal_window"]

#: No cut closer than this to a branch's tip (m): the tip would be all that falls.
TIP_MARGIN_M = 0.005
#: A basal cane is removed this far (m) above where it starts: jaws and arm clear the ground and the crown.
ROOT_CUT_M = 0.04
#: A removal cut may move this far (m) out along the branch, a longer stub, where the jaws reach it better.
REMOVAL_WINDOW_M = 0.04


class Bush:
    """The tree, lengths, ground height and vertical axis of a plant model (its frame, m)."""

    def __init__(self, plant: PlantModel) -> None:
        self.plant = plant
        self.frame = str(plant.frame)
        self.features = frozenset(plant.features)
        self.branches = {int(b.id): b for b in plant.branches}
        self.ids = list(self.branches)
        self.points = {i: np.asarray(b.points, dtype=float) for i, b in self.branches.items()}
        self.radii = {i: np.asarray(b.radii, dtype=float) for i, b in self.branches.items()}
        self.arc = {i: arc_length(p) for i, p in self.points.items()}
        self.length = {i: float(a[-1]) for i, a in self.arc.items()}
        known = "parent" in self.features
        self.parent: dict[int, int | None] = {}
        for i, b in self.branches.items():
            p = b.parent if known else None
            self.parent[i] = int(p) if p is not None and int(p) in self.branches and int(p) != i else None
        # A parent chain that loops is no tree: break it at the branch that closes the loop.
        for i in self.ids:
            seen, j = {i}, self.parent[i]
            while j is not None:
                if j in seen:
                    self.parent[i] = None
                    break
                seen.add(j)
                j = self.parent[j]
        self.children: dict[int, list[int]] = {i: [] for i in self.ids}
        for i in self.ids:
            if self.parent[i] is not None:
                self.children[self.parent[i]].append(i)
        self.attach_s: dict[int, float] = {}
        for i in self.ids:
            p = self.parent[i]
            self.attach_s[i] = project_point(self.points[p], self.points[i][0])[0] if p is not None else 0.0
        self.roots = [i for i in self.ids if self.parent[i] is None]
        self.depth: dict[int, int] = {}
        for i in self.topological():
            self.depth[i] = 0 if self.parent[i] is None else self.depth[self.parent[i]] + 1
        if self.ids:
            self.ground_z = float(min(p[:, 2].min() for p in self.points.values()))
            starts = np.array([self.points[i][0, :2] for i in self.roots])
            self.axis_xy = starts.mean(axis=0)
        else:
            self.ground_z, self.axis_xy = 0.0, np.zeros(2)

    def topological(self) -> list[int]:
        """Return the branch ids, every parent before its children (roots in storage order)."""
        out, queue = [], deque(self.roots)
        while queue:
            i = queue.popleft()
            out.append(i)
            queue.extend(self.children[i])
        return out

    def descendants(self, bid: int) -> list[int]:
        """Return the ids of every branch growing on ``bid`` (children, their children, ...)."""
        out, stack = [], list(self.children[bid])
        while stack:
            i = stack.pop()
            out.append(i)
            stack.extend(self.children[i])
        return out

    def ancestors(self, bid: int) -> list[int]:
        """Return the ids from ``bid``'s root down to its parent (empty for a root)."""
        out, j = [], self.parent[bid]
        while j is not None:
            out.append(j)
            j = self.parent[j]
        return out[::-1]

    def removed_by(self, bid: int, cut_s: dict[int, float]) -> int | None:
        """Return the id of the lowest ancestor whose cut in ``cut_s`` ({branch: s, m}) removes ``bid``, or None."""
        chain = self.ancestors(bid) + [bid]
        for a, child in zip(chain[:-1], chain[1:], strict=True):
            if a in cut_s and cut_s[a] < self.attach_s[child]:
                return a
        return None

    def removed_with(self, bid: int, s: float) -> set[int]:
        """Return the ids of the branches a cut at arc length ``s`` (m) on ``bid`` takes off with it."""
        out: set[int] = set()
        for c in self.children[bid]:
            if self.attach_s[c] > s:
                out.add(c)
                out.update(self.descendants(c))
        return out

    def diameter_at(self, bid: int, s: float) -> float:
        """Return the branch diameter (m) at arc length ``s`` (m)."""
        return 2.0 * float(np.interp(s, self.arc[bid], self.radii[bid]))

    def base_diameter(self, bid: int) -> float:
        """Return the diameter (m) at the base: twice the median radius over its first 2 cm (3 samples at least)."""
        n = max(3, int(np.searchsorted(self.arc[bid], 0.02, side="right")))
        return 2.0 * float(np.median(self.radii[bid][:n]))

    def thickest(self, bid: int) -> float:
        """Return the largest diameter (m) along the branch after a 5-sample median (robust to noisy widths)."""
        r = self.radii[bid]
        if len(r) < 5:
            return 2.0 * float(np.median(r))
        win = np.lib.stride_tricks.sliding_window_view(np.pad(r, 2, mode="edge"), 5)
        return 2.0 * float(np.median(win, axis=1).max())

    def radial(self, p: np.ndarray) -> np.ndarray:
        """Return the horizontal offset (2,) (m) of point ``p`` from the bush's axis."""
        return np.asarray(p, dtype=float)[:2] - self.axis_xy

    def height(self, p: np.ndarray) -> float:
        """Return the height (m) of point ``p`` above the bush's ground (its lowest point)."""
        return float(p[2]) - self.ground_z

    def max_s(self, bid: int) -> float:
        """Return the largest arc length (m) a cut on ``bid`` may have: 5 mm short of the tip (half a short twig)."""
        return max(self.length[bid] - TIP_MARGIN_M, 0.5 * self.length[bid])


def jaws(tool: Tool) -> str:
    """Return the tool's jaws for a person, e.g. ``"14 mm jaws (they take 11.0 mm)"``."""
    return f"{1e3 * tool.jaw_opening_m:.0f} mm jaws (they take {1e3 * tool.max_diameter_m:.1f} mm)"


def cut_fits(bush: Bush, bid: int, s: float, tool: Tool) -> bool:
    """Return True when the tool can cut branch ``bid`` at arc length ``s`` (m): inside it and thin enough."""
    return 0.0 < s <= bush.max_s(bid) and bush.diameter_at(bid, s) <= tool.max_diameter_m + 1e-12


def approach_at(bush: Bush, p: np.ndarray, t: np.ndarray) -> np.ndarray | None:
    """Return a unit approach at point ``p`` across tangent ``t``: from outside the bush toward its axis, or None.

    The horizontal inward direction with its part along the branch removed; when that is within 15 degrees
    of the branch (or ``p`` is on the axis), the horizontal across the branch that points inward; None when
    the branch is vertical on the axis.
    """
    r = bush.radial(p)
    inward = np.array([-r[0], -r[1], 0.0])
    n = float(np.linalg.norm(inward))
    if n > 1e-6:
        inward /= n
        a = inward - np.dot(inward, t) * t
        if np.linalg.norm(a) >= 0.26:
            return a / np.linalg.norm(a)
    across = np.cross(t, [0.0, 0.0, 1.0])
    if np.linalg.norm(across) < 1e-6:
        return inward if n > 1e-6 else None
    across /= np.linalg.norm(across)
    return -across if n > 1e-6 and np.dot(across, inward) < 0 else across


def make_cut(bush: Bush, bid: int, s: float, rule: str, reason: str,
             window: tuple[float, float] = (0.0, 0.0)) -> Cut:
    """Return the Cut on branch ``bid`` at arc length ``s`` (m): centreline point, tangent normal, approach.

    ``window`` (m, before <= 0 <= after) is clipped to the branch: from its base to ``TIP_MARGIN_M`` short of its tip.
    """
    pts = bush.points[bid]
    p, r = point_at(pts, bush.radii[bid], s)
    t = tangent_at(pts, s)
    lo = max(float(window[0]), -float(s))
    hi = max(0.0, min(float(window[1]), bush.max_s(bid) - float(s)))
    return Cut(bid, p, t, 2.0 * r, rule, reason, bush.frame, float(s), approach_at(bush, p, t), (min(lo, 0.0), hi))


def removal_window(bush: Bush, bid: int, s: float, reach_m: float = REMOVAL_WINDOW_M) -> tuple[float, float]:
    """Return how far (m) a cut removing ``bid`` at ``s`` may move out along it: ``reach_m``, stopping 5 mm short
    of the first child that starts beyond ``s`` (moving past it would leave that child on the stub)."""
    later = [bush.attach_s[c] for c in bush.children[bid] if bush.attach_s[c] > s]
    hi = min([reach_m] + [a - 0.005 - s for a in later])
    return (0.0, max(hi, 0.0))


def base_s(bush: Bush, bid: int, offset_m: float) -> float:
    """Return the arc length (m) of a cut removing ``bid`` at its base: ``offset_m`` out from its parent's surface.

    The jaws are as wide as their opening either side of the blade: closer to the parent they would close on it
    too. A root (a basal cane) is cut ``ROOT_CUT_M`` above where it starts, where the arm clears the ground.
    Never beyond half the branch's length.
    """
    p = bush.parent[bid]
    if p is None:
        s0 = max(offset_m, ROOT_CUT_M)
    else:
        s0 = 0.5 * bush.diameter_at(p, bush.attach_s[bid]) + offset_m
    return min(s0, 0.5 * bush.length[bid])


def removal_cuts(bush: Bush, bid: int, tool: Tool, rule: str, reason: str, *, offset_m: float = 0.025,
                 max_stub_m: float = 0.0, also_children=None, stuck_children: bool = False
                 ) -> tuple[list[Cut], list[tuple[int, str]]]:
    """Return (cuts, notes) removing branch ``bid`` at its base (:func:`base_s`: ``offset_m`` from its parent).

    When the base is too thick for the tool the cut moves up the branch, at most ``max_stub_m`` (m), to the
    first point the jaws take; the children that leaves below the cut are removed the same way when
    ``also_children(child id)`` says so. When no point fits, a note says why and, with ``stuck_children``,
    the children chosen by ``also_children`` are removed instead.
    """
    s0 = base_s(bush, bid, offset_m)
    if cut_fits(bush, bid, s0, tool):
        return [make_cut(bush, bid, s0, rule, reason, removal_window(bush, bid, s0))], []
    d0 = bush.diameter_at(bid, s0)
    s_hi = min(s0 + max_stub_m, bush.max_s(bid))
    s_found = None
    if s_hi > s0:
        arc = bush.arc[bid]
        grid = np.unique(np.concatenate([np.arange(s0, s_hi, 0.002), arc[(arc > s0) & (arc <= s_hi)], [s_hi]]))
        ok = [s for s in grid if cut_fits(bush, bid, float(s), tool)]
        s_found = float(ok[0]) if ok else None
    take = also_children or (lambda c: True)
    cuts: list[Cut] = []
    notes: list[tuple[int, str]] = []
    if s_found is not None:
        higher = (f"{reason}; its base is {1e3 * d0:.1f} mm, too thick for the {jaws(tool)}: cut {s_found - s0:.3f} m "
                  f"higher, where it is {1e3 * bush.diameter_at(bid, s_found):.1f} mm")
        cuts.append(make_cut(bush, bid, s_found, rule, higher, removal_window(bush, bid, s_found)))
        below = [c for c in bush.children[bid] if bush.attach_s[c] <= s_found and take(c)]
    else:
        climb = f" and too thick for {max_stub_m:.2f} m above it" if max_stub_m > 0 else ""
        notes.append((bid, f"{reason}; but it is {1e3 * d0:.1f} mm at its base{climb}, more than the "
                           f"{jaws(tool)}: no cut (loppers needed)"))
        below = [c for c in bush.children[bid] if take(c)] if stuck_children else []
    for c in below:
        more, more_notes = removal_cuts(bush, c, tool, rule, f"grows on branch {bid} below where that is cut "
                                                             f"({reason})", offset_m=offset_m,
                                        max_stub_m=max_stub_m, also_children=also_children,
                                        stuck_children=stuck_children)
        cuts += more
        notes += more_notes
    return cuts, notes
