"""Bad input to `rosebot vision ...`: one line naming the option, exit 2, before any work is done."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

import rosebot.vision.evaluate as evaluate_module
import rosebot.vision.pipeline as pipeline_module
import rosebot.vision.segmentation as segmentation_module
import rosebot.vision.train as train_module
from rosebot.sim.cli import main as rosebot_main
from rosebot.vision.camera import save_camera_json
from rosebot.vision.dataset_io import read_rgb, write_rgb
from rosebot.vision.errors import VisionError
from rosebot.vision.preprocess import Normalizer
from rosebot.vision.segmentation import SegConfig, Segmenter, build_network, init_weights
from rosebot.vision.synthetic import make_scene, write_dataset


def main(argv):
    return rosebot_main(["vision", *argv])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    s = make_scene(seed=6, width=360, height=240)
    write_rgb(d / "left.png", s.left)
    write_rgb(d / "right.png", s.right)
    cv2.imwrite(str(d / "grey_left.png"), cv2.cvtColor(s.left, cv2.COLOR_RGB2GRAY))
    cv2.imwrite(str(d / "grey_right.png"), cv2.cvtColor(s.right, cv2.COLOR_RGB2GRAY))
    save_camera_json(d / "camera.json", s.camera)
    save_camera_json(d / "camera_720.json", s.camera.scaled(720, 480))
    cfg = SegConfig(input_width=96, input_height=64, layers=3, filters=4)
    net = build_network(cfg)
    init_weights(net, torch.Generator().manual_seed(0))
    Segmenter(net=net, config=cfg, normalizer=Normalizer((100.0,) * 3, (50.0,) * 3)).save(d / "tiny.pt")
    write_dataset(d / "data", n_samples=4, seed=2, width=192, height=128)
    return d


def _never(what):
    def fail(*args, **kwargs):
        raise AssertionError(f"{what} ran although the arguments were bad")

    return fail


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) >= 1
    return err.splitlines()[-1]


# --- argparse types: a usage line and exit 2 -------------------------------------------------------------

@pytest.mark.parametrize("argv, option", [
    (["train", "--lr", "-1"], "--lr"),
    (["train", "--lr", "nan"], "--lr"),
    (["train", "--eps", "0"], "--eps"),
    (["train", "--rho", "1.5"], "--rho"),
    (["train", "--threads", "0"], "--threads"),
    (["train", "--limit", "0"], "--limit"),
    (["train", "--max-minutes", "-2"], "--max-minutes"),
    (["train", "--crop-on-branch", "1.2"], "--crop-on-branch"),
    (["train", "--dropout", "1"], "--dropout"),
    (["train", "--seed", "-3"], "--seed"),
    (["train", "--input-size", "0x64"], "--input-size"),
    (["eval", "--limit", "-1"], "--limit"),
    (["eval", "--limit", "0"], "--limit"),
    (["reconstruct", "--smooth-px", "-5"], "--smooth-px"),
    (["reconstruct", "--smooth-px", "100000"], "--smooth-px"),
    (["segment", "--threshold", "1.5"], "--threshold"),
    (["disparity", "--num-disparities", "0"], "--num-disparities"),
])
def test_bad_numbers_are_usage_errors(argv, option, capsys):
    required = {
        "train": ["--data", "d", "--out", "m.pt"],
        "eval": ["--data", "d", "--json", "e.json"],
        "reconstruct": ["--left", "l", "--right", "r", "--camera", "c", "--out", "o"],
        "segment": ["x.png", "--out", "m.png"],
        "disparity": ["--left", "l", "--right", "r", "--out", "d.npy"],
    }[argv[0]]
    with pytest.raises(SystemExit) as e:
        main([*argv, *required])
    assert e.value.code == 2
    assert option in _err(capsys)


# --- train and eval --------------------------------------------------------------------------------------

def test_train_fold_must_be_a_fold_of_the_dataset(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(train_module, "train", _never("training"))
    rc = main(["train", "--data", str(files / "data"), "--out", str(tmp_path / "m.pt"), "--fold", "9"])
    assert rc == 2 and "--fold=9 is not a fold of the dataset; its folds are [0, 1]" in _err(capsys)


@pytest.mark.parametrize("out, words", [("m.json", "must end in .pt"), ("m", "must end in .pt"),
                                        ("folder.pt", "is a folder")])
def test_train_outputs_are_checked_first(files, tmp_path, capsys, monkeypatch, out, words):
    (tmp_path / "folder.pt").mkdir()
    monkeypatch.setattr(train_module, "train", _never("training"))
    rc = main(["train", "--data", str(files / "data"), "--out", str(tmp_path / out)])
    assert rc == 2 and "--out" in (err := _err(capsys)) and words in err


def test_train_record_and_checkpoint_paths_are_checked_first(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(train_module, "train", _never("training"))
    (tmp_path / "m.json").mkdir()
    assert main(["train", "--data", str(files / "data"), "--out", str(tmp_path / "m.pt")]) == 2
    assert "training record" in _err(capsys)
    assert main(["train", "--data", str(files / "data"), "--out", str(tmp_path / "n.pt"),
                 "--checkpoint", str(tmp_path / "n.pt")]) == 2
    assert "--checkpoint" in _err(capsys)
    assert main(["train", "--data", str(files / "data"), "--out", str(tmp_path / "k.pt"), "--resume"]) == 2
    assert "--resume: checkpoint" in _err(capsys)
    assert main(["train", "--data", str(files / "data"), "--out", str(tmp_path / "k.pt"),
                 "--init", str(tmp_path / "none.pt")]) == 2
    assert "--init" in _err(capsys)


def test_eval_fold_must_be_a_fold_of_the_dataset(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(evaluate_module, "evaluate", _never("evaluation"))
    rc = main(["eval", "--data", str(files / "data"), "--json", str(tmp_path / "e.json"), "--fold", "9"])
    assert rc == 2 and "--fold=9 is not a fold of the dataset; its folds are [0, 1]" in _err(capsys)


def test_eval_outputs_are_checked_before_the_evaluation(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(evaluate_module, "evaluate", _never("evaluation"))
    (tmp_path / "dir.json").mkdir()
    (tmp_path / "figs").write_text("a file")
    data = str(files / "data")
    assert main(["eval", "--data", data, "--json", str(tmp_path / "dir.json")]) == 2
    assert "--json" in (err := _err(capsys)) and "is a folder" in err
    assert main(["eval", "--data", data, "--json", str(tmp_path / "e.json"), "--figures", str(tmp_path / "figs")]) == 2
    assert "--figures" in (err := _err(capsys)) and "is a file" in err
    assert main(["eval", "--data", data, "--json", str(tmp_path / "figs" / "e.json")]) == 2
    assert "--json" in _err(capsys)
    assert main(["eval", "--data", data, "--json", str(tmp_path / "e.json"), "--model", str(tmp_path / "no.pt")]) == 2
    assert "--model" in _err(capsys)


def test_evaluate_checks_fold_and_limit(files):
    with pytest.raises(VisionError, match=r"fold=7 is not a fold of the dataset; its folds are \[0, 1\]"):
        evaluate_module.evaluate(files / "data", fold=7)
    for limit in (0, -1, 1.5):
        with pytest.raises(VisionError, match="limit must be an integer >= 1"):
            evaluate_module.evaluate(files / "data", limit=limit)


def test_eval_limit_keeps_the_first_samples(files, tmp_path, monkeypatch):
    seen = {}

    def fake(samples, **kwargs):
        seen["ids"] = [s.id for s in samples]
        return {}

    monkeypatch.setattr(evaluate_module, "evaluate_samples", fake)
    evaluate_module.evaluate(files / "data", limit=3)
    manifest = json.loads((files / "data" / "manifest.json").read_text())
    assert seen["ids"] == [e["id"] for e in manifest["samples"][:3]]


# --- segment, disparity, reconstruct ---------------------------------------------------------------------

@pytest.mark.parametrize("name", ["m.jpgx", "m.jpg", "m"])
def test_segment_output_must_be_a_png(files, tmp_path, capsys, monkeypatch, name):
    monkeypatch.setattr(segmentation_module, "segment", _never("segmentation"))
    rc = main(["segment", str(files / "left.png"), "--model", str(files / "tiny.pt"), "--out", str(tmp_path / name)])
    assert rc == 2 and "--out" in (err := _err(capsys)) and "must end in .png" in err
    assert not (tmp_path / name).exists()


def test_grey_files_are_refused_for_segmentation_and_accepted_for_matching(files, tmp_path, capsys):
    rc = main(["segment", str(files / "grey_left.png"), "--model", str(files / "tiny.pt"),
               "--out", str(tmp_path / "m.png")])
    assert rc == 2 and "single-channel (grey)" in _err(capsys) and not (tmp_path / "m.png").exists()
    rc = main(["reconstruct", "--left", str(files / "grey_left.png"), "--right", str(files / "right.png"),
               "--camera", str(files / "camera.json"), "--model", str(files / "tiny.pt"), "--out", str(tmp_path / "r")])
    assert rc == 2 and "--left" in (err := _err(capsys)) and "grey" in err
    assert main(["disparity", "--left", str(files / "grey_left.png"), "--right", str(files / "grey_right.png"),
                 "--out", str(tmp_path / "g.npy")]) == 0
    assert main(["disparity", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
                 "--out", str(tmp_path / "c.npy")]) == 0
    # Block matching works on grey: a grey pair gives the colour pair's disparity.
    np.testing.assert_array_equal(np.load(tmp_path / "g.npy"), np.load(tmp_path / "c.npy"))


def test_read_rgb_refuses_a_grey_file_unless_allowed(files):
    with pytest.raises(VisionError, match="single-channel"):
        read_rgb(files / "grey_left.png")
    rgb = read_rgb(files / "grey_left.png", allow_grey=True)
    grey = cv2.imread(str(files / "grey_left.png"), cv2.IMREAD_UNCHANGED)
    assert rgb.shape == grey.shape + (3,) and all(np.array_equal(rgb[:, :, c], grey) for c in range(3))
    colour = read_rgb(files / "left.png")
    ref = cv2.cvtColor(cv2.imread(str(files / "left.png"), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(colour, ref)  # colour files read exactly as before


def test_disparity_checks_gt_and_outputs_before_matching(files, tmp_path, capsys):
    lr = ["--left", str(files / "left.png"), "--right", str(files / "right.png")]
    out = tmp_path / "d.npy"
    assert main(["disparity", *lr, "--out", str(out), "--gt", str(tmp_path / "missing.pfm")]) == 2
    assert "--gt" in (err := _err(capsys)) and "does not exist" in err and not out.exists()
    (tmp_path / "gt.txt").write_text("1 2 3")
    assert main(["disparity", *lr, "--out", str(out), "--gt", str(tmp_path / "gt.txt")]) == 2
    assert "--gt" in (err := _err(capsys)) and ".pfm" in err and not out.exists()
    np.save(tmp_path / "small.npy", np.zeros((10, 10), np.float32))
    assert main(["disparity", *lr, "--out", str(out), "--gt", str(tmp_path / "small.npy")]) == 2
    assert "10x10 px but the images are 360x240" in _err(capsys) and not out.exists()
    assert main(["disparity", *lr, "--out", str(tmp_path / "d.txt")]) == 2
    assert "must end in .npy" in _err(capsys)
    assert not (tmp_path / "d.txt").exists() and not (tmp_path / "d.txt.npy").exists()
    (tmp_path / "j").mkdir()
    assert main(["disparity", *lr, "--out", str(out), "--gt", str(tmp_path / "small.npy"),
                 "--json", str(tmp_path / "j")]) == 2
    assert "--json" in _err(capsys) and not out.exists()


def test_reconstruct_checks_out_and_camera_before_the_pipeline(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(pipeline_module, "run_pipeline", _never("the pipeline"))
    args = ["reconstruct", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
            "--model", str(files / "tiny.pt")]
    (tmp_path / "afile").write_text("x")
    assert main([*args, "--camera", str(files / "camera.json"), "--out", str(tmp_path / "afile")]) == 2
    assert "--out" in (err := _err(capsys)) and "is a file" in err
    assert main([*args, "--camera", str(files / "left.png"), "--out", str(tmp_path / "r")]) == 2
    assert "camera file" in (err := _err(capsys)) and "left.png" in err and "not a JSON text file" in err
    bad = tmp_path / "bad_camera.json"
    bad.write_text(json.dumps({**json.loads((files / "camera.json").read_text()), "fx": "abc"}))
    assert main([*args, "--camera", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert "bad_camera.json" in (err := _err(capsys)) and "'fx'" in err


def test_reconstruct_image_size_message_says_what_to_do(files, tmp_path, capsys):
    rc = main(["reconstruct", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
               "--camera", str(files / "camera_720.json"), "--model", str(files / "tiny.pt"),
               "--out", str(tmp_path / "r")])
    err = _err(capsys)
    assert rc == 2 and "left is 360x240 px but the camera model is 720x480 px" in err
    assert "give a camera.json for this image size" in err and "camera.scaled(360, 240)" in err
