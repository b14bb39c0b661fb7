"""``rosebot dataset make/check/show``: the synthetic stereo dataset (the paper's S-ROSeS stand-in).

Writes exactly the layout of :mod:`rosebot.vision.dataset_io` (``SAMPLE_FILES`` per sample, ``manifest.json``,
``stats.json``), plus ``plants/plant_NNNN.json`` (each bush's :class:`PlantSkeleton` and world pose).

How a sample is made
--------------------
* Plant ``i`` lives in environment ``envs[i % len(envs)]`` (36 plants over 4 environments = 9 each, as
  in S-ROSeS); folds are by environment (``fold = env index % 4``: 4-fold cross-validation).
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
renamed when whole).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

import rosebot.sim  # noqa: F401  (MUJOCO_GL before anything renders)
from rosebot.sim.datasets.config import FORMAT, DatasetConfig, _positive_int, plant_setup
from rosebot.sim.datasets.rig import DatasetRig, dataset_rig
from rosebot.sim.datasets.samples import render_sample, write_sample
from rosebot.vision.dataset_io import SAMPLE_FILES, load_manifest
from rosebot.sim.errors import SimError

__all__ = ["make_dataset"]

_PROGRESS = ".progress"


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


def _sample_complete(root: Path, sid: str) -> bool:
    folder = root / "samples" / sid
    return (root / _PROGRESS / f"{sid}.json").is_file() and all((folder / n).is_file() for n in SAMPLE_FILES.values())


def make_dataset(out: str | Path, cfg: DatasetConfig, workers: int = 1, progress: bool = True,
                 chunk: int = 8, stop_after: int | None = None) -> dict:
    """Return the manifest after rendering every missing sample of ``cfg`` into ``out`` (resumes a partial run).

    ``stop_after`` (for tests) stops after that many tasks as an interruption would, without a manifest.
    """
    from tqdm import tqdm

    workers = _positive_int("workers", workers)
    chunk = _positive_int("chunk", chunk)
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    params = cfg.to_dict()
    manifest_path = root / "manifest.json"
    if manifest_path.is_file():
        manifest = load_manifest(root)
        if manifest.get("params") != params:
            raise SimError(f"{str(root)!r} already holds a dataset made with {manifest.get('params')}; "
                               f"got {params}: use another --out")
        return manifest
    params_path = root / _PROGRESS / "params.json"
    if params_path.is_file():
        old = json.loads(params_path.read_text())
        if old != params:
            raise SimError(f"{str(root)!r} holds a partial dataset made with {old}; got {params}: "
                               "use the same arguments to resume, or another --out")
    else:
        _atomic_write(params_path, json.dumps(params, sort_keys=True))

    plants_dir = root / "plants"
    plants_dir.mkdir(exist_ok=True)
    plant_entries = []
    from rosebot.sim.world.environments import PLANT_SITE

    for i in range(cfg.plants):
        path = plants_dir / f"plant_{i:04d}.json"
        skeleton, yaw = plant_setup(cfg, i)
        if not path.is_file():
            d = skeleton.to_dict()
            d["placement"] = {"env": cfg.env_of(i), "position": [PLANT_SITE[0], PLANT_SITE[1], 0.0], "yaw": yaw,
                              "frame": "world: plant frame = translate(position) * rotz(yaw)"}
            _atomic_write(path, json.dumps(d, separators=(",", ":")))
        plant_entries.append({"index": i, "env": cfg.env_of(i), "fold": cfg.fold_of(i),
                              "plant_seed": cfg.plant_seed(i), "scene_seed": cfg.scene_seed(i),
                              "skeleton": f"plants/plant_{i:04d}.json", "yaw": yaw,
                              "position": [PLANT_SITE[0], PLANT_SITE[1], 0.0],
                              "height_m": round(skeleton.height, 6), "branches": len(skeleton.branches)})

    tasks = []
    for i in range(cfg.plants):
        todo = [v for v in range(cfg.views) if not _sample_complete(root, cfg.sample_id(i, v))]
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

            with mp.get_context("spawn").Pool(min(workers, len(tasks))) as pool:
                for ids in pool.imap_unordered(_render_task, tasks):
                    bar.update(len(ids))
    finally:
        bar.close()
        if "rig" in _WORKER:
            _WORKER.pop("rig").close()
            _WORKER.pop("key", None)
    if stop_after is not None:
        return {}

    records = []
    for i in range(cfg.plants):
        for v in range(cfg.views):
            sid = cfg.sample_id(i, v)
            records.append(json.loads((root / _PROGRESS / f"{sid}.json").read_text()))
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
    }
    stats = {
        "brightness": brightness,
        "brightness_min": round(float(values.min()), 4),
        "brightness_max": round(float(values.max()), 4),
        "brightness_mean": round(float(values.mean()), 4),
        "per_env": per_env,
        "samples": len(records),
    }
    _atomic_write(root / "stats.json", json.dumps(stats, indent=1, sort_keys=True))
    _atomic_write(manifest_path, json.dumps(manifest, indent=1, sort_keys=True))
    shutil.rmtree(root / _PROGRESS, ignore_errors=True)
    return manifest

