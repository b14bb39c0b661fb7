"""``dataset check``: every missing, corrupt or inconsistent file and manifest entry of a dataset, named.

``make`` records in ``manifest.json`` the sha256 of every file it writes: ``samples[i]["sha256"][key]`` of each
sample file, ``plants[i]["sha256"]`` of each ``plants/plant_NNNN.json`` and ``stats_sha256`` of ``stats.json``.
The check verifies, naming each problem in one line:

* the manifest: a JSON object with every key ``make`` writes, of the right type, its ``params`` a valid
  :class:`DatasetConfig` that agrees with its ``seed``, ``envs`` and ``folds``;
* the samples: exactly ``plants x views`` of those params, in id order, none missing or repeated, each entry
  with every key (and type) ``make`` writes, agreeing with the params (plant, view, env, fold, plant seed),
  naming the canonical ``samples/<id>/<file>`` paths; every file there, with its recorded sha256, and the
  loaded sample consistent (shapes, dtypes, mask = branch ids > 0, disparity = fx * B / depth, ...);
* the plants: one entry per plant, its JSON there, with its recorded sha256, loading as a PlantSkeleton;
* ``stats.json``: there, with its recorded sha256, a brightness for every sample;
* nothing else in ``samples/`` or ``plants/``, and no ``.progress/`` of an unfinished ``make``.

Samples are verified one at a time (a progress bar over them), so a big dataset is never held in memory.
:func:`inspect_dataset` also returns the sample entries that verified, for ``make``'s repair.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from rosebot.sim.datasets.config import FORMAT, DatasetConfig
from rosebot.sim.errors import SimError
from rosebot.vision.dataset_io import SAMPLE_FILES, load_manifest, load_sample
from rosebot.vision.errors import VisionError

__all__ = ["Inspection", "check_dataset", "dilate", "inspect_dataset", "sample_problems", "sha256_file",
           "stray_entries"]

#: The folder of an unfinished ``make`` (its parameters and one record per finished sample).
PROGRESS = ".progress"
_HEX = re.compile(r"[0-9a-f]{64}")
_SAMPLE_ID = re.compile(r"[0-9]{6,}")
_NUMBER = (int, float)
#: Every key ``make`` writes in the manifest, in a sample entry and in a plant entry, with its JSON type.
MANIFEST_KEYS: dict[str, object] = {
    "format": str, "seed": int, "envs": list, "folds": dict, "params": dict, "camera": (dict, type(None)),
    "camera_rig": str, "plants": list, "samples": list, "stats_sha256": str,
}
SAMPLE_KEYS: dict[str, object] = {
    "id": str, "env": str, "fold": int, "plant": int, "plant_seed": int, "view": int, "distance_m": _NUMBER,
    "azimuth_deg": _NUMBER, "elevation_deg": _NUMBER, "roll_deg": _NUMBER, "branch_pixels": int, "files": dict,
    "light": dict, "camera_effects": dict, "sha256": dict,
}
PLANT_KEYS: dict[str, object] = {
    "index": int, "env": str, "fold": int, "plant_seed": int, "scene_seed": int, "skeleton": str, "yaw": _NUMBER,
    "position": list, "height_m": _NUMBER, "branches": int, "sha256": str,
}
_CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "baseline")


@dataclass
class Inspection:
    """What :func:`inspect_dataset` found: the problems, the params, and the sample entries that verified."""

    problems: list[str] = field(default_factory=list)
    cfg: DatasetConfig | None = None
    #: sample id -> its manifest entry, for the samples whose entry and files all verified
    good: dict[str, dict] = field(default_factory=dict)
    #: sample id -> brightness from a ``stats.json`` that verified (empty when it did not)
    brightness: dict[str, float] = field(default_factory=dict)


def sha256_file(path: str | Path) -> str:
    """Return the hex sha256 of the file at ``path`` (read in chunks)."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _digest(path: Path) -> str:
    """Return the sha256 of ``path``, or ``"unreadable: <why>"`` when it cannot be read."""
    try:
        return sha256_file(path)
    except OSError as e:
        return f"unreadable: {e.strerror or e}"


