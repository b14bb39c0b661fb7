"""``rosebot dataset``: sha256 records, ``check`` on damaged datasets, ``make`` repairing them, bad input refused."""

from __future__ import annotations

import json
import os
import shutil
import weakref
from pathlib import Path

import pytest

import rosebot.sim.datasets.check as check_mod
import rosebot.sim.datasets.make as make_mod
from rosebot.sim.cli import main as rosebot_main
from rosebot.sim.datasets import DatasetConfig, check_dataset, make_dataset
from rosebot.sim.errors import SimError
from rosebot.vision.dataset_io import SAMPLE_FILES, load_manifest

TINY = {"plants": 2, "views": 2, "seed": 3, "envs": ("garden", "fence"), "width": 180, "height": 120}
CFG = DatasetConfig(**TINY)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("integrity") / "tiny"
    make_dataset(root, CFG, progress=False)
    return root


@pytest.fixture
def copy(tiny: Path, tmp_path: Path) -> Path:
    root = tmp_path / "copy"
    shutil.copytree(tiny, root)
    return root


@pytest.fixture
def renders(monkeypatch) -> list[tuple[int, int]]:
    """The (plant, view) of every sample ``make`` renders in this process."""
    done: list[tuple[int, int]] = []
    real = make_mod.render_sample

    def spy(rig, cfg, plant, view):
        done.append((plant, view))
        return real(rig, cfg, plant, view)

    monkeypatch.setattr(make_mod, "render_sample", spy)
    return done


def _edit_manifest(root: Path, edit) -> None:
    m = json.loads((root / "manifest.json").read_text())
    edit(m)
    (root / "manifest.json").write_text(json.dumps(m, indent=1))


def _swap_left_right(root: Path, sid: str) -> None:
    d = root / "samples" / sid
    left, right = (d / "left.png").read_bytes(), (d / "right.png").read_bytes()
    (d / "left.png").write_bytes(right)
    (d / "right.png").write_bytes(left)


def test_manifest_records_the_sha256_of_every_file(tiny: Path) -> None:
    import hashlib

    def sha(rel: str) -> str:
        return hashlib.sha256((tiny / rel).read_bytes()).hexdigest()

    m = load_manifest(tiny)
    assert m["stats_sha256"] == sha("stats.json")
    for p in m["plants"]:
        assert p["sha256"] == sha(p["skeleton"])
    for e in m["samples"]:
        assert set(e["sha256"]) == set(SAMPLE_FILES)
        assert all(e["sha256"][k] == sha(e["files"][k]) for k in SAMPLE_FILES)


def test_check_names_a_dropped_sample_swapped_images_and_a_garbage_plant(copy: Path, capsys) -> None:
    _edit_manifest(copy, lambda m: m["samples"].pop(2))
    _swap_left_right(copy, "000001")
    (copy / "plants" / "plant_0001.json").write_text('{"not": "a plant"}')
    problems = check_dataset(copy, progress=False)
    assert "manifest.json: sample 000002 missing" in problems
    assert any(p.startswith("samples/000001/left.png: corrupt") for p in problems)
    assert any(p.startswith("samples/000001/right.png: corrupt") for p in problems)
    assert any(p.startswith("plants/plant_0001.json: corrupt") for p in problems)
    assert rosebot_main(["dataset", "check", str(copy), "--quiet"]) == 1
    assert "whole" not in capsys.readouterr().out


def _no_id(m):
    del m["samples"][1]["id"]


def _no_skeleton(m):
    del m["plants"][0]["skeleton"]


def _duplicate(m):
    m["samples"][3] = dict(m["samples"][0])


def _elsewhere(m):
    m["samples"][0]["files"]["left"] = "../../outside.png"


def _bad_params(m):
    m["params"]["views"] = "many"


