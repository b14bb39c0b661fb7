"""Many episodes on consecutive seeds, in parallel processes or as Ray tasks, resumable: ``rosebot evaluate``.

Each episode has its own folder ``<runs>/seed_<S>/`` (``report.json``, ``plant.png``, ``episode_log.json``;
no video unless asked); an interrupted evaluation resumes by skipping every seed whose report is already
there with the same settings (and refuses a folder holding another evaluation's). An interrupted episode
leaves no report (see :mod:`rosebot.sim.episodes.episode`), so its seed runs again.

**What "the same settings" means** (``<runs>/evaluation.json``, written atomically): every field of the
:class:`EpisodeConfig` but the seed, the rule set's content (``rules_sha256``: the SHA-256 of the rule file's
bytes, the shipped default's when no file is given) and, with vision, the segmenter's weights
(``vision_model_sha256``). The rule file's path is recorded but is not part of the key: the same rules
under another path resume, an edited file at the same path does not (the folder is refused, one line
naming what changed). Each episode checks, where it runs, that the rule file still has the evaluation's
content. Not in the key: rosebot's own code, and the CPU (the vision's bf16 autocast depends on it).

With ``ray_address`` the episodes run as Ray tasks (one CPU and one torch thread each) instead of in a
process pool; Ray is an optional extra (``pip install 'rosebot[ray]'``) imported only then. The driver alone
reads and writes ``<runs>``: the settings check and the resume decision happen before any task starts, and
each task runs its episode in a temporary folder on its own node and returns the folder's files, which the
driver writes under ``<runs>/seed_<S>/`` (``report.json`` last, so a folder interrupted while being written
is run again). A cluster's nodes therefore need no shared filesystem, only rosebot installed (and any
``rules`` file at the same path, which each task checks). Before ``ray.init`` the address is probed with a
TCP connection (``RAY_PROBE_TIMEOUT_S``), so an unreachable one fails in one line, not after Ray's minutes of
retries. The reports are the same as the process pool's for the same seeds (all
but ``wall_s``).

The aggregate sums the episodes' counts; rates are over all cuts (``cut_success_rate``: severed as aimed /
attempted; ``within_tolerance_rate``; ``attempted_rate``: attempted / chosen); ``rule_precision`` /
``rule_recall`` are means over episodes. ``cut_breakdown`` (:mod:`.cut_breakdown`) splits the attempted
cuts' errors by diameter, close-look distance and season, and counts why the others were given up.
``by_season`` holds the same aggregate over the episodes of each season (the bush's, as its report records
it: the ``season`` asked for, or the one drawn per bush), all but ``wall_s`` (the machine's, not the
season's: the breakdown is as reproducible as the simulated figures); ``by_garden`` (beside the summary) the
same per garden.
``plant_model`` in each sums the episodes' reports' plant-model quality
(:func:`rosebot.sim.episodes.model_quality.aggregate_quality`: 3D branch precision / recall / F1, accuracy and
completeness, parent correctness, diameter error, phantom wood by what the scene has there; None with the
oracle). A plot shows every attempted cut's lateral error against its branch's tolerance.
"""

from __future__ import annotations

import hashlib
import json
import socket
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from rosebot.sim.episodes.episode import EpisodeConfig
from rosebot.sim.episodes.report import SUMMARY_KEYS, EpisodeReport, season_label, season_order
from rosebot.sim.errors import SimError
from rosebot.sim.files import write_bytes, write_json
from rosebot.sim.workers import init_pool_worker

__all__ = ["RAY_PROBE_TIMEOUT_S", "aggregate", "by_garden", "by_season", "check_ray_address", "evaluate",
           "require_ray"]

_PARAMS = "evaluation.json"
#: Seconds to wait for a TCP connection to a Ray address before ``ray.init`` (see the module docstring).
RAY_PROBE_TIMEOUT_S = 5.0
#: Settings that are recorded but are not part of the resume key (see the module docstring).
_NOT_KEYS = ("rules",)
#: Settings that are digests of files (in evaluation.json, not in an episode's report).
_DIGESTS = ("rules_sha256", "vision_model_sha256")
#: Settings added after the first evaluations were written, with the value an older one stands for.
_LATER_KEYS = {"season": None, "plant_model": "per-view", "wood": "rigid"}