def _hash_problem(rel: str, path: Path, recorded: str) -> list[str]:
    """Return the line naming ``rel`` when its sha256 is not ``recorded`` (empty when it is)."""
    got = _digest(path)
    if got == recorded:
        return []
    if got.startswith("unreadable"):
        return [f"{rel}: {got}"]
    return [f"{rel}: corrupt (its sha256 is not the one the manifest records)"]


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _type_name(typ: object) -> str:
    names = {str: "a string", int: "an integer", list: "a list", dict: "an object", type(None): "null"}
    if typ is _NUMBER:
        return "a number"
    if isinstance(typ, tuple):
        return " or ".join(names[t] for t in typ)
    return names[typ]


def _is(value: object, typ: object) -> bool:
    if isinstance(value, bool):
        return False
    return isinstance(value, typ)  # type: ignore[arg-type]


def _key_problems(where: str, d: dict, keys: dict[str, object]) -> list[str]:
    """Return a line for every key of ``keys`` that ``d`` lacks or holds with the wrong JSON type."""
    out = []
    for key, typ in keys.items():
        if key not in d:
            out.append(f"{where}: no {key!r}")
        elif not _is(d[key], typ):
            out.append(f"{where}: {key!r} must be {_type_name(typ)}, got {json.dumps(d[key])[:40]}")
    return out


def _ranges(ids: list[str]) -> list[str]:
    """Return ``ids`` (sample ids, in order) as runs ``a-b`` of consecutive ids."""
    runs: list[list[str]] = []
    for sid in ids:
        if runs and int(sid) == int(runs[-1][-1]) + 1:
            runs[-1].append(sid)
        else:
            runs.append([sid])
    return [r[0] if len(r) == 1 else f"{r[0]}-{r[-1]}" for r in runs]


def _config(params: dict) -> DatasetConfig:
    try:
        return DatasetConfig(**{**params, "envs": tuple(params.get("envs") or ())})
    except (TypeError, ValueError) as e:  # SimError is a ValueError
        raise SimError(_one_line(e)) from None


def sample_problems(root: str | Path, entry: dict, cfg: DatasetConfig | None, hashes: bool = True) -> list[str]:
    """Return the problems of one sample entry and its files (empty when whole); ``hashes=False``: none recorded."""
    root = Path(root)
    sid = entry.get("id")
    where = f"sample {sid}"
    keys = SAMPLE_KEYS if hashes else {k: t for k, t in SAMPLE_KEYS.items() if k != "sha256"}
    problems = _key_problems(where, entry, keys)
    if not (isinstance(sid, str) and _SAMPLE_ID.fullmatch(sid)):
        return problems or [f"{where}: not a sample id"]
    if cfg is not None and _is(entry.get("plant"), int) and _is(entry.get("view"), int):
        plant, view = entry["plant"], entry["view"]
        if not (0 <= plant < cfg.plants and 0 <= view < cfg.views) or cfg.sample_id(plant, view) != sid:
            problems.append(f"{where}: plant {plant} view {view} is not that sample of {cfg.plants} plants x "
                            f"{cfg.views} views")
        else:
            for key, want in (("env", cfg.env_of(plant)), ("fold", cfg.fold_of(plant)),
                              ("plant_seed", cfg.plant_seed(plant))):
                if key in entry and entry[key] != want:
                    problems.append(f"{where}: {key} is {entry[key]!r}, expected {want!r} for plant {plant}")
    files = entry.get("files")
    if not isinstance(files, dict):
        return problems
    for key, name in SAMPLE_FILES.items():
        want = f"samples/{sid}/{name}"
        if files.get(key) != want:
            problems.append(f"{where}: files[{key!r}] is {files.get(key)!r}, expected {want!r}")
    for key in sorted(set(files) - set(SAMPLE_FILES)):
        problems.append(f"{where}: files names {key!r}, which is not a sample file")
    if problems:
        return problems  # the paths themselves are wrong: nothing is read
    recorded = entry.get("sha256") if hashes else {}
    if hashes:
        for key in SAMPLE_FILES:
            if not (isinstance(recorded.get(key), str) and _HEX.fullmatch(recorded[key])):
                problems.append(f"{where}: sha256[{key!r}] is not a sha256 hex digest")
        for key in sorted(set(recorded) - set(SAMPLE_FILES)):
            problems.append(f"{where}: sha256 names {key!r}, which is not a sample file")
    for key in SAMPLE_FILES:
        path = root / files[key]
        if not path.is_file():
            problems.append(f"{files[key]}: missing")
        elif hashes and isinstance(recorded.get(key), str):
            problems.extend(_hash_problem(files[key], path, recorded[key]))
    return problems or _content_problems(root, entry)


