"""``rosebot dataset make/check/show``: the synthetic stereo dataset (the paper's S-ROSeS stand-in).

Writes exactly the layout of :mod:`rosebot.vision.dataset_io` (``SAMPLE_FILES`` per sample, ``manifest.json``,
``stats.json``), plus ``plants/plant_NNNN.json`` (each bush's :class:`PlantSkeleton` and world pose).

How a sample is made
--------------------
* Plant ``i`` lives in environment ``envs[i % len(envs)]`` (36 plants over 4 environments = 9 each, as
  in S-ROSeS); folds are by environment (``fold = env index % 4``: 4-fold cross-validation).
* Every bush grows in the config's ``season`` (by default each draws its own); the manifest's plant entries
  record each one's, and ``stats.json``'s ``per_season`` its plants, samples and brightness by season.
* The bush stands at ``PLANT_SITE`` with a random yaw. The robot and its mower base are hidden (alpha 0
  and moved out of the visible geom groups, so they neither render, cast shadows nor block rays).
* The camera is a free-floating "dataset rig": a mocap body carrying two MuJoCo cameras with *the same*
  intrinsics (resolution, sensor size, focal length in pixels) and baseline as the wrist pair of
  ``assets/robot/ur5e_cutter.xml`` (checked: ``camera_model`` of the rig equals that of the arm). Its body
  frame is the left optical frame (x right, y down, z forward).
* Each view looks at a random point of the bush from 0.25-1.2 m, azimuth 0-360 deg, elevation -5..60 deg,
  roll +-15 deg, with line of sight to the target (no wall, fence or shrub in between) and clear of branches.
* Per render, light and colours are drawn around the environment's (:mod:`rosebot.sim.render.randomization`) and
  the camera auto-exposes to a drawn brightness, adds white balance, gamma and noise.

Ground truth
------------
``branch_ids`` is the rendered segmentation (``plant_index * 1000 + branch_id``, here the branch id);
``mask`` is ``branch_ids > 0``; ``depth`` the left z-depth (m, inf = sky); ``disparity = fx * B / depth``
(px, NaN where no surface); ``skeleton3d`` every centreline sample of the plant in the left optical frame
(x, y, z m, radius m, branch id); ``skeleton`` the 2D skeleton of the *visible* branches: the ground-truth
centrelines, projected densely (< 0.5 px steps), kept where the pixel's label is the branch's own and the
rendered depth agrees with the centreline (within its diameter plus a prickle), thinned to one pixel.

Every random choice derives from ``(seed, plant, view)``, so a sample's bytes do not depend on workers or
on interruption: ``make`` resumes by skipping finished samples (each written to a temporary folder and
renamed when whole, then recorded with the sha256 of its files in ``.progress/<id>.json``).

Which folder ``make`` writes into
---------------------------------
* a new or empty folder: a fresh dataset (``.progress/params.json`` marks it as this run's until the manifest
  is written);
* its own unfinished dataset (``.progress/params.json`` of the same params): it verifies the finished samples
  (their recorded sha256 and content) and renders the others and those that fail;
* its own dataset (``manifest.json`` of the same params): it runs ``check``'s verification and re-renders
  exactly the samples it finds wrong or missing, rewrites the plants, ``stats.json`` and ``manifest.json``
  where they differ, and so leaves the dataset byte-identical to a fresh one of the same seed;
* anything else is refused (one line): another params' dataset, an unreadable manifest, or other files.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rosebot.sim.datasets.check import PROGRESS, inspect_dataset, sample_problems, sha256_file, stray_entries
from rosebot.sim.datasets.config import FORMAT, DatasetConfig, _positive_int, plant_setup
from rosebot.sim.datasets.rig import DatasetRig, dataset_rig
from rosebot.sim.datasets.samples import render_sample, write_sample
from rosebot.sim.episodes.report import season_label, season_order
from rosebot.sim.errors import SimError
from rosebot.sim.workers import init_pool_worker
from rosebot.vision.dataset_io import SAMPLE_FILES, load_manifest, read_rgb
from rosebot.vision.errors import VisionError

__all__ = ["make_dataset"]

_PROGRESS = PROGRESS
#: Temporary files of :func:`_atomic_write` (``<name><random>.tmp``) of the files ``make`` writes.
_OWN_TEMP = re.compile(r"(manifest\.json|stats\.json|plant_[0-9]{4}\.json|[0-9]{6,}\.json|params\.json).*\.tmp")


_WORKER: dict = {}


def _worker_rig(cfg: DatasetConfig, plant: int) -> DatasetRig:
    key = (json.dumps(cfg.to_dict(), sort_keys=True), plant)
    if _WORKER.get("key") != key:
        if "rig" in _WORKER:
            _WORKER.pop("rig").close()
        _WORKER["rig"] = dataset_rig(cfg, plant)
        _WORKER["key"] = key
    return _WORKER["rig"]


def _render_task(task: tuple[dict, str, int, list[int]]) -> list[str]:
    """Render and write the samples of one task (config dict, out dir, plant, views); return their ids."""
    cfg_d, out, plant, views = task
    cfg = DatasetConfig(**{**cfg_d, "envs": tuple(cfg_d["envs"])})
    root = Path(out)
    rig = _worker_rig(cfg, plant)
    done = []
    for view in views:
        arrays, record = render_sample(rig, cfg, plant, view)
        sid = record["id"]
        final = root / "samples" / sid
        tmp = root / "samples" / f"{sid}.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        write_sample(tmp, arrays)
        record["sha256"] = {k: sha256_file(tmp / name) for k, name in SAMPLE_FILES.items()}
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        _atomic_write(root / _PROGRESS / f"{sid}.json", json.dumps(record, sort_keys=True))
        done.append(sid)
    return done


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _write_if_changed(path: Path, text: str) -> bool:
    """Return whether ``path`` had to be (atomically) written to hold exactly ``text``."""
    data = text.encode()
    if path.is_file() and path.read_bytes() == data:
        return False
    _atomic_write(path, text)
    return True


def _sha256_text(text: str) -> str:
    """Return the hex sha256 of ``text`` as :func:`_atomic_write` stores it (UTF-8)."""
    return hashlib.sha256(text.encode()).hexdigest()


def _read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None


def _claim(root: Path, params: dict) -> str:
    """Return how ``make`` may use ``root`` ("new", "partial" or "complete"); raise SimError where it may not."""
    if root.exists() and not root.is_dir():
        raise SimError(f"out {str(root)!r} is a file; expected a dataset folder")
    marker = root / _PROGRESS / "params.json"
    marked = _read_json(marker) if marker.is_file() else None
    if marker.is_file() and marked != params:
        what = f"made with {marked}" if isinstance(marked, dict) else "whose .progress/params.json is unreadable"
        raise SimError(f"{str(root)!r} holds a partial dataset {what}; got {params}: use the same arguments "
                       "to resume, or another --out")
    if (root / "manifest.json").is_file():
        try:
            old = load_manifest(root).get("params")
        except VisionError:
            old = None
        if isinstance(old, dict):
            if old != params:
                raise SimError(f"{str(root)!r} already holds a dataset made with {old}; got {params}: "
                               "use another --out")
            return "complete"
        if not marker.is_file():
            raise SimError(f"{str(root)!r} holds a manifest.json that names no dataset parameters (unreadable "
                           "or not a rosebot manifest), so it is not known to be this dataset: use another --out "
                           "(without its manifest's sha256 its files cannot be verified anyway)")
    if marker.is_file():
        return "partial"
    if root.is_dir():
        others = sorted(p.name for p in root.iterdir())
        if others:
            shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
            raise SimError(f"out {str(root)!r} is not empty and holds no rosebot dataset ({len(others)} "
                           f"entries: {shown}): use a new or empty folder")
    return "new"


def _remove_own_temporaries(root: Path, sample_ids: list[str]) -> None:
    """Remove what an interrupted run of ``make`` left half-written (its own temporary files and folders)."""
    for folder in (root, root / "plants", root / _PROGRESS):
        if folder.is_dir():
            for p in folder.iterdir():
                if p.is_file() and _OWN_TEMP.fullmatch(p.name):
                    p.unlink()
    for sid in sample_ids:
        tmp = root / "samples" / f"{sid}.tmp"
        if tmp.is_dir():
            shutil.rmtree(tmp)


def make_dataset(out: str | Path, cfg: DatasetConfig, workers: int = 1, progress: bool = True,
                 chunk: int = 8, stop_after: int | None = None, log: Callable[[str], None] | None = None) -> dict:
    """Return the manifest after rendering every missing or failing sample of ``cfg`` into ``out``.

    Resumes a partial run and repairs a finished one (see the module doc); ``log`` gets one line per problem
    found in what was already there. ``stop_after`` (for tests) stops after that many tasks as an interruption
    would, without a manifest.
    """
    from tqdm import tqdm

    from rosebot.sim.render.randomization import mean_brightness
    from rosebot.sim.world.environments import PLANT_SITE

    workers = _positive_int("workers", workers)
    chunk = _positive_int("chunk", chunk)
    if stop_after is not None:
        stop_after = _positive_int("stop_after", stop_after)
    if not isinstance(cfg, DatasetConfig):
        raise SimError(f"cfg must be a DatasetConfig, got {type(cfg).__name__}")
    say = log or (lambda line: None)
    root = Path(out)
    params = cfg.to_dict()
    state = _claim(root, params)
    ids = [cfg.sample_id(i, v) for i in range(cfg.plants) for v in range(cfg.views)]

    # What is already there and verifies: sample id -> its record (with its brightness).
    good: dict[str, dict] = {}
    if state == "complete":
        ins = inspect_dataset(root, progress)
        strays = set(stray_entries(root, set(ids), cfg.plants))
        for line in ins.problems:
            say(f"{line} (left alone: remove it by hand)" if line in strays else line)
        for sid, entry in ins.good.items():
            b = ins.brightness.get(sid)
            if b is None:
                b = round(mean_brightness(read_rgb(root / entry["files"]["left"])), 4)
            good[sid] = {**entry, "brightness": b}
    params_path = root / _PROGRESS / "params.json"
    if not params_path.is_file():
        _atomic_write(params_path, json.dumps(params, sort_keys=True))
    _remove_own_temporaries(root, ids)
    recorded = [sid for sid in ids if sid not in good and (root / _PROGRESS / f"{sid}.json").is_file()]
    for sid in tqdm(recorded, desc="verify", unit="sample", disable=not progress or not recorded):
        path = root / _PROGRESS / f"{sid}.json"
        record = _read_json(path)
        if not isinstance(record, dict) or not isinstance(record.get("brightness"), (int, float)):
            problems = [f"{_PROGRESS}/{sid}.json: unreadable"]
        else:
            problems = sample_problems(root, {k: v for k, v in record.items() if k != "brightness"}, cfg)
        if problems:
            for line in problems:
                say(line)
            path.unlink()
        else:
            good[sid] = record

    plants_dir = root / "plants"
    plants_dir.mkdir(exist_ok=True)
    plant_entries = []
    for i in range(cfg.plants):
        rel = f"plants/plant_{i:04d}.json"
        skeleton, yaw = plant_setup(cfg, i)
        d = skeleton.to_dict()
        d["placement"] = {"env": cfg.env_of(i), "position": [PLANT_SITE[0], PLANT_SITE[1], 0.0], "yaw": yaw,
                          "frame": "world: plant frame = translate(position) * rotz(yaw)"}
        text = json.dumps(d, separators=(",", ":"))
        existed = (root / rel).exists()
        if _write_if_changed(root / rel, text) and existed and state == "partial":
            say(f"{rel}: not plant {i} of these params; rewritten")
        plant_entries.append({"index": i, "env": cfg.env_of(i), "fold": cfg.fold_of(i),
                              "plant_seed": cfg.plant_seed(i), "scene_seed": cfg.scene_seed(i),
                              "skeleton": rel, "yaw": yaw,
                              "position": [PLANT_SITE[0], PLANT_SITE[1], 0.0],
                              "height_m": round(skeleton.height, 6), "branches": len(skeleton.branches),
                              "season": skeleton.params.get("season"), "sha256": _sha256_text(text)})

    tasks = []
    for i in range(cfg.plants):
        todo = [v for v in range(cfg.views) if cfg.sample_id(i, v) not in good]
        for k in range(0, len(todo), chunk):
            tasks.append((params, str(root), i, todo[k:k + chunk]))
    n_done = cfg.n_samples - sum(len(t[3]) for t in tasks)
    if stop_after is not None:
        tasks = tasks[:stop_after]
    bar = tqdm(total=cfg.n_samples, initial=n_done, desc="dataset", unit="sample", disable=not progress)
    try:
        if workers == 1 or len(tasks) <= 1:
            for t in tasks:
                bar.update(len(_render_task(t)))
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(min(workers, len(tasks)), initializer=init_pool_worker) as pool:
                for done in pool.imap_unordered(_render_task, tasks):
                    bar.update(len(done))
    finally:
        bar.close()
        if "rig" in _WORKER:
            _WORKER.pop("rig").close()
            _WORKER.pop("key", None)
    if stop_after is not None:
        return {}
    if state == "partial":
        for line in stray_entries(root, set(ids), cfg.plants):
            say(f"{line} (left alone: remove it by hand)")

    records = [dict(good[sid]) if sid in good else json.loads((root / _PROGRESS / f"{sid}.json").read_text())
               for sid in ids]
    camera = None
    if records:
        camera = json.loads((root / records[0]["files"]["camera"]).read_text())
        camera = {k: camera[k] for k in ("width", "height", "fx", "fy", "cx", "cy", "baseline")}
    brightness = {r["id"]: r.pop("brightness") for r in records}
    values = np.array(list(brightness.values()))
    per_env = {}
    for e in cfg.envs:
        b = np.array([brightness[r["id"]] for r in records if r["env"] == e])
        if len(b):
            per_env[e] = {"min": round(float(b.min()), 4), "max": round(float(b.max()), 4),
                          "mean": round(float(b.mean()), 4)}
    season_of = {p["index"]: season_label(p["season"]) for p in plant_entries}
    per_season = {}
    for name in sorted(set(season_of.values()), key=season_order):
        b = np.array([brightness[r["id"]] for r in records if season_of[r["plant"]] == name])
        per_season[name] = {"plants": sum(v == name for v in season_of.values()), "samples": len(b)}
        if len(b):
            per_season[name].update({"min": round(float(b.min()), 4), "max": round(float(b.max()), 4),
                                     "mean": round(float(b.mean()), 4)})
    stats = {
        "brightness": brightness,
        "brightness_min": round(float(values.min()), 4),
        "brightness_max": round(float(values.max()), 4),
        "brightness_mean": round(float(values.mean()), 4),
        "per_env": per_env,
        "per_season": per_season,
        "samples": len(records),
    }
    stats_text = json.dumps(stats, indent=1, sort_keys=True)
    manifest = {
        "format": FORMAT,
        "seed": int(cfg.seed),
        "envs": list(cfg.envs),
        "folds": cfg.folds,
        "params": params,
        "camera": camera,
        "camera_rig": ("free-floating dataset rig with the wrist pair's intrinsics and baseline (robot hidden"
                       + (", cutter jaws in view)" if cfg.cutter else ")")),
        "plants": plant_entries,
        "samples": records,
        "stats_sha256": _sha256_text(stats_text),
    }
    _write_if_changed(root / "stats.json", stats_text)
    _write_if_changed(root / "manifest.json", json.dumps(manifest, indent=1, sort_keys=True))
    shutil.rmtree(root / _PROGRESS, ignore_errors=True)
    return manifest