def _sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _rules_digest(rules: str | None) -> str:
    """Return the SHA-256 (hex) of the rule file's bytes, the shipped default's when ``rules`` is None."""
    from rosebot.assets import asset_path

    path = asset_path("rules", "default.toml") if rules is None else Path(rules)
    try:
        return _sha256(path)
    except OSError as e:
        raise SimError(f"rules={str(path)!r}: cannot read it ({e.strerror or e})") from None


def _settings(config: EpisodeConfig) -> dict:
    """Return the evaluation's settings: the config but its seed, and the digests of what else decides results."""
    d = config.to_dict()
    d.pop("seed")
    d["rules_sha256"] = _rules_digest(config.rules)
    if not config.oracle_vision:
        from rosebot.vision.segmentation import DEFAULT_MODEL_PATH

        d["vision_model_sha256"] = _sha256(DEFAULT_MODEL_PATH) if DEFAULT_MODEL_PATH.is_file() else None
    return d


def _key(settings: dict) -> dict:
    """Return the part of ``settings`` (or of a report's settings) that decides whether results can be reused."""
    return {**_LATER_KEYS, **{k: v for k, v in settings.items() if k not in _NOT_KEYS and k != "seed"}}


def _differences(old: dict, new: dict) -> str:
    """Return the keys where two settings dicts differ, as ``key: old -> new`` (long values shortened)."""
    def short(v) -> str:
        t = repr(v)
        return t if len(t) <= 24 else t[:20] + "..."

    keys = sorted(set(old) | set(new))
    return "; ".join(f"{k}: {short(old.get(k, '(none)'))} -> {short(new.get(k, '(none)'))}" for k in keys
                     if old.get(k, "(none)") != new.get(k, "(none)"))


def _run_one(task: tuple[dict, str, int, str, bool]) -> tuple[int, dict]:
    """Run one episode in a worker: (config dict, runs folder, torch threads, rules SHA-256, record a replay);
    return (seed, report). With a replay the episode's folder gets ``replay.rrd`` (:mod:`.replay`).

    Raises SimError, before the episode starts, when the rule file here no longer has the evaluation's content.
    """
    cfg_d, runs, threads, rules_sha256, replay = task
    import torch

    from rosebot.sim.episodes.episode import run_episode

    if _rules_digest(cfg_d["rules"]) != rules_sha256:
        raise SimError(f"rules={cfg_d['rules']!r} changed while the evaluation ran (or differs on this node): its "
                       "content is not the one the evaluation started with; run it again in another folder")
    torch.set_num_threads(threads)
    config = EpisodeConfig(**cfg_d)
    folder = Path(runs) / f"seed_{config.seed}"
    observers = []
    if replay:
        from rosebot.sim.episodes.replay import REPLAY_FILE, ReplayRecorder

        folder.mkdir(parents=True, exist_ok=True)
        observers.append(ReplayRecorder(folder / REPLAY_FILE, f"seed_{config.seed}",
                                        f"rosebot evaluate: episode seed {config.seed}"))
    try:
        report = run_episode(config, folder, log=lambda *a: None, observers=observers)
    finally:
        for o in observers:
            o.discard()  # only a recording the episode did not close
    return config.seed, report.to_dict()


