"""Many episodes on consecutive seeds, in parallel processes or as Ray tasks, resumable: ``rosebot evaluate``.

Each episode has its own folder ``<runs>/seed_<S>/`` (``report.json``, ``plant.png``, ``episode_log.json``;
no video unless asked); an interrupted evaluation resumes by skipping every seed whose report is already
there with the same settings (and refuses a folder holding another evaluation's).

With ``ray_address`` the episodes run as Ray tasks (one CPU and one torch thread each) instead of in a
process pool; Ray is an optional extra (``pip install 'rosebot[ray]'``) imported only then. The driver alone
reads and writes ``<runs>``: the settings check and the resume decision happen before any task starts, and
each task runs its episode in a temporary folder on its own node and returns the folder's files, which the
driver writes under ``<runs>/seed_<S>/`` (``report.json`` last, so a folder interrupted while being written
is run again). A cluster's nodes therefore need no shared filesystem, only rosebot installed (and any
``rules`` file at the same path). The reports are the same as the process pool's for the same seeds (all
but ``wall_s``).

The aggregate sums the episodes' counts; rates are over all cuts (``cut_success_rate``: severed as aimed /
attempted; ``within_tolerance_rate``; ``attempted_rate``: attempted / chosen); ``rule_precision`` /
``rule_recall`` are means over episodes. A plot shows every attempted cut's lateral error against its
branch's tolerance.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from rosebot.sim.episodes.episode import EpisodeConfig
from rosebot.sim.episodes.report import SUMMARY_KEYS, EpisodeReport
from rosebot.sim.errors import SimError

__all__ = ["aggregate", "evaluate", "lateral_error_plot", "require_ray"]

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


def _run_one_in_temp(cfg_d: dict, threads: int) -> tuple[int, dict, dict[str, bytes]]:
    """Run one episode in a temporary folder (a Ray task); return (seed, report dict, {relative path: bytes})."""
    with tempfile.TemporaryDirectory(prefix="rosebot_episode_") as tmp:
        seed, report = _run_one((cfg_d, tmp, threads))
        folder = Path(tmp) / f"seed_{seed}"
        files = {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
    return seed, report, files


def _store(folder: Path, files: dict[str, bytes]) -> None:
    """Write an episode's files under ``folder``, ``report.json`` last and atomically (what marks it done)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in sorted(files, key=lambda n: n == "report.json"):
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_name(path.name + ".part")
        part.write_bytes(files[name])
        os.replace(part, path)


def require_ray():
    """Return the ``ray`` module; raise SimError saying how to install it when it is missing."""
    try:
        import ray
    except ImportError:
        raise SimError("Ray is not installed; install the extra: pip install 'rosebot[ray]'") from None
    return ray


def _run_on_ray(ray_address: str, tasks: list[tuple[dict, str, int]], workers: int | None, on_result) -> None:
    """Run ``tasks`` as Ray tasks at ``ray_address``, at most ``workers`` at once; call ``on_result`` per episode.

    An initialised Ray connection of this process is used as it is; otherwise Ray is initialised at
    ``ray_address`` (``"local"`` starts a new local instance with ``workers`` CPUs, all when None) and shut
    down at the end. Tasks not finished when one fails or the driver is interrupted are cancelled.
    """
    ray = require_ray()
    owned = not ray.is_initialized()
    if owned:
        import logging

        local = ray_address == "local"
        try:
            ray.init(address=ray_address, num_cpus=workers if local else None,
                     include_dashboard=False if local else None, logging_level=logging.WARNING)
        except (ConnectionError, ValueError) as e:
            raise SimError(f"cannot start or reach Ray at {ray_address!r}: {str(e).splitlines()[0]}") from None
    pending: list = []
    try:
        run = ray.remote(num_cpus=1)(_run_one_in_temp)
        queue = list(tasks)
        limit = workers or len(queue)
        while queue or pending:
            while queue and len(pending) < limit:
                cfg_d, _, _ = queue.pop(0)
                pending.append(run.remote(cfg_d, 1))
            done, pending = ray.wait(pending, num_returns=1)
            on_result(*ray.get(done[0]))
    finally:
        for ref in pending:
            ray.cancel(ref)
        if owned:
            ray.shutdown()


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


def evaluate(config: EpisodeConfig, episodes: int, runs: str | Path, workers: int | None = None,
             progress: bool = True, log=print, ray_address: str | None = None) -> dict:
    """Return the aggregate and per-episode results of ``episodes`` episodes on seeds ``config.seed`` onwards.

    Episodes run in ``workers`` processes (None: 1), or with ``ray_address`` (a Ray address, ``"auto"`` or
    ``"local"``) as Ray tasks, at most ``workers`` at once (None: as many as the Ray instance's CPUs allow);
    their folders go under ``runs`` (see the module docstring).
    """
    from tqdm import tqdm

    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise SimError(f"episodes must be an integer >= 1, got {episodes!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer))
                                or workers < 1):
        raise SimError(f"workers must be an integer >= 1, got {workers!r}")
    if ray_address is not None:
        if not isinstance(ray_address, str) or not ray_address.strip():
            raise SimError(f"ray_address must be a Ray address, 'auto' or 'local', got {ray_address!r}")
        require_ray()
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
    threads = 1 if ray_address is not None or (workers or 1) > 1 else 2
    tasks = [(replace(config, seed=s).to_dict(), str(runs), threads) for s in todo]
    bar = tqdm(total=len(seeds), initial=len(results), desc="episodes", unit="episode", disable=not progress)

    def stored(s: int, d: dict, files: dict[str, bytes]) -> None:
        _store(runs / f"seed_{s}", files)
        results[s] = d
        bar.update(1)

    try:
        if ray_address is not None:
            if tasks:
                _run_on_ray(ray_address, tasks, workers, stored)
        elif (workers or 1) == 1 or len(tasks) <= 1:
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
