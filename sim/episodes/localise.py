"""The close look measured on its own (``rosebot localise``): seeded trials, each one cut point found again.

Each trial grows the bush of its seed (``seed + k`` for trial ``k``, so all four gardens take turns as in
``rosebot evaluate``), parks the mower at its seeded stand-off and picks, with the seed's ``close_look``
generator, a clean cut point on the ground truth (:func:`rosebot.pruning.rules.clean_cut_points`). It stands
for the survey's estimate by moving that point by a random offset of up to ``offset_m`` (uniform in the
ball), turning its tangent by up to ``TANGENT_NOISE_RAD`` and scaling its diameter by 0.8-1.25. The cut to
that estimate is planned as an episode plans it (on the ground truth: no survey ran, so there is no plant
model to avoid), the arm goes to the plan's view pose and the close look of :mod:`.close_look` runs exactly
as in an episode, its last view from the pre-cut pose of the cut planned to what it found. A point whose cut
cannot be planned is replaced by the next (at most ``MAX_POINTS``).

The result is compared with the ground truth at that moment:

* **found**: the close look returned a segment, the ground-truth branch nearest its point is the target, and it
  is sure enough that an episode would cut (:func:`rosebot.vision.close_look.give_up_reason`; a look given up
  is counted apart, ``given_up``);
* **lateral error**: the distance (m) from the localised cut point to the target's centreline, split into
  across the jaws (the cut frame's x: tangent x approach), along the approach, and along the branch (the arc
  length from the intended point); **within tolerance** when the lateral error is at most
  ``(jaw opening - true diameter) / 2`` (:func:`rosebot.control.accuracy.cut_error`, the episodes' one
  definition);
* **stages**: the same views localised again with each vision stage switched off (``sweep``, ``close``,
  ``stereo``, ``subpixel``, ``find_radius``), so each stage's gain is measured on the same trials; ``roll`` is
  a motion, measured by a run with ``without=("roll",)``.

Trials run in parallel processes (``workers``) and resume: each writes ``<runs>/trial_<seed>.json``
atomically, and ``<runs>/localise.json`` holds the settings a resumed run must share.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rosebot.control.ik import Unreachable
from rosebot.control.segments import Plan
from rosebot.pruning import Cut
from rosebot.sim.episodes.close_look import CloseLookConfig, close_look
from rosebot.sim.episodes.cut_breakdown import DIAMETER_CLASSES, DISTANCE_CLASSES, class_of
from rosebot.sim.episodes.cut_errors import error_split
from rosebot.sim.episodes.episode import EpisodeConfig, _Episode
from rosebot.sim.episodes.plant_models import aim_at
from rosebot.sim.errors import SimError
from rosebot.sim.files import write_json
from rosebot.vision.close_look import STAGES, BranchEstimate, localise_segment

__all__ = ["ABLATIONS", "LocaliseSettings", "aggregate_trials", "localise_trials", "run_trial"]

#: The survey's tangent error stood for: a turn of up to this much (rad).
TANGENT_NOISE_RAD = float(np.deg2rad(10.0))
#: Cut points tried per trial before it is reported as having none reachable.
MAX_POINTS = 6
#: The vision stages each trial measures by switching one off on the same views.
ABLATIONS = ("sweep", "close", "stereo", "subpixel", "find_radius")
_PARAMS = "localise.json"
_FORMAT = "rosebot.localise/1"


@dataclass(frozen=True)
class LocaliseSettings:
    """What every trial shares: the estimate's offset (m), season, masks, stages switched off, arithmetic."""

    offset_m: float = 0.02
    season: str | float | None = None
    oracle_mask: bool = False
    without: tuple[str, ...] = ()
    precision: str = "fp32"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.offset_m) and 0.0 <= self.offset_m <= 0.1):
            raise SimError(f"offset_m must be in [0, 0.1] (m), got {self.offset_m!r}")
        bad = set(self.without) - (STAGES | {"roll"})
        if bad:
            raise SimError(f"without has unknown stages {sorted(bad)}; expected some of {sorted(STAGES | {'roll'})}")
        object.__setattr__(self, "without", tuple(sorted(set(self.without))))
        EpisodeConfig(season=self.season, precision=self.precision)  # one line naming a bad season or precision

    def close_look_config(self) -> CloseLookConfig:
        """Return the close look's settings these trials run."""
        return CloseLookConfig(stages=STAGES - set(self.without), roll="roll" not in self.without,
                               oracle_mask=self.oracle_mask)

    def to_dict(self) -> dict:
        """Return the settings as a JSON-ready dict."""
        return {"offset_m": self.offset_m, "season": self.season, "oracle_mask": self.oracle_mask,
                "without": list(self.without), "precision": self.precision}