def _content_problems(root: Path, entry: dict) -> list[str]:
    """Return the problems of one sample's loaded content (shapes, types, labels, disparity)."""
    files = entry["files"]
    try:
        s = load_sample(root, entry)
    except Exception as e:  # noqa: BLE001 - report any unreadable file by name
        return [f"sample {entry['id']}: corrupt ({_one_line(e)})"]
    h, w = s.camera.shape
    checks = [
        ("left", s.left.shape == (h, w, 3)),
        ("right", s.right.shape == (h, w, 3)),
        ("mask", s.mask.shape == (h, w)),
        ("branch_ids", s.branch_ids.shape == (h, w) and np.array_equal(s.branch_ids > 0, s.mask)),
        ("depth", s.depth.shape == (h, w) and s.depth.dtype == np.float32 and not np.isnan(s.depth).any()),
        ("disparity", s.disparity.shape == (h, w) and s.disparity.dtype == np.float32),
        ("skeleton", s.skeleton.shape == (h, w) and not (s.skeleton & ~dilate(s.mask)).any()),
        ("skeleton3d", s.skeleton3d.ndim == 2 and s.skeleton3d.shape[1] == 5 and np.isfinite(s.skeleton3d).all()),
        ("camera", s.T_world_cam is not None and s.T_world_cam.shape == (4, 4)),
    ]
    problems = [f"{files[key]}: corrupt (wrong shape, type or content)" for key, ok in checks if not ok]
    if not problems:
        want = s.camera.depth_to_disparity(s.depth)
        same = (np.isnan(want) == np.isnan(s.disparity)).all() and np.allclose(
            want[~np.isnan(want)], s.disparity[~np.isnan(want)], rtol=1e-5, atol=1e-4)
        if not same:
            problems.append(f"{files['disparity']}: corrupt (disagrees with fx*B/depth)")
    return problems


def _plant_problems(root: Path, entry: dict, cfg: DatasetConfig | None, hashes: bool) -> list[str]:
    """Return the problems of one plant entry and its JSON (empty when whole)."""
    from rosebot.sim.world.plant_skeleton import PlantSkeleton

    i = entry["index"]
    where = f"manifest.json: plant {i}"
    problems = _key_problems(where, entry, PLANT_KEYS if hashes else {k: t for k, t in PLANT_KEYS.items()
                                                                      if k != "sha256"})
    if cfg is not None:
        if not 0 <= i < cfg.plants:
            return [f"{where}: not a plant of the params ({cfg.plants} plants)"]
        for key, want in (("env", cfg.env_of(i)), ("fold", cfg.fold_of(i)), ("plant_seed", cfg.plant_seed(i)),
                          ("scene_seed", cfg.scene_seed(i))):
            if key in entry and entry[key] != want:
                problems.append(f"{where}: {key} is {entry[key]!r}, expected {want!r}")
    want_path = f"plants/plant_{i:04d}.json"
    if entry.get("skeleton") != want_path:
        return problems + ([f"{where}: skeleton is {entry.get('skeleton')!r}, expected {want_path!r}"]
                           if "skeleton" in entry else [])
    path = root / want_path
    if not path.is_file():
        return problems + [f"{want_path}: missing"]
    recorded = entry.get("sha256")
    if hashes and isinstance(recorded, str):
        if not _HEX.fullmatch(recorded):
            return problems + [f"{where}: sha256 is not a sha256 hex digest"]
        found = _hash_problem(want_path, path, recorded)
        if found:
            return problems + found
    try:
        PlantSkeleton.from_dict(json.loads(path.read_text()))
    except Exception as e:  # noqa: BLE001 - any failure to load is the file's problem
        problems.append(f"{want_path}: corrupt (not a plant skeleton: {_one_line(e)[:120]})")
    return problems