@pytest.mark.parametrize("damage, expected", [
    ("[]", "manifest.json: unreadable"),
    ("{", "manifest.json: unreadable"),
    ("{}", "manifest.json: no 'samples'"),
    (_no_id, "manifest.json: samples[1] has no 'id'"),
    (_no_skeleton, "manifest.json: plant 0: no 'skeleton'"),
    (_duplicate, "manifest.json: samples[3] repeats sample 000000"),
    (_elsewhere, "sample 000000: files['left'] is '../../outside.png', expected 'samples/000000/left.png'"),
    (_bad_params, "manifest.json: 'params' are not a dataset's parameters"),
    (lambda m: m.update(samples={"0": 1}), "manifest.json: 'samples' must be a list"),
    (lambda m: m["samples"][2].update(plant=1.5), "sample 000002: 'plant' must be an integer"),
    (lambda m: m["samples"][2].update(fold=3), "sample 000002: fold is 3, expected 1 for plant 1"),
])
def test_check_reports_a_broken_manifest_in_lines_never_a_traceback(copy: Path, capsys, damage, expected) -> None:
    if isinstance(damage, str):
        (copy / "manifest.json").write_text(damage)
    else:
        _edit_manifest(copy, damage)
    problems = check_dataset(copy, progress=False)
    assert any(p.startswith(expected) for p in problems), problems
    assert all(p and "\n" not in p for p in problems)
    assert rosebot_main(["dataset", "check", str(copy), "--quiet"]) == 1
    out, err = capsys.readouterr()
    assert out.strip().splitlines() == problems and "Traceback" not in err


def test_check_names_stray_entries_and_a_corrupt_stats_file(copy: Path) -> None:
    (copy / "samples" / "000099").mkdir()
    (copy / "plants" / "notes.txt").write_text("mine")
    (copy / "stats.json").write_text("{}")
    problems = check_dataset(copy, progress=False)
    assert "samples/000099: not a sample of this dataset" in problems
    assert "plants/notes.txt: not a plant of this dataset" in problems
    assert any(p.startswith("stats.json: corrupt") for p in problems)


def test_make_re_renders_exactly_what_check_finds_and_ends_byte_identical(tiny: Path, copy: Path,
                                                                          renders) -> None:
    (copy / "samples" / "000000" / "depth.npy").unlink()
    _edit_manifest(copy, lambda m: m["samples"].pop(2))  # its files are there, but nothing vouches for them
    _swap_left_right(copy, "000003")
    (copy / "plants" / "plant_0000.json").write_text("garbage")
    (copy / "stats.json").write_text('{"brightness": {}}')
    found = check_dataset(copy, progress=False)
    logged: list[str] = []
    manifest = make_dataset(copy, CFG, progress=False, log=logged.append)
    assert logged == found
    assert sorted(renders) == [(0, 0), (1, 0), (1, 1)]
    assert manifest == load_manifest(tiny)
    assert _files(copy) == _files(tiny)
    assert check_dataset(copy, progress=False) == []


def test_make_on_a_whole_dataset_verifies_and_touches_nothing(tiny: Path, copy: Path, renders) -> None:
    before = {p: p.stat().st_mtime_ns for p in copy.rglob("*") if p.is_file()}
    logged: list[str] = []
    make_dataset(copy, CFG, progress=False, log=logged.append)
    assert renders == [] and logged == []
    assert {p: p.stat().st_mtime_ns for p in copy.rglob("*") if p.is_file()} == before
    assert _files(copy) == _files(tiny)


def test_make_recomputes_lost_brightness_without_re_rendering(tiny: Path, copy: Path, renders) -> None:
    (copy / "stats.json").unlink()
    make_dataset(copy, CFG, progress=False)
    assert renders == []
    assert _files(copy) == _files(tiny)


def test_an_interrupted_repair_resumes_byte_identically(tiny: Path, copy: Path, renders) -> None:
    (copy / "samples" / "000001" / "mask.png").write_bytes(b"\x89PNG broken")
    (copy / "samples" / "000002" / "skeleton3d.npy").unlink()
    make_dataset(copy, CFG, progress=False, chunk=1, stop_after=1)
    assert renders == [(0, 1)] and (copy / ".progress").is_dir()
    assert any(".progress" in p for p in check_dataset(copy, progress=False))
    make_dataset(copy, CFG, progress=False)
    assert renders == [(0, 1), (1, 0)]
    assert _files(copy) == _files(tiny)


def test_resume_verifies_the_samples_finished_before_the_interruption(tiny: Path, tmp_path: Path,
                                                                     renders) -> None:
    root = tmp_path / "partial"
    make_dataset(root, CFG, progress=False, chunk=1, stop_after=1)
    (root / "samples" / "000000" / "camera.json").write_text("{}")
    (root / "samples" / "000000.tmp").mkdir()  # as an interruption mid-write leaves it
    logged: list[str] = []
    make_dataset(root, CFG, progress=False, log=logged.append)
    assert logged == ["samples/000000/camera.json: corrupt (its sha256 is not the one the manifest records)"]
    assert renders == [(0, 0), (0, 0), (0, 1), (1, 0), (1, 1)]
    assert _files(root) == _files(tiny)


