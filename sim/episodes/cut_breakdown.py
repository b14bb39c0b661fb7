"""What became of the chosen cuts over many episodes: errors of the attempted ones by class, and why the others
were given up (``rosebot evaluate``'s ``cut_breakdown``).

From episode reports (``report.json`` dicts): every attempted cut's lateral error and its split (across the
jaws, along the approach, along the branch; m), median and 90th percentile, with the share within tolerance,
over all attempted cuts and by the aimed branch's true diameter, by the close look's distance (its first view's
camera to the cut point) and by season; a count for each reason a chosen cut was not attempted, with the cuts
lost from view split into those where the ground truth has a branch within ``LOST_BRANCH_NEAR_M`` of the
survey's point (a real loss) and the others (a phantom the survey saw: giving it up is right); for the cuts
not planned (``ik``, ``planning``) how many ran into each kind of obstacle (``blocked_by``: a cut counts once
for every kind it met; ``no_collision`` when none ruled it out); and what the close looks cost (simulated and
wall seconds).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DIAMETER_CLASSES", "DISTANCE_CLASSES", "LOST_BRANCH_NEAR_M", "class_of", "cut_breakdown"]

#: Diameter classes (m, upper bounds) and look distances (m, upper bounds) of the breakdowns.
DIAMETER_CLASSES = ((0.004, "< 4 mm"), (0.007, "4-7 mm"), (0.010, "7-10 mm"), (np.inf, ">= 10 mm"))
DISTANCE_CLASSES = ((0.25, "< 0.25 m"), (0.29, "0.25-0.29 m"), (np.inf, ">= 0.29 m"))
#: A cut lost from view is a real loss when the aimed ground-truth branch passes this near its point (m).
LOST_BRANCH_NEAR_M = 0.02


def class_of(v: float | None, classes) -> str:
    """Return the name of the first of ``classes`` ((upper bound, name), ...) above ``v``; ``unknown`` for None."""
    if v is None:
        return "unknown"
    return next(name for hi, name in classes if v < hi)


def _quantiles(values: list[float]) -> dict | None:
    v = np.asarray([x for x in values if x is not None], float)
    return {"median": float(np.median(v)), "p90": float(np.quantile(v, 0.9))} if len(v) else None


def _stats(cuts: list[dict]) -> dict:
    """Return the count, share within tolerance and error quantiles (m) of attempted cuts."""
    within = sum(bool(c.get("within_tolerance")) for c in cuts)
    return {"attempted": len(cuts), "within_tolerance": within,
            "within_tolerance_rate": within / len(cuts) if cuts else None,
            "lateral_m": _quantiles([c.get("lateral_error_m") for c in cuts]),
            "across_jaws_m": _quantiles([c.get("across_jaws_error_m") for c in cuts]),
            "along_approach_m": _quantiles([c.get("approach_error_m") for c in cuts]),
            "along_m": _quantiles([c.get("along_error_m") for c in cuts])}


def _look_distance(c: dict) -> float | None:
    look = c.get("close_look") or {}
    views = look.get("views") or []
    if not views:
        return None
    eye = np.asarray(views[0]["T_world_cam"], float)[:3, 3]
    return float(np.linalg.norm(eye - np.asarray(c["target_m"], float)))


def cut_breakdown(reports: list[dict]) -> dict:
    """Return the breakdown (see the module docstring) of the cuts of ``reports`` (report.json dicts)."""
    attempted, chosen = [], []
    for r in reports:
        season = str(r.get("season"))
        for c in r.get("cuts", []):
            c = {**c, "_season": season}
            chosen.append(c)
            if c.get("attempted") and c.get("lateral_error_m") is not None:
                attempted.append(c)

    def by(label) -> dict:
        groups: dict[str, list[dict]] = {}
        for c in attempted:
            groups.setdefault(label(c), []).append(c)
        return {k: _stats(v) for k, v in sorted(groups.items())}

    reasons: dict[str, int] = {}
    for c in chosen:
        if not c.get("attempted"):
            kind = c.get("failure_kind") or "unknown"
            if kind == "lost_from_view":
                near = c.get("aim_distance_m")
                kind = ("lost_from_view (branch there)" if near is not None and near <= LOST_BRANCH_NEAR_M
                        else "lost_from_view (phantom)")
            reasons[kind] = reasons.get(kind, 0) + 1
    blockers: dict[str, int] = {}
    for c in chosen:
        if not c.get("attempted") and c.get("failure_kind") in ("ik", "planning"):
            for kind in c.get("blocked_by") or {"no_collision": ()}:
                blockers[kind] = blockers.get(kind, 0) + 1
    real_lost = reasons.get("lost_from_view (branch there)", 0)
    looks = [c["close_look"] for c in chosen if c.get("close_look")]
    return {"chosen": len(chosen), **_stats(attempted),
            "by_diameter": by(lambda c: class_of(c.get("branch_diameter_m"), DIAMETER_CLASSES)),
            "by_distance": by(lambda c: class_of(_look_distance(c), DISTANCE_CLASSES)),
            "by_season": by(lambda c: c["_season"]),
            "not_attempted": dict(sorted(reasons.items())),
            "not_planned_blocked_by": dict(sorted(blockers.items())),
            "lost_from_view_with_branch_rate": real_lost / len(chosen) if chosen else None,
            "close_look": {"looks": len(looks), "sim_s": _quantiles([x.get("sim_s") for x in looks]),
                           "wall_s": _quantiles([x.get("wall_s") for x in looks]),
                           "views": _quantiles([len(x.get("views", [])) for x in looks])}}
