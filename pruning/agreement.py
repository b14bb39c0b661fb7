"""Do two sets of cuts agree? The measure rule decisions are judged by, on a reconstruction against the truth.

Every cut is placed on the ground-truth branch whose centreline passes nearest its point; two cuts are the same
decision when on the same branch within ``MATCH_ALONG_M`` of arc length (3 cm: a cut that severs the same
branch a little higher or lower does the same job). The matching is one-to-one, nearest pairs first.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rosebot.pruning.cut import Cut
from rosebot.pruning.geometry import project_point
from rosebot.pruning.plant import PlantModel

__all__ = ["MATCH_ALONG_M", "agreement", "place_cut"]

#: Two decisions are the same cut when on the same ground-truth branch within this arc length (m).
MATCH_ALONG_M = 0.03


def place_cut(plant: PlantModel, point: np.ndarray) -> tuple[int | None, float, float]:
    """Return (branch id, arc length s (m), distance (m)) of the branch of ``plant`` whose centreline passes nearest."""
    best: tuple[int | None, float, float] = (None, 0.0, float("inf"))
    for br in plant.branches:
        s, d = project_point(br.points, point)
        if d < best[2]:
            best = (int(br.id), float(s), float(d))
    return best


def agreement(chosen: Sequence[Cut], truth: Sequence[Cut], ground_truth: PlantModel,
              T_truth_chosen: np.ndarray | None = None) -> dict:
    """Return precision, recall, F1 and the matched (chosen, truth) index pairs of two cut lists on one plant.

    Every cut is placed on the ``ground_truth`` branch nearest its point (``chosen`` points first mapped by
    ``T_truth_chosen``, 4x4, into the ground truth's frame); a chosen cut matches an unmatched truth cut on the
    same branch within MATCH_ALONG_M (nearest first). No cuts on either side: all three are 1.
    """
    T = np.eye(4) if T_truth_chosen is None else np.asarray(T_truth_chosen, dtype=float)
    a = [place_cut(ground_truth, T[:3, :3] @ c.point + T[:3, 3]) for c in chosen]
    b = [place_cut(ground_truth, c.point) for c in truth]
    pairs = sorted((abs(x[1] - y[1]), i, j) for i, x in enumerate(a) for j, y in enumerate(b)
                   if x[0] is not None and x[0] == y[0] and abs(x[1] - y[1]) <= MATCH_ALONG_M)
    used_a, used_b, matches = set(), set(), []
    for _, i, j in pairs:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            matches.append((i, j))
    n = len(matches)
    precision = n / len(a) if a else (1.0 if not b else 0.0)
    recall = n / len(b) if b else (1.0 if not a else 0.0)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return {"precision": float(precision), "recall": float(recall), "f1": float(f1), "chosen": len(a),
            "truth": len(b), "matched": n, "matches": matches, "placed_chosen": a, "placed_truth": b}