def test_a_manifest_without_sha256_is_said_once_and_make_re_renders_it(tiny: Path, copy: Path, renders) -> None:
    def strip(m):
        del m["stats_sha256"]
        for e in m["samples"] + m["plants"]:
            del e["sha256"]

    _edit_manifest(copy, strip)
    problems = check_dataset(copy, progress=False)
    assert len(problems) == 1 and "records no sha256" in problems[0]
    make_dataset(copy, CFG, progress=False)
    assert len(renders) == 4
    assert _files(copy) == _files(tiny)


def test_make_refuses_folders_that_hold_something_else(tiny: Path, copy: Path, tmp_path: Path) -> None:
    foreign = tmp_path / "foreign"
    (foreign / "samples" / "000000").mkdir(parents=True)
    (foreign / "samples" / "000000" / "left.png").write_bytes(b"someone's picture")
    with pytest.raises(SimError, match="not empty and holds no rosebot dataset"):
        make_dataset(foreign, CFG, progress=False)
    assert _files(foreign) == {"samples/000000/left.png": b"someone's picture"}
    assert not (foreign / ".progress").exists()
    (copy / "manifest.json").write_text("[]")
    with pytest.raises(SimError, match="names no dataset parameters"):
        make_dataset(copy, CFG, progress=False)
    with pytest.raises(SimError, match="another --out"):
        make_dataset(tiny, DatasetConfig(**{**TINY, "views": 3}), progress=False)
    assert check_dataset(tiny, progress=False) == []


def test_check_streams_samples_one_at_a_time_with_a_progress_bar(tiny: Path, monkeypatch, capsys) -> None:
    alive: list[weakref.ref] = []
    real = check_mod.load_sample

    def spy(root, entry):
        assert all(r() is None for r in alive), "an earlier sample is still in memory"
        s = real(root, entry)
        alive.append(weakref.ref(s))
        return s

    monkeypatch.setattr(check_mod, "load_sample", spy)
    assert check_dataset(tiny, progress=True) == []
    assert len(alive) == 4
    err = capsys.readouterr().err
    assert "check" in err and "4/4" in err


def _one_line_error(capsys, *needles: str) -> None:
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("rosebot dataset"), err
    for n in needles:
        assert n in err, err


def test_every_command_checks_its_arguments_before_work(tiny: Path, tmp_path: Path, capsys) -> None:
    sheet = tmp_path / "s.txt"
    assert rosebot_main(["dataset", "show", str(tiny), "--out", str(sheet)]) == 2
    _one_line_error(capsys, "--out", ".png")
    assert not sheet.exists()
    for index in ("4", "-1"):
        assert rosebot_main(["dataset", "show", str(tiny), "--index", index, "--out", str(tmp_path / "s.png")]) == 2
        _one_line_error(capsys, "--index", "0 to 3")
    assert not (tmp_path / "s.png").exists()
    missing = str(tmp_path / "nowhere")
    for argv in (["show", missing, "--out", str(tmp_path / "s.png")], ["check", missing]):
        assert rosebot_main(["dataset", *argv]) == 2
        _one_line_error(capsys, "dir", "does not exist")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    assert rosebot_main(["dataset", "check", str(a_file)]) == 2
    _one_line_error(capsys, "is a file")
    make = ["dataset", "make", "--plants", "1", "--views", "1", "--width", "180", "--height", "120", "--quiet"]
    assert rosebot_main([*make, "--out", str(a_file)]) == 2
    _one_line_error(capsys, "--out", "is a file")
    assert rosebot_main([*make, "--out", str(tmp_path / "new"), "--distance", "0.5", "0.3"]) == 2
    _one_line_error(capsys, "--distance", "0.5 0.3")
    assert not (tmp_path / "new").exists()
    assert rosebot_main([*make, "--out", str(tmp_path)]) == 2  # holds file.txt
    _one_line_error(capsys, "not empty")
    assert sorted(os.listdir(tmp_path)) == ["file.txt"]
