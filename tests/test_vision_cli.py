"""The `rosebot vision` commands, run through the group's own parser on small synthetic files."""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np
import pytest
import torch

from rosebot.sim.cli import main as rosebot_main
from rosebot.sim.cli.vision import register
from rosebot.vision.camera import save_camera_json
from rosebot.vision.dataset_io import write_rgb
from rosebot.vision.preprocess import Normalizer
from rosebot.vision.reconstruction import Reconstruction
from rosebot.vision.segmentation import SegConfig, Segmenter, build_network, init_weights
from rosebot.vision.synthetic import make_scene, write_dataset


def main(argv):
    return rosebot_main(["vision", *argv])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    s = make_scene(seed=6, width=360, height=240)
    write_rgb(d / "left.png", s.left)
    write_rgb(d / "right.png", s.right)
    save_camera_json(d / "camera.json", s.camera)
    cfg = SegConfig(input_width=96, input_height=64, layers=3, filters=4)
    net = build_network(cfg)
    init_weights(net, torch.Generator().manual_seed(0))
    Segmenter(net=net, config=cfg, normalizer=Normalizer((100.0,) * 3, (50.0,) * 3)).save(d / "tiny.pt")
    return d


def test_register_adds_the_vision_group():
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    for cmd in ("segment", "disparity", "reconstruct", "train", "eval"):
        args = parser.parse_args(["vision", cmd, "--help"][:2] + _required(cmd))
        assert callable(args.func)


def _required(cmd):
    return {
        "segment": ["x.png", "--out", "m.png"],
        "disparity": ["--left", "l", "--right", "r", "--out", "d.npy"],
        "reconstruct": ["--left", "l", "--right", "r", "--camera", "c", "--out", "o"],
        "train": ["--data", "d", "--out", "m.pt"],
        "eval": ["--data", "d", "--json", "e.json"],
    }[cmd]


def test_segment_writes_a_png_mask(files, capsys):
    assert main(["segment", str(files / "left.png"), "--model", str(files / "tiny.pt"), "--out",
                 str(files / "mask.png")]) == 0
    m = cv2.imread(str(files / "mask.png"), cv2.IMREAD_UNCHANGED)
    assert m.shape == (240, 360) and set(np.unique(m)) <= {0, 255}


def test_disparity_writes_float32_with_nan(files):
    assert main(["disparity", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
                 "--out", str(files / "d.npy")]) == 0
    d = np.load(files / "d.npy")
    assert d.dtype == np.float32 and d.shape == (240, 360) and np.isnan(d).any() and np.isfinite(d).any()
    assert main(["disparity", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
                 "--method", "sgbm", "--out", str(files / "d2.npy")]) == 0


def test_reconstruct_writes_json_and_ply(files):
    out = files / "rec"
    assert main(["reconstruct", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
                 "--camera", str(files / "camera.json"), "--model", str(files / "tiny.pt"), "--out", str(out),
                 "--masks"]) == 0
    a = Reconstruction.load_json(out / "reconstruction.json")
    b = Reconstruction.load_ply(out / "reconstruction.ply")
    assert a.n_points == b.n_points and (out / "mask.png").is_file()


def test_errors_are_reported_not_raised(files, capsys):
    rc = main(["disparity", "--left", str(files / "left.png"), "--right", str(files / "nope.png"),
               "--out", str(files / "x.npy")])
    assert rc == 2 and "could not read image" in capsys.readouterr().err


def test_train_and_eval_on_a_tiny_dataset(tmp_path):
    data = write_dataset(tmp_path / "data", n_samples=4, seed=2, width=192, height=128)
    model = tmp_path / "m.pt"
    assert main(["train", "--data", str(data), "--out", str(model), "--input-size", "96x64", "--crop", "64x48",
                 "--layers", "3", "--filters", "4", "--max-epochs", "2", "--fold", "1", "--quiet"]) == 0
    record = json.loads(model.with_suffix(".json").read_text())
    assert record["command"].startswith("rosebot vision train --data")
    out = tmp_path / "eval.json"
    assert main(["eval", "--data", str(data), "--model", str(model), "--unet", str(model), "--fold", "1",
                 "--json", str(out), "--figures", str(tmp_path / "fig"), "--quiet"]) == 0
    r = json.loads(out.read_text())
    for method in ("fcsn", "fcsn_fused", "unet"):
        assert {"precision", "recall", "f1", "iou", "branch_iou", "branch_f1", "cldice", "skeleton_f1_d2"} <= set(
            r["segmentation"][method])
    for method in ("bm", "bm_fused", "sgbm"):
        assert {"rmse_full", "sqrel_full", "rmse_branch", "sqrel_branch"} <= set(r["disparity"][method])
    for method in ("zhang_suen", "thin", "medial_axis", "voxel_3d"):
        keys = {f"{k}_d{d}" for k in ("precision", "recall", "f1") for d in (0, 1, 2)} | {"ms"}
        assert keys <= set(r["skeleton"][method])
    assert {"mean_m", "std_m", "x_mean_m", "y_mean_m", "z_mean_m", "accuracy_0.5cm", "accuracy_1cm",
            "completeness_0.5cm", "completeness_1cm"} <= set(r["reconstruction"])
    assert {"coverage_left_band", "correct_1px_left_band"} <= set(r["disparity"]["bm"])
    assert "bm_no_band" in r["disparity"]
    loc = r["cut_localisation"]  # judged against the cutter's own jaws, read from the arm's MJCF
    assert loc["jaw_opening_m"] == pytest.approx(0.014) and loc["depth_range_m"] == [0.18, 0.35]
    for key in ("fcsn", "gt_mask"):
        assert {"n_points", "within_tolerance", "median_m", "p90_m", "tolerance_median_m"} <= set(loc[key])
    assert r["n_samples"] == 2 and len(list((tmp_path / "fig").glob("*.png"))) == 2
    assert r["working_range"]["range_m"] == [0.2, 0.5] and r["working_range"]["n_samples"] <= 2
    bw = r["segmentation_by_width_px"]
    assert len(bw["classes_px"]) == len(bw["share"]) == len(bw["fcsn"]["recall"]) and abs(sum(bw["share"]) - 1) < 1e-9
    assert all(v is None or 0.0 <= v <= 1.0 for m in ("fcsn", "fcsn_fused", "unet") for v in bw[m]["recall"])
    for group in ("segmentation", "skeleton"):
        for scores in r[group].values():
            for k, v in scores.items():
                if v is not None and not k.endswith(("_std", "ms")) and not k.startswith("branch_"):
                    assert 0.0 <= v <= 1.0, (group, k, v)


