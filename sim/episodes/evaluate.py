"""Many episodes on consecutive seeds, in parallel processes, resumable: ``rosebot evaluate``.

Each episode writes its own folder ``<runs>/seed_<S>/`` (``report.json``, ``plant.png``, ``episode_log.json``;
no video unless asked); an interrupted evaluation resumes by skipping every seed whose report is already
there with the same settings (and refuses a folder holding another evaluation's). The aggregate sums the
episodes' counts; rates are over all cuts (``cut_success_rate``: severed as aimed / attempted;
``within_tolerance_rate``; ``attempted_rate``: attempted / chosen); ``rule_precision`` / ``rule_recall`` are
means over episodes. A plot shows every attempted cut's lateral error against its branch's tolerance.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from rosebot.sim.episodes.episode import EpisodeConfig
from rosebot.sim.episodes.report import SUMMARY_KEYS, EpisodeReport
from rosebot.sim.errors import SimError

__all__ = ["aggregate", "evaluate", "lateral_error_plot"]

_PARAMS = "evaluation.json"


def _settings(config: EpisodeConfig) -> dict:
    d = config.to_dict()
    d.pop("seed")
    return d


def _run_one(task: tuple[dict, str, int]) -> tuple[int, dict]:
    """Run one episode in a worker: (config dict, runs folder, torch threads); return (seed, report dict)."""
    cfg_d, runs, threads = task
    import torch

    from rosebot.sim.episodes.episode import run_episode

    torch.set_num_threads(threads)
    config = EpisodeConfig(**cfg_d)
    folder = Path(runs) / f"seed_{config.seed}"
    report = run_episode(config, folder, log=lambda *a: None)
    return config.seed, report.to_dict()


def _done(folder: Path, settings: dict) -> dict | None:
    path = folder / "report.json"
    if not path.is_file():
        return None
    try:
        d = json.loads(path.read_text())
        EpisodeReport.from_dict(d)
    except (ValueError, KeyError, json.JSONDecodeError):
        return None  # half-written or foreign: run it again
    s = dict(d.get("settings", {}))
    s.pop("seed", None)
    return d if s == settings else None


def evaluate(config: EpisodeConfig, episodes: int, runs: str | Path, workers: int = 1, progress: bool = True,
             log=print) -> dict:
    """Return the aggregate and per-episode results of ``episodes`` episodes on seeds ``config.seed`` onwards.

    Episodes run in ``workers`` processes; their folders go under ``runs`` (see the module docstring).
    """
    from tqdm import tqdm

    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise SimError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise SimError(f"workers must be an integer >= 1, got {workers!r}")
    runs = Path(runs)
    runs.mkdir(parents=True, exist_ok=True)
    settings = _settings(config)
    params = runs / _PARAMS
    if params.is_file():
        old = json.loads(params.read_text())
        if old != settings:
            raise SimError(f"{str(runs)!r} holds an evaluation with other settings ({old}); use another folder")
    elif any(runs.iterdir()):
        raise SimError(f"{str(runs)!r} is not empty and holds no evaluation of its own; use another folder")
    else:
        params.write_text(json.dumps(settings, indent=1, sort_keys=True))
    seeds = list(range(int(config.seed), int(config.seed) + int(episodes)))
    results: dict[int, dict] = {}
    todo = []
    for s in seeds:
        d = _done(runs / f"seed_{s}", settings)
        if d is not None:
            results[s] = d
        else:
            todo.append(s)
    threads = 1 if workers > 1 else 2
    tasks = [(replace(config, seed=s).to_dict(), str(runs), threads) for s in todo]
    bar = tqdm(total=len(seeds), initial=len(results), desc="episodes", unit="episode", disable=not progress)
    try:
        if workers == 1 or len(tasks) <= 1:
            for t in tasks:
                s, d = _run_one(t)
                results[s] = d
                bar.update(1)
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(min(workers, len(tasks))) as pool:
                for s, d in pool.imap_unordered(_run_one, tasks):
                    results[s] = d
                    bar.update(1)
    finally:
        bar.close()
    reports = [results[s] for s in seeds]
    return {"summary": aggregate(reports), "episodes": [
        {"seed": r["seed"], "env": r["env"], "kind": r["kind"], "ok": r["ok"], "problems": r["problems"],
         "summary": r["summary"], "folder": str(runs / f"seed_{r['seed']}")} for r in reports],
        "settings": settings, "seeds": seeds}


def aggregate(reports: list[dict]) -> dict:
    """Return the summary of several report.json dicts: counts summed, rates over all cuts, rule scores averaged."""
    if not reports:
        raise SimError("aggregate needs at least one report")
    sums = {k: sum(r["summary"][k] for r in reports) for k in ("cuts_planned", "cuts_attempted",
                                                                "cuts_within_tolerance", "unplanned_cuts",
                                                                "collisions", "ik_failures", "physics_instabilities")}
    attempted = [c for r in reports for c in r["cuts"] if c["attempted"]]
    severed = sum(c["severed_branch_id"] is not None and c["severed_branch_id"] == c["branch_id"] for c in attempted)
    laterals = [c["lateral_error_m"] for c in attempted if c["lateral_error_m"] is not None]
    prec = [r["summary"]["rule_precision"] for r in reports if r["summary"]["rule_precision"] is not None]
    rec = [r["summary"]["rule_recall"] for r in reports if r["summary"]["rule_recall"] is not None]
    p, q = (float(np.mean(prec)) if prec else None), (float(np.mean(rec)) if rec else None)
    out = {
        **sums,
        "cut_success_rate": severed / len(attempted) if attempted else 0.0,
        "mean_lateral_error_m": float(np.mean(laterals)) if laterals else None,
        "rule_precision": p, "rule_recall": q,
        "wall_s": float(sum(r["summary"]["wall_s"] for r in reports)),
        "sim_s": float(sum(r["summary"]["sim_s"] for r in reports)),
        "episodes": len(reports),
        "within_tolerance_rate": sums["cuts_within_tolerance"] / len(attempted) if attempted else 0.0,
        "attempted_rate": sums["cuts_attempted"] / sums["cuts_planned"] if sums["cuts_planned"] else 0.0,
        "rule_f1": 2 * p * q / (p + q) if p is not None and q is not None and p + q > 0 else None,
        "episodes_with_problems": sum(not r["ok"] for r in reports),
    }
    missing = [k for k in SUMMARY_KEYS if k not in out]
    assert not missing, missing
    return out


def lateral_error_plot(reports: list[dict], path: Path, jaw_opening_m: float) -> Path:
    """Return ``path`` after plotting each attempted cut's lateral error against its branch's tolerance (PNG, mm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cuts = [c for r in reports for c in r["cuts"] if c["attempted"] and c["lateral_error_m"] is not None]
    d = np.array([c["cut"]["diameter_m"] for c in cuts]) * 1e3
    lat = np.array([c["lateral_error_m"] for c in cuts]) * 1e3
    ok = np.array([c["within_tolerance"] for c in cuts], dtype=bool)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=90)
    ax = axes[0]
    ds = np.linspace(0, jaw_opening_m * 1e3, 50)
    ax.plot(ds, (jaw_opening_m * 1e3 - ds) / 2, "k-", lw=1, label="tolerance (opening - d) / 2")
    if len(cuts):
        ax.scatter(d[ok], lat[ok], s=14, c="tab:blue", label=f"within ({ok.sum()})")
        ax.scatter(d[~ok], lat[~ok], s=18, c="tab:red", marker="x", label=f"out ({(~ok).sum()})")
    ax.set_xlabel("branch diameter (mm)")
    ax.set_ylabel("lateral error (mm)")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.legend(fontsize=8)
    ax.set_title(f"{len(cuts)} attempted cuts over {len(reports)} episodes", fontsize=9)
    ax = axes[1]
    if len(cuts):
        ratio = lat / np.maximum((jaw_opening_m * 1e3 - d) / 2, 1e-3)
        ax.hist(np.clip(ratio, 0, 3), bins=30, color="tab:blue")
    ax.axvline(1.0, color="k", lw=1)
    ax.set_xlabel("lateral error / tolerance (clipped at 3)")
    ax.set_ylabel("cuts")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