def _estimate(rng: np.random.Generator, cut: Cut, offset_m: float) -> Cut:
    """Return ``cut`` (world) as the survey might have estimated it: moved, turned and rescaled at random."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    point = cut.point + d * offset_m * float(rng.random()) ** (1.0 / 3.0)
    axis = np.cross(cut.normal, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    a = TANGENT_NOISE_RAD * float(rng.random())
    t = cut.normal * np.cos(a) + np.cross(axis, cut.normal) * np.sin(a)
    diameter = cut.diameter_m * float(rng.uniform(0.8, 1.25))
    return Cut(cut.branch_id, point, t / np.linalg.norm(t), diameter, cut.rule, cut.reason, "world", cut.s_m,
               cut.approach, cut.window_m)


def _judge(result, ep, target_id: int, true_cut: Cut, approach_w: np.ndarray, last_view: int | None) -> dict:
    """Return found / within tolerance / errors of a LocalisedSegment against the ground truth now.

    Found: localised on the target branch, surely enough that an episode would cut it (a look given up, see
    :func:`rosebot.vision.close_look.give_up_reason`, is not found and says so).
    """
    from rosebot.control.accuracy import cut_tolerance
    from rosebot.vision.close_look import give_up_reason

    if not result.found:
        return {"found": False, "reason": result.reason}
    tolerance = cut_tolerance(min(result.diameter_m, ep.tool.max_diameter_m), ep.robot.cutter.jaw_opening_m)
    why = give_up_reason(result, tolerance, last_view)
    if why is not None:
        return {"found": False, "reason": f"given up: {why}", "given_up": True}
    aim = aim_at(ep.cutter.skeletons[0], ep.T_wp, result.point)
    if aim.branch_id != target_id:
        return {"found": False, "reason": f"localised branch {aim.branch_id} ({1000 * aim.distance_m:.1f} mm off it), "
                                          f"not the target {target_id}", "wrong_branch": True}
    truth = ep.cutter.skeletons[0].branch(target_id)
    out = {"found": True, **error_split(truth.points, truth.radii, ep.T_wp, result.point, true_cut.point, approach_w,
                                        ep.robot.cutter.jaw_opening_m)}
    out["uncertainty_m"] = result.uncertainty_m
    out["diameter_estimate_m"] = result.diameter_m
    out["views_used"] = len(result.views_used)
    return out


def run_trial(seed: int, settings: LocaliseSettings, looks: list | None = None) -> dict:
    """Return one trial's record (JSON-ready; world frame, m, s): the target, the estimate, the look, the errors.

    ``looks`` (a list) receives the CloseLook itself, images and all, with the true cut and the episode state,
    which the caller then closes.
    """
    from rosebot.pruning.rules.clean_cut_points import clean_cut_points

    config = EpisodeConfig(seed=seed, video=False, season=settings.season, precision=settings.precision)
    t0 = time.perf_counter()
    ep = _Episode(config, None, lambda *a, **k: None)
    try:
        ep.plan_on_truth = True
        rng = ep.seeds.rng("close_look")
        skeleton = ep.cutter.skeletons[0]
        cuts = [c.transformed(ep.T_wp, "world") for c in clean_cut_points(skeleton, ep.tool).cuts]
        record = {"seed": seed, "env": config.environment, "season": skeleton.params.get("season"),
                  "points_tried": 0}
        if not cuts:
            return {**record, "skipped": "the bush has no clean cut point"}
        for idx in rng.permutation(len(cuts))[:MAX_POINTS]:
            true_cut = cuts[int(idx)]
            est = _estimate(rng, true_cut, settings.offset_m)
            record["points_tried"] += 1
            plan = ep.plan(est)
            if isinstance(plan, Unreachable):
                continue
            names = [s.name for s in plan.plan.segments]
            inward = ep.execute(Plan(plan.plan.segments[:names.index("to_view") + 1]), looking=True)
            if not inward.completed:
                return {**record, "problem": f"physics on the way to the view pose: {inward.instability}"}
            T_wb = ep.scene.T_world_base
            approach_w = T_wb[:3, :3] @ plan.target.approach
            estimate = BranchEstimate(est.point, est.normal, est.diameter_m, radius_m=max(1.25 * settings.offset_m,
                                                                                         0.008))
            ep.stereo()  # the wrist renderer an episode already has from its survey (not the look's cost)
            approach_b = plan.target.approach
            look = close_look(ep, estimate, settings.close_look_config(),
                              precut=lambda res, c=est, a=approach_b: ep.plan_straight_in(ep.localised_cut(c, res), a))
            if looks is not None:
                looks.append((look, true_cut, ep))
            first_eye = look.views[0].T_world_cam[:3, 3]
            record.update({
                "branch_id": int(true_cut.branch_id), "true_point_m": true_cut.point.tolist(),
                "true_diameter_m": true_cut.diameter_m, "estimate_point_m": est.point.tolist(),
                "offset_m": float(np.linalg.norm(est.point - true_cut.point)),
                "distance_m": float(np.linalg.norm(first_eye - true_cut.point)),
                "look": look.to_dict(), "wall_s": look.wall_s, "sim_s": look.sim_s,
                "result": _judge(look.result, ep, int(true_cut.branch_id), true_cut, approach_w, look.precut_view),
                "stages_off": {}})
            for stage in ABLATIONS:
                if stage in settings.without:
                    continue
                res = localise_segment(list(look.views), estimate, look.result.stages - {stage})
                last = look.precut_view if stage != "close" else None
                record["stages_off"][stage] = _judge(res, ep, int(true_cut.branch_id), true_cut, approach_w, last)
            record["cpu_s"] = look.cpu_s
            record["trial_wall_s"] = time.perf_counter() - t0
            return record
        return {**record, "skipped": f"no plannable cut among {record['points_tried']} clean cut points"}
    finally:
        if not looks:
            ep.close()


def _rates(records: list[dict], key: str = "result") -> dict:
    """Return found and within-tolerance rates and error quantiles (m) over ``records``' ``key`` judgements."""
    judged = [r[key] if key == "result" else r["stages_off"][key] for r in records
              if (key == "result" or key in r.get("stages_off", {}))]
    n = len(judged)
    found = [j for j in judged if j["found"]]
    within = [j for j in found if j["within_tolerance"]]
    out = {"trials": n, "found": len(found), "found_rate": len(found) / n if n else None,
           "within_tolerance": len(within), "within_tolerance_rate": len(within) / len(found) if found else None}
    for name in ("lateral_m", "across_jaws_m", "along_approach_m", "along_m"):
        v = np.array([j[name] for j in found])
        out[name] = {"median": float(np.median(v)), "p90": float(np.quantile(v, 0.9))} if len(v) else None
    return out