def stray_entries(root: Path, sample_ids: set[str], n_plants: int) -> list[str]:
    """Return a line for every entry of ``samples/`` and ``plants/`` that is no sample or plant of the dataset."""
    out = []
    if (root / "samples").is_dir():
        for p in sorted((root / "samples").iterdir()):
            if p.name not in sample_ids or not p.is_dir():
                out.append(f"samples/{p.name}: not a sample of this dataset")
    if (root / "plants").is_dir():
        names = {f"plant_{i:04d}.json" for i in range(n_plants)}
        for p in sorted((root / "plants").iterdir()):
            if p.name not in names:
                out.append(f"plants/{p.name}: not a plant of this dataset")
    return out


def inspect_dataset(root: str | Path, progress: bool = True) -> Inspection:
    """Return the :class:`Inspection` of the dataset at ``root``: its problems and the samples that verified."""
    from tqdm import tqdm

    root = Path(root)
    if not root.is_dir():
        raise SimError(f"dataset folder {str(root)!r} " + ("is a file" if root.exists() else "does not exist"))
    ins = Inspection()
    out = ins.problems
    if not (root / "manifest.json").is_file():
        hint = ("an unfinished `rosebot dataset make`: rerun it with the same arguments to finish"
                if (root / PROGRESS / "params.json").is_file() else "not a rosebot dataset")
        out.append(f"manifest.json: missing ({hint})")
        return ins
    try:
        manifest = load_manifest(root)
    except VisionError as e:
        out.append(f"manifest.json: unreadable ({_one_line(e)})")
        return ins
    samples = manifest.get("samples") if isinstance(manifest.get("samples"), list) else []
    plants = manifest.get("plants") if isinstance(manifest.get("plants"), list) else []
    # A manifest of an older rosebot records no sha256 at all: said once, and no sample counts as verified.
    hashes = "stats_sha256" in manifest or not samples or any(isinstance(e, dict) and "sha256" in e
                                                               for e in samples + plants)
    keys = MANIFEST_KEYS if hashes else {k: t for k, t in MANIFEST_KEYS.items() if k != "stats_sha256"}
    out.extend(_key_problems("manifest.json", manifest, keys))
    if not hashes:
        out.append("manifest.json: records no sha256 of its files (made by an older rosebot), so they cannot be "
                   "verified: `rosebot dataset make` with the same arguments re-renders them and records them")
    if manifest.get("format", FORMAT) != FORMAT:
        out.append(f"manifest.json: format is {manifest['format']!r}, expected {FORMAT!r}")
    cfg = None
    if isinstance(manifest.get("params"), dict):
        params = manifest["params"]
        try:
            cfg = _config(params)
        except SimError as e:
            out.append(f"manifest.json: 'params' are not a dataset's parameters ({e})")
        if cfg is not None:
            if cfg.to_dict() != params:
                out.append(f"manifest.json: 'params' are not as `make` writes them: expected {cfg.to_dict()}")
            for key, want in (("seed", cfg.seed), ("envs", list(cfg.envs)), ("folds", cfg.folds)):
                if key in manifest and manifest[key] != want:
                    out.append(f"manifest.json: {key} is {manifest[key]!r}, but its params give {want!r}")
    ins.cfg = cfg

    # stats.json
    stats_ok, brightness = False, None
    stats_path = root / "stats.json"
    stats_recorded = hashes and isinstance(manifest.get("stats_sha256"), str)
    stats_hash = _hash_problem("stats.json", stats_path, manifest["stats_sha256"]) if (
        stats_recorded and stats_path.is_file()) else []
    if not stats_path.is_file():
        out.append("stats.json: missing")
    elif stats_hash:
        out.extend(stats_hash)
    else:
        try:
            stats = json.loads(stats_path.read_text())
            brightness = stats.get("brightness") if isinstance(stats, dict) else None
            if not isinstance(brightness, dict):
                out.append("stats.json: corrupt (no 'brightness' object)")
                brightness = None
            else:
                stats_ok = stats_recorded
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            out.append(f"stats.json: corrupt ({_one_line(e)})")

    # plants
    seen_plants: set[int] = set()
    for k, p in enumerate(plants):
        if not isinstance(p, dict):
            out.append(f"manifest.json: plants[{k}] is not an object")
        elif not _is(p.get("index"), int):
            out.append(f"manifest.json: plants[{k}] has no integer 'index'")
        elif p["index"] in seen_plants:
            out.append(f"manifest.json: plants[{k}] repeats plant {p['index']}")
        else:
            seen_plants.add(p["index"])
            out.extend(_plant_problems(root, p, cfg, hashes))
    if cfg is not None and isinstance(manifest.get("plants"), list):
        for i in range(cfg.plants):
            if i not in seen_plants:
                out.append(f"manifest.json: no entry for plant {i}")
        indices = [p.get("index") for p in plants if isinstance(p, dict)]
        if len(indices) == len(seen_plants) and indices != sorted(seen_plants):
            out.append("manifest.json: plants are not in index order")

    # samples: the set first (no file read), then each sample's files, one at a time
    entries: dict[str, dict] = {}
    for k, e in enumerate(samples):
        sid = e.get("id") if isinstance(e, dict) else None
        if not isinstance(e, dict):
            out.append(f"manifest.json: samples[{k}] is not an object")
        elif "id" not in e:
            out.append(f"manifest.json: samples[{k}] has no 'id'")
        elif not (isinstance(sid, str) and _SAMPLE_ID.fullmatch(sid)):
            out.append(f"manifest.json: samples[{k}] has id {sid!r}, not a sample id")
        elif sid in entries:
            out.append(f"manifest.json: samples[{k}] repeats sample {sid}")
        else:
            entries[sid] = e
    if cfg is not None:
        expected = [cfg.sample_id(i, v) for i in range(cfg.plants) for v in range(cfg.views)]
        expected_set = set(expected)
        missing = [sid for sid in expected if sid not in entries]
        for run in _ranges(missing):
            out.append(f"manifest.json: sample{'s' if '-' in run else ''} {run} missing")
        for sid in entries:
            if sid not in expected_set:
                out.append(f"manifest.json: sample {sid} is not one of the params' {len(expected)} samples "
                           f"({cfg.plants} plants x {cfg.views} views)")
        if not missing and len(entries) == len(samples) == len(expected) and list(entries) != expected:
            out.append("manifest.json: samples are not in id order")
        to_check = [sid for sid in expected if sid in entries]
    else:
        to_check = list(entries)
    for sid in tqdm(to_check, desc="check", unit="sample", disable=not progress):
        entry = entries[sid]
        found = sample_problems(root, entry, cfg, hashes)
        if not found and hashes and cfg is not None:
            ins.good[sid] = entry
        out.extend(found)
        if brightness is not None:
            if not _is(brightness.get(sid), _NUMBER):
                out.append(f"stats.json: no brightness for sample {sid}")
            elif stats_ok and sid in ins.good:
                ins.brightness[sid] = brightness[sid]

    # the camera summary agrees with the first sample's camera.json
    if cfg is not None and "camera" in manifest:
        first = cfg.sample_id(0, 0)
        if first in ins.good:
            cam = json.loads((root / ins.good[first]["files"]["camera"]).read_text())
            want = {k: cam.get(k) for k in _CAMERA_KEYS}
            if manifest["camera"] != want:
                out.append(f"manifest.json: camera is not that of sample {first}'s camera.json ({want})")
    if cfg is not None:
        out.extend(stray_entries(root, expected_set, cfg.plants))
    if (root / PROGRESS).exists():
        out.append(f"{PROGRESS}: left by an unfinished `rosebot dataset make`: rerun it with the same arguments")
    return ins


def dilate(mask: np.ndarray) -> np.ndarray:
    """Return ``mask`` (bool) dilated by one pixel (3x3)."""
    return cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def check_dataset(root: str | Path, progress: bool = True) -> list[str]:
    """Return every problem of the dataset at ``root`` (see module doc), one line each; empty when whole."""
    return inspect_dataset(root, progress).problems