def _run_one_in_temp(cfg_d: dict, threads: int, rules_sha256: str,
                     replay: bool = False) -> tuple[int, dict, dict[str, bytes]]:
    """Run one episode in a temporary folder (a Ray task); return (seed, report dict, {relative path: bytes})."""
    with tempfile.TemporaryDirectory(prefix="rosebot_episode_") as tmp:
        seed, report = _run_one((cfg_d, tmp, threads, rules_sha256, replay))
        folder = Path(tmp) / f"seed_{seed}"
        files = {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
    return seed, report, files


def _store(folder: Path, files: dict[str, bytes]) -> None:
    """Write an episode's files under ``folder``, ``report.json`` last and atomically (what marks it done)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in sorted(files, key=lambda n: n == "report.json"):
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, files[name])


def require_ray():
    """Return the ``ray`` module; raise SimError saying how to install it when it is missing."""
    try:
        import ray
    except ImportError:
        raise SimError("Ray is not installed; install the extra: pip install 'rosebot[ray]'") from None
    return ray


def check_ray_address(ray_address: str) -> None:
    """Return None when a TCP connection to Ray at ``ray_address`` opens within ``RAY_PROBE_TIMEOUT_S``; raise SimError.

    ``"local"`` (a new instance) always passes; ``"auto"`` is probed at the address Ray finds (``RAY_ADDRESS`` or
    this machine's latest cluster), and left to Ray when it finds none. ``HOST:PORT`` and ``ray://HOST:PORT``
    are probed as given. Raises SimError (one line) when Ray is missing, the address is malformed or nothing
    answers there.
    """
    require_ray()
    if ray_address == "local":
        return
    target = ray_address
    if target == "auto":
        try:
            from ray._private.services import canonicalize_bootstrap_address

            target = canonicalize_bootstrap_address("auto")
        except Exception:  # noqa: BLE001 - Ray's own lookup failed: ray.init reports it in its words
            return
        if target is None:
            return
    host, sep, port = target.split("://", 1)[-1].rstrip("/").rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SimError(f"ray address {ray_address!r} is not HOST:PORT, ray://HOST:PORT, 'auto' or 'local'")
    try:
        with socket.create_connection((host, int(port)), timeout=RAY_PROBE_TIMEOUT_S):
            pass
    except OSError as e:
        why = "timed out" if isinstance(e, TimeoutError) else (e.strerror or str(e))
        raise SimError(f"cannot reach Ray at {ray_address!r}: no connection to {host}:{port} within "
                       f"{RAY_PROBE_TIMEOUT_S:g} s ({why})") from None


def _run_on_ray(ray_address: str, tasks: list[tuple[dict, str, int, str, bool]], workers: int | None,
                on_result) -> None:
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
                cfg_d, _, _, rules_sha256, replay = queue.pop(0)
                pending.append(run.remote(cfg_d, 1, rules_sha256, replay))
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
    except (ValueError, KeyError, TypeError, AttributeError):  # JSONDecodeError is a ValueError
        return None  # half-written or foreign: run it again
    # A report holds its config; the digests are the folder's (evaluation.json), checked where each episode ran.
    ours = {k: v for k, v in _key(settings).items() if k not in _DIGESTS}
    return d if _key(d.get("settings", {})) == ours else None


def evaluate(config: EpisodeConfig, episodes: int, runs: str | Path, workers: int | None = None,
             progress: bool = True, log=print, ray_address: str | None = None,
             rerun: str | Path | None = None) -> dict:
    """Return the aggregate and per-episode results of ``episodes`` episodes on seeds ``config.seed`` onwards.

    Episodes run in ``workers`` processes (None: 1), or with ``ray_address`` (a Ray address, ``"auto"`` or
    ``"local"``) as Ray tasks, at most ``workers`` at once (None: as many as the Ray instance's CPUs allow);
    their folders go under ``runs`` (see the module docstring). With ``rerun`` (a ``.rrd`` path) each episode run
    records its 3D replay in its folder (``replay.rrd``) and the replays of all seeds are merged into ``rerun``,
    one recording per episode (``result["rerun"]`` lists the seeds in it and those without a replay: resumed
    episodes that were run without one).
    """
    from tqdm import tqdm

    if rerun is not None:
        from rosebot.sim.episodes.replay import require_rerun

        require_rerun()

    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise SimError(f"episodes must be an integer >= 1, got {episodes!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer))
                                or workers < 1):
        raise SimError(f"workers must be an integer >= 1, got {workers!r}")
    if int(config.seed) + int(episodes) - 1 >= 2**63:
        raise SimError(f"episodes={int(episodes)} from seed {int(config.seed)} runs past the last seed 2**63 - 1; "
                       f"at most {2**63 - int(config.seed)} episodes from this seed")
    if ray_address is not None:
        if not isinstance(ray_address, str) or not ray_address.strip():
            raise SimError(f"ray_address must be a Ray address, 'auto' or 'local', got {ray_address!r}")
        if not require_ray().is_initialized():
            check_ray_address(ray_address)
    settings = _settings(config)
    runs = Path(runs)
    runs.mkdir(parents=True, exist_ok=True)
    params = runs / _PARAMS
    if params.is_file():
        try:
            old = json.loads(params.read_text())
        except (ValueError, UnicodeDecodeError):
            raise SimError(f"{str(params)!r} is not valid JSON (cut off?): the folder's settings are unknown; "
                           "remove the folder or use another") from None
        if not isinstance(old, dict) or _key(old) != _key(settings):
            diff = _differences(old, settings) if isinstance(old, dict) else "not a settings object"
            raise SimError(f"{str(runs)!r} holds an evaluation with other settings ({diff}); use another folder")
    elif any(runs.iterdir()):
        raise SimError(f"{str(runs)!r} is not empty and holds no evaluation of its own; use another folder")
    else:
        write_json(params, settings, indent=1, sort_keys=True)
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
    tasks = [(replace(config, seed=s).to_dict(), str(runs), threads, settings["rules_sha256"], rerun is not None)
             for s in todo]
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

            with mp.get_context("spawn").Pool(min(workers, len(tasks)), initializer=init_pool_worker) as pool:
                for s, d in pool.imap_unordered(_run_one, tasks):
                    results[s] = d
                    bar.update(1)
    finally:
        bar.close()
    reports = [results[s] for s in seeds]
    from rosebot.sim.episodes.cut_breakdown import cut_breakdown

    result = {"summary": {**aggregate(reports), "by_season": by_season(reports)}, "by_garden": by_garden(reports),
              "cut_breakdown": cut_breakdown(reports), "episodes": [
        {"seed": r["seed"], "env": r["env"], "season": r.get("season"), "kind": r["kind"], "ok": r["ok"],
         "problems": r["problems"], "summary": r["summary"], "folder": str(runs / f"seed_{r['seed']}")}
        for r in reports],
        "settings": settings, "seeds": seeds}
    if rerun is not None:
        from rosebot.sim.episodes.replay import REPLAY_FILE, merge_recordings

        recorded = [s for s in seeds if (runs / f"seed_{s}" / REPLAY_FILE).is_file()]
        if recorded:
            merge_recordings([runs / f"seed_{s}" / REPLAY_FILE for s in recorded], rerun)
        result["rerun"] = {"file": str(rerun) if recorded else None, "seeds": recorded,
                           "seeds_without_replay": [s for s in seeds if s not in recorded]}
    return result


def _contact_totals(contacts: list[dict | None]) -> dict | None:
    """Return the episodes' ``plant_contact`` blocks summed (N, m; None when no episode had compliant wood)."""
    got = [c for c in contacts if c]
    if not got:
        return None
    return {"episodes": len(got), "cuts_metered": sum(c["cuts_metered"] for c in got),
            "cuts_touching": sum(c["cuts_touching"] for c in got),
            "cuts_planned_to_push": sum(c["cuts_planned_to_push"] for c in got),
            "max_contact_force_n": max(c["max_contact_force_n"] for c in got),
            "max_deflection_m": max(c["max_deflection_m"] for c in got),
            "max_target_deflection_m": max(c["max_target_deflection_m"] for c in got)}


def aggregate(reports: list[dict]) -> dict:
    """Return the summary of several report.json dicts: counts summed, rates over all cuts, rule scores averaged,
    the plant models' quality summed (``plant_model``; None when no report has one)."""
    from rosebot.sim.episodes.model_quality import aggregate_quality

    if not reports:
        raise SimError("aggregate needs at least one report")
    sums = {k: sum(r["summary"][k] for r in reports) for k in ("cuts_planned", "cuts_attempted",
                                                                "cuts_within_tolerance", "unplanned_cuts",
                                                                "collisions", "ik_failures", "physics_instabilities")}
    for k in ("contacts", "branches_cut_again"):  # reports written before these keys count as none
        sums[k] = sum(r["summary"].get(k, 0) for r in reports)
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
        "episodes_with_problems": sum(bool(r["problems"]) for r in reports),
        "episodes_short": sum(bool(r.get("shortfalls")) for r in reports),
        "plant_model": aggregate_quality([r.get("plant_model") for r in reports]),
        "plant_contact": _contact_totals([r.get("plant_contact") for r in reports]),
    }
    missing = [k for k in SUMMARY_KEYS if k not in out]
    assert not missing, missing
    return out


def by_season(reports: list[dict]) -> dict[str, dict]:
    """Return {season: :func:`aggregate` of that season's report.json dicts but ``wall_s``}, in the generator's order.

    A report's season is its bush's (``report["season"]``; ``unknown`` for reports written before it was
    recorded); a foliage fraction is grouped under its ``%g`` text.
    """
    groups: dict[str, list[dict]] = {}
    for r in reports:
        groups.setdefault(season_label(r.get("season")), []).append(r)
    return {label: {k: v for k, v in aggregate(groups[label]).items() if k != "wall_s"}
            for label in sorted(groups, key=season_order)}


def by_garden(reports: list[dict]) -> dict[str, dict]:
    """Return {garden: :func:`aggregate` of that garden's report.json dicts but ``wall_s``}, by name."""
    groups: dict[str, list[dict]] = {}
    for r in reports:
        groups.setdefault(str(r["env"]), []).append(r)
    return {name: {k: v for k, v in aggregate(groups[name]).items() if k != "wall_s"} for name in sorted(groups)}