@pytest.mark.parametrize("fmt", ["npy", "pfm", "png"])
def test_disparity_against_ground_truth(files, fmt, capsys):
    from rosebot.vision.metrics import disparity_metrics

    gt = make_scene(seed=6, width=360, height=240).disparity  # the fixture's pair: float32 px, NaN = none
    path = files / f"gt.{fmt}"
    if fmt == "npy":
        np.save(path, gt)
    elif fmt == "pfm":
        assert cv2.imwrite(str(path), np.where(np.isfinite(gt), gt, np.inf).astype(np.float32))
    else:  # KITTI: uint16 disparity x 256, 0 = unknown
        assert cv2.imwrite(str(path), np.where(np.isfinite(gt), np.rint(gt * 256), 0).astype(np.uint16))
    out = files / f"cmp_{fmt}.json"
    assert main(["disparity", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
                 "--out", str(files / "d_gt.npy"), "--gt", str(path), "--json", str(out)]) == 0
    assert "RMSE" in capsys.readouterr().out
    got = json.loads(out.read_text())["metrics"]
    want = disparity_metrics(np.load(files / "d_gt.npy"), gt)
    tol = 1e-6 if fmt != "png" else 2e-3  # KITTI keeps 1/256 px
    for k in ("rmse", "mae", "bad_1px", "bad_2px", "coverage"):
        assert got[k] == pytest.approx(want[k], abs=tol), k
    assert got["coverage"] > 0.3 and got["bad_2px"] < 0.5  # the matcher agrees with the geometry


def test_load_disparity_rejects_what_it_cannot_read(tmp_path):
    from rosebot.vision.disparity import load_disparity
    from rosebot.vision.errors import VisionError

    with pytest.raises(VisionError, match="does not exist"):
        load_disparity(tmp_path / "none.pfm")
    (tmp_path / "d.txt").write_text("1 2 3")
    with pytest.raises(VisionError, match="expected .npy, .pfm"):
        load_disparity(tmp_path / "d.txt")
    cv2.imwrite(str(tmp_path / "d8.png"), np.zeros((4, 5), np.uint8))
    with pytest.raises(VisionError, match="16-bit single-channel PNG"):
        load_disparity(tmp_path / "d8.png")
    np.save(tmp_path / "d3.npy", np.zeros((2, 3, 4)))
    with pytest.raises(VisionError, match="2D numeric"):
        load_disparity(tmp_path / "d3.npy")
    # Middlebury rows are stored bottom to top; inf and negative values are unknown.
    with open(tmp_path / "m.pfm", "wb") as f:
        f.write(b"Pf\n3 2\n-1.0\n" + np.array([[4, 5, -1], [1, 2, np.inf]], "<f4")[::-1].tobytes())
    d = load_disparity(tmp_path / "m.pfm")
    np.testing.assert_array_equal(d, np.array([[4, 5, np.nan], [1, 2, np.nan]], np.float32))


def test_disparity_json_needs_ground_truth(files, capsys):
    out = files / "never.npy"
    assert main(["disparity", "--left", str(files / "left.png"), "--right", str(files / "right.png"),
                 "--out", str(out), "--json", str(files / "x.json")]) != 0
    assert "--json writes the comparison with --gt" in capsys.readouterr().err and not out.exists()


def test_the_group_runs_as_a_module():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "rosebot.sim.cli.vision", "reconstruct", "--left", "l", "--right", "r",
                        "--camera", "c", "--out", "o", "--smooth-px", "-5"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--smooth-px" in r.stderr