def _by(records: list[dict], label) -> dict:
    groups: dict[str, list[dict]] = {}
    for r in records:
        groups.setdefault(label(r), []).append(r)
    return {k: _rates(v) for k, v in sorted(groups.items())}


def aggregate_trials(records: list[dict], settings: LocaliseSettings) -> dict:
    """Return the summary of trial records: rates, errors (m), breakdowns, each stage's gain, costs (s)."""
    looked = [r for r in records if "result" in r]
    skipped = [{"seed": r["seed"], "why": r.get("skipped") or r.get("problem")} for r in records if "result" not in r]
    summary = {"format": _FORMAT, "settings": settings.to_dict(), "trials_run": len(records),
               "trials_looked": len(looked), "skipped": skipped, **_rates(looked)}
    summary["wrong_branch"] = sum(bool(r["result"].get("wrong_branch")) for r in looked)
    summary["given_up"] = sum(bool(r["result"].get("given_up")) for r in looked)
    summary["by_diameter"] = _by(looked, lambda r: class_of(r["true_diameter_m"], DIAMETER_CLASSES))
    summary["by_distance"] = _by(looked, lambda r: class_of(r["distance_m"], DISTANCE_CLASSES))
    summary["by_season"] = _by(looked, lambda r: str(r["season"]))
    summary["by_garden"] = _by(looked, lambda r: r["env"])
    summary["stages_off"] = {s: _rates(looked, s) for s in ABLATIONS if s not in settings.without}
    for name in ("wall_s", "cpu_s", "sim_s"):
        v = np.array([r[name] for r in looked if r.get(name) is not None])
        summary[f"{name}_per_look"] = ({"median": float(np.median(v)), "p90": float(np.quantile(v, 0.9)),
                                        "max": float(v.max())} if len(v) else None)
    summary["views_per_look"] = float(np.mean([len(r["look"]["views"]) for r in looked])) if looked else None
    return summary


