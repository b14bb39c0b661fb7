"""``crossing``: of two branches that cross or rub, remove the weaker one at its base.

Two branches (not parent and child) cross when their surfaces come within ``clearance_m`` of each other
somewhere that they had been apart before: going from either branch's base to the contact, the gap between
them was once wider than ``clearance_m + apart_m``. Canes that merely start together at the crown, or
siblings leaving the same node, never were apart, so they do not count. Of each crossing pair the weaker
is removed: the thinner at its base, then the younger (deeper in the tree, higher order), then the
shorter; when one is an ancestor of the other, the descendant. The tree (``"parent"``) is preferred:
without it parent/child pairs are told apart only by the "were apart" test.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from rosebot.pruning.bush import Bush, removal_cuts
from rosebot.pruning.cut import RuleResult, Tool
from rosebot.pruning.geometry import resample
from rosebot.pruning.params import check_number
from rosebot.pruning.plant import PlantModel
from rosebot.pruning.registry import rule

__all__ = ["crossing", "crossing_pairs"]

NAME = "crossing"


def crossing_pairs(bush: Bush, *, clearance_m: float = 0.005, apart_m: float = 0.01, step_m: float = 0.004
                   ) -> list[tuple[int, int, float, np.ndarray]]:
    """Return [(branch a, branch b, smallest surface gap (m), contact point (3,) m)] of the crossing pairs, a < b."""
    dense = {i: resample(bush.points[i], bush.radii[i], step_m) for i in bush.ids}
    if len(dense) < 2:
        return []
    pts = np.vstack([p for p, _ in dense.values()])
    rad = np.concatenate([r for _, r in dense.values()])
    owner = np.concatenate([np.full(len(r), i) for i, (_, r) in dense.items()])
    tree = cKDTree(pts)
    close = tree.query_pairs(2 * float(rad.max()) + clearance_m, output_type="ndarray")
    if len(close) == 0:
        return []
    a, b = close[:, 0], close[:, 1]
    gap = np.linalg.norm(pts[a] - pts[b], axis=1) - rad[a] - rad[b]
    keep = (gap < clearance_m) & (owner[a] != owner[b])
    candidates = {(int(min(x, y)), int(max(x, y))) for x, y in zip(owner[a][keep], owner[b][keep], strict=True)}
    out = []
    for i, j in sorted(candidates):
        if bush.parent[i] == j or bush.parent[j] == i:
            continue
        (pi, ri), (pj, rj) = dense[i], dense[j]
        d_ij, k_ij = cKDTree(pj).query(pi)  # along i: the gap to j
        gap_i = d_ij - ri - rj[k_ij]
        d_ji, k_ji = cKDTree(pi).query(pj)
        gap_j = d_ji - rj - ri[k_ji]
        best = None
        for g, own in ((gap_i, pi), (gap_j, pj)):
            apart = np.maximum.accumulate(g) > clearance_m + apart_m  # once wider, from the base to here
            hit = np.flatnonzero((g < clearance_m) & apart)
            if hit.size:
                k = int(hit[np.argmin(g[hit])])
                if best is None or g[k] < best[0]:
                    best = (float(g[k]), own[k])
        if best is not None:
            out.append((i, j, max(best[0], 0.0), best[1]))
    return out


@rule(NAME, needs=("parent",))
def crossing(plant: PlantModel, tool: Tool, *, clearance_m: float = 0.005, apart_m: float = 0.01,
             offset_m: float = 0.025) -> RuleResult:
    """Cut at its base the weaker of every two branches that cross or rub (surfaces within ``clearance_m``)."""
    clearance = check_number(NAME, "clearance_m", clearance_m, low=0.0, high=0.1, unit="m")
    apart = check_number(NAME, "apart_m", apart_m, low=0.0, high=0.5, unit="m")
    offset = check_number(NAME, "offset_m", offset_m, low=0.0, high=0.05, low_open=True, unit="m")
    bush = Bush(plant)
    if not bush.ids:
        return RuleResult(NAME, notes=((None, "the plant has no branches"),))
    pairs = sorted(crossing_pairs(bush, clearance_m=clearance, apart_m=apart), key=lambda x: x[2])
    tree_note = [] if "parent" in bush.features else [(None, "the plant has no branch tree (feature 'parent'): "
                                                             "parent and child are told apart only by having been "
                                                             "apart before they touch")]

    def strength(i: int) -> tuple[float, int, float]:
        return (round(bush.base_diameter(i), 4), -bush.depth[i], bush.length[i])

    cuts, notes, cut_s, removed = [], [], {}, set()
    for i, j, gap, where in pairs:
        if {i, j} & removed or bush.removed_by(i, cut_s) is not None or bush.removed_by(j, cut_s) is not None:
            continue  # a cut already parts them
        if i in bush.ancestors(j) or j in bush.ancestors(i):
            weak = j if i in bush.ancestors(j) else i
        else:
            weak = min((i, j), key=strength)
        other = j if weak == i else i
        touch = f"surfaces {1e3 * gap:.1f} mm apart" if gap >= 0.0001 else "surfaces touching"
        why = (f"crosses branch {other} ({touch} at ({where[0]:.3f}, {where[1]:.3f}, {where[2]:.3f}) m); the "
               f"weaker: {1e3 * bush.base_diameter(weak):.1f} vs "
               f"{1e3 * bush.base_diameter(other):.1f} mm at the base, order {bush.depth[weak]} vs "
               f"{bush.depth[other]}, {bush.length[weak]:.3f} vs {bush.length[other]:.3f} m long; removed at its base")
        more, more_notes = removal_cuts(bush, weak, tool, NAME, why, offset_m=offset, max_stub_m=0.05)
        cuts += more
        notes += more_notes
        if more:
            removed.add(weak)
            for c in more:
                cut_s[c.branch_id] = min(cut_s.get(c.branch_id, np.inf), c.s_m)
    if not cuts and not notes:
        notes.append((None, f"no two branches cross or rub (surfaces within {1e3 * clearance:.1f} mm)"))
    return RuleResult(NAME, tuple(cuts), tuple(tree_note + notes))