def _trial_task(args: tuple[int, dict, int]) -> tuple[int, dict]:
    seed, settings_d, threads = args
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    import torch

    torch.set_num_threads(threads)
    settings = LocaliseSettings(**{**settings_d, "without": tuple(settings_d["without"])})
    return seed, run_trial(seed, settings)


def localise_trials(settings: LocaliseSettings, trials: int, seed: int, runs: str | Path, workers: int = 1,
                    progress=None) -> dict:
    """Return the summary of ``trials`` trials on seeds ``seed``.. (see the module docstring); resumes in ``runs``."""
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise SimError(f"trials must be an integer >= 1, got {trials!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SimError(f"workers must be an integer >= 1, got {workers!r}")
    EpisodeConfig(seed=seed)  # one line for a bad seed
    EpisodeConfig(seed=seed + trials - 1)
    runs = Path(runs)
    params = {"format": _FORMAT, "settings": settings.to_dict()}
    if (runs / _PARAMS).exists():
        old = json.loads((runs / _PARAMS).read_text())
        if old.get("settings") != params["settings"]:
            raise SimError(f"runs={str(runs)!r} holds trials with other settings ({old.get('settings')}): "
                           "use another folder")
    runs.mkdir(parents=True, exist_ok=True)
    write_json(runs / _PARAMS, params, indent=2)
    seeds = list(range(seed, seed + trials))
    records: dict[int, dict] = {}
    for s in seeds:
        f = runs / f"trial_{s}.json"
        if f.exists():
            with contextlib.suppress(ValueError):
                records[s] = json.loads(f.read_text())
    todo = [s for s in seeds if s not in records]
    if progress is not None:
        for s in seeds:
            if s in records:  # resumed: counted, not run again
                progress(s, records[s])

    def store(s: int, rec: dict) -> None:
        records[s] = rec
        write_json(runs / f"trial_{s}.json", rec, indent=1)
        if progress is not None:
            progress(s, rec)

    if workers == 1:
        for s in todo:
            store(s, run_trial(s, settings))
    else:
        threads = max(1, (os.cpu_count() or 1) // workers)
        with ProcessPoolExecutor(workers) as pool:
            for s, rec in pool.map(_trial_task, [(s, settings.to_dict(), threads) for s in todo]):
                store(s, rec)
    summary = aggregate_trials([records[s] for s in seeds], settings)
    summary["seeds"] = [seed, seed + trials - 1]
    return summary

