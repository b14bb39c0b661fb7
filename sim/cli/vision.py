"""The ``rosebot vision`` command group: segment, disparity, reconstruct, train, eval.

``register(subparsers)`` adds the group to the ``rosebot`` parser; each command sets ``func(args) -> int``.
``python -m rosebot.sim.cli.vision ...`` runs the group on its own.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from rosebot.sim.cli.checks import (
    check_output_dir,
    check_output_file,
    non_negative_int,
    positive_float,
    positive_int,
    seed,
)
from rosebot.sim.errors import SimError

__all__ = ["register"]


def _size(text: str) -> tuple[int, int]:
    """Return ``WIDTHxHEIGHT`` as (width, height) in pixels, both >= 1 (an argparse type)."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 480x320; got {text!r}") from e
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT with both >= 1 px, got {text!r}")
    return w, h


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool):
    """Return an argparse type accepting a number in the interval from ``lo`` to ``hi`` (open or closed ends)."""
    what = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not ((lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return v

    parse.__name__ = what  # argparse names the type in its messages
    return parse


_probability = _interval(0.0, 1.0, lo_open=False, hi_open=False)
_threshold = _interval(0.0, 1.0, lo_open=True, hi_open=True)
_dropout = _interval(0.0, 1.0, lo_open=False, hi_open=True)
_rho = _interval(0.0, 1.0, lo_open=True, hi_open=False)


def _smooth_px(text: str) -> int:
    """Return ``text`` as a disparity smoothing half-window in 0..MAX_SMOOTH_PX px (an argparse type)."""
    from rosebot.vision.reconstruction import MAX_SMOOTH_PX

    v = non_negative_int(text)
    if v > MAX_SMOOTH_PX:
        raise argparse.ArgumentTypeError(f"expected an integer in 0..{MAX_SMOOTH_PX} px, got {v}")
    return v


def _read(path: str, option: str, allow_grey: bool = False) -> np.ndarray:
    """Return the RGB uint8 image at ``path``; a SimError naming ``option`` if it cannot be read (or is grey)."""
    from rosebot.vision.dataset_io import read_rgb
    from rosebot.vision.errors import VisionError

    try:
        return read_rgb(path, allow_grey=allow_grey)
    except VisionError as e:
        raise SimError(f"{option}: {e}") from None


def _check_input_file(path: str | None, option: str, suffixes: tuple[str, ...] | None = None) -> None:
    """Return None if ``path`` (when given) is an existing file with one of ``suffixes``; raise SimError otherwise."""
    if path is None:
        return
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise SimError(f"{option} {path!r} must end in {' or '.join(suffixes)}")
    if not p.is_file():
        raise SimError(f"{option} {path!r} " + ("is a folder; expected a file" if p.is_dir() else "does not exist"))


def _check_folds(data: list[str], fold: int | None) -> None:
    """Return None if ``fold`` is None or a fold of the datasets at ``data``; raise a one-line error otherwise."""
    from rosebot.vision.dataset_io import check_fold, load_manifest

    if fold is not None:
        check_fold(fold, [load_manifest(d) for d in data], "--fold")


def _cmd_segment(args: argparse.Namespace) -> int:
    from rosebot.vision.segmentation import segment

    check_output_file(args.out, "--out", (".png",))  # a mask must be lossless
    _check_input_file(args.model, "--model")
    mask = segment(_read(args.image, "IMAGE"), model=args.model, threshold=args.threshold)
    if not cv2.imwrite(str(args.out), mask.astype(np.uint8) * 255):
        raise SimError(f"--out: could not write {args.out!r}")
    print(f"{args.out}: {int(mask.sum())} branch pixels of {mask.size}")
    return 0


def _cmd_disparity(args: argparse.Namespace) -> int:
    from rosebot.vision.disparity import compute_disparity, load_disparity

    if args.json is not None and args.gt is None:
        raise SimError("--json writes the comparison with --gt; pass --gt FILE as well")
    out = check_output_file(args.out, "--out", (".npy",))
    if args.json is not None:
        check_output_file(args.json, "--json")
    _check_input_file(args.gt, "--gt", (".npy", ".pfm", ".png"))
    # Grey pairs are fine for matching (block matching works on grey); each file is read as 3 equal channels.
    left, right = _read(args.left, "--left", allow_grey=True), _read(args.right, "--right", allow_grey=True)
    gt = load_disparity(args.gt) if args.gt is not None else None
    if gt is not None and gt.shape != left.shape[:2]:
        raise SimError(f"--gt {args.gt!r} is {gt.shape[1]}x{gt.shape[0]} px but the images are "
                       f"{left.shape[1]}x{left.shape[0]}")
    d = compute_disparity(left, right, method=args.method, num_disparities=args.num_disparities,
                          block_size=args.block_size)
    np.save(out, d.astype(np.float32))
    print(f"{out}: float32 disparity (px), {float(np.isfinite(d).mean()):.1%} of pixels matched")
    if gt is not None:
        from rosebot.vision.metrics import disparity_metrics

        m = disparity_metrics(d, gt)
        print(f"against {args.gt}: RMSE {m['rmse']:.3f} px, MAE {m['mae']:.3f} px, Sq-Rel {m['sqrel']:.4f} px, "
              f"bad >1 px {m['bad_1px']:.1%}, bad >2 px {m['bad_2px']:.1%}, coverage {m['coverage']:.1%} "
              f"of {int(np.isfinite(gt).sum())} ground-truth pixels")
        if args.json is not None:
            Path(args.json).write_text(json.dumps({
                "left": args.left, "right": args.right, "gt": args.gt, "method": args.method,
                "num_disparities": args.num_disparities, "block_size": args.block_size,
                "units": "rmse, mae, sqrel in px; bad_1px, bad_2px, coverage fractions", "metrics": m,
            }, indent=2))
    return 0


def _cmd_reconstruct(args: argparse.Namespace) -> int:
    from rosebot.vision.camera import load_camera_json
    from rosebot.vision.pipeline import run_pipeline

    out = check_output_dir(args.out, "--out")
    _check_input_file(args.model, "--model")
    camera, _ = load_camera_json(args.camera)
    res = run_pipeline(_read(args.left, "--left"), _read(args.right, "--right"), camera, model=args.model,
                       method=args.method, refine=not args.no_refine, smooth_px=args.smooth_px,
                       to_axis=not args.surface)
    rec = res.reconstruction
    rec.save_json(out / "reconstruction.json")
    rec.save_ply(out / "reconstruction.ply")
    if args.masks:
        cv2.imwrite(str(out / "mask.png"), res.mask_fused.astype(np.uint8) * 255)
        cv2.imwrite(str(out / "skeleton.png"), res.skeleton.astype(np.uint8) * 255)
        np.save(out / "disparity.npy", res.disparity_filled.astype(np.float32))
    status = rec.reason if rec.is_empty else f"{len(rec.branches)} branches, {rec.n_points} points"
    times = ", ".join(f"{k} {v:.1f}" for k, v in res.timings_ms.items())
    print(f"{out}/reconstruction.json, .ply: {status} (ms: {times})")
    return 0


def _check_train_outputs(args: argparse.Namespace) -> None:
    """Return None if the model, its training record and the checkpoint can be written; raise SimError otherwise."""
    out = check_output_file(args.out, "--out", (".pt",))
    record = out.with_suffix(".json")
    if record.is_dir():
        raise SimError(f"--out {args.out!r}: its training record {str(record)!r} is a folder")
    ckpt = Path(args.checkpoint) if args.checkpoint else out.with_suffix(".ckpt")
    check_output_file(ckpt, "--checkpoint")
    if ckpt.resolve() in (out.resolve(), record.resolve()):
        raise SimError(f"--checkpoint {str(ckpt)!r} must differ from the model {str(out)!r} and its record "
                       f"{str(record)!r}")
    if args.resume and not ckpt.is_file():
        raise SimError(f"--resume: checkpoint {str(ckpt)!r} does not exist")
    _check_input_file(args.init, "--init")


def _cmd_train(args: argparse.Namespace) -> int:
    from rosebot.vision.segmentation import SegConfig
    from rosebot.vision.train import TrainConfig, train

    w, h = args.input_size
    cw, ch = args.crop
    model = SegConfig(arch=args.arch, input_width=w, input_height=h, layers=args.layers, filters=args.filters,
                      kernel=args.kernel, dropout=args.dropout, threshold=args.threshold)
    cfg = TrainConfig(data=args.data, out=args.out, model=model, crop_width=cw, crop_height=ch,
                      batch_size=args.batch_size, max_epochs=args.max_epochs, patience=args.patience,
                      fold=args.fold, seed=args.seed, threads=args.threads, max_minutes=args.max_minutes,
                      augment=not args.no_augment, checkpoint=args.checkpoint, resume=args.resume, limit=args.limit,
                      optimizer=args.optimizer, lr=args.lr, rho=args.rho, eps=args.eps,
                      crop_on_branch=args.crop_on_branch, init=args.init, loss=args.loss,
                      bf16=_train_bf16(args.precision))
    _check_train_outputs(args)
    _check_folds(args.data, args.fold)
    rec = train(cfg, command=args.command_line, progress=not args.quiet)
    v = rec["validation"]
    print(f"{args.out}: {rec['epochs']} epochs ({rec['stopped']}), {rec['train_minutes']} min; "
          f"validation F1 {v.get('f1', float('nan')):.4f} at threshold {v['threshold']}")
    return 0


def _train_bf16(precision: str) -> bool:
    """Return whether training autocasts to bf16 for ``--precision`` (auto: where the CPU runs it natively)."""
    if precision == "auto":
        from rosebot.vision.segmentation import bf16_supported

        return bf16_supported()
    return precision == "bf16"


def _cmd_eval(args: argparse.Namespace) -> int:
    from rosebot.vision.evaluate import evaluate, format_tables, write_json
    from rosebot.vision.segmentation import DEFAULT_UNET_PATH

    check_output_file(args.json, "--json")
    if args.figures is not None:
        check_output_dir(args.figures, "--figures")
    _check_input_file(args.model, "--model")
    _check_input_file(args.unet, "--unet")
    _check_folds([args.data], args.fold)
    unet = args.unet
    if unet is None and DEFAULT_UNET_PATH.is_file():
        unet = str(DEFAULT_UNET_PATH)
    from rosebot.control.cutter import load_cutter_geometry

    result = evaluate(args.data, model=args.model, unet=unet, fold=args.fold, figures=args.figures, limit=args.limit,
                      progress=not args.quiet, jaw_opening_m=load_cutter_geometry().jaw_opening_m)
    print(format_tables(result))
    write_json(result, args.json)
    print(f"wrote {args.json}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``vision`` command group to ``subparsers`` and return its parser."""
    p = subparsers.add_parser("vision", help="stereo vision pipeline: segment, disparity, reconstruct, train, eval",
                              description="The paper's vision pipeline (segmentation, disparity, fusion, skeleton, "
                                          "branches, 3D reconstruction) on your images or a rosebot dataset.")
    sub = p.add_subparsers(dest="vision_command", metavar="VISION_COMMAND")
    sub.required = True

    s = sub.add_parser("segment", help="segment the branches of one RGB image into a PNG mask")
    s.add_argument("image", help="RGB colour image (PNG/JPEG), e.g. the left image; a grey (one-channel) file is "
                   "refused")
    s.add_argument("--model", default=None, help="segmentation model .pt (default: the shipped FCSN)")
    s.add_argument("--threshold", type=_threshold, default=None,
                   help="selectional threshold δ in (0, 1) (default: the model's)")
    s.add_argument("--out", required=True, help="output mask .png (0/255; lossless, so PNG only)")
    s.set_defaults(func=_cmd_segment)

    d = sub.add_parser("disparity", help="disparity of a rectified pair as float32 .npy (px, NaN where unknown)")
    d.add_argument("--left", required=True, help="left image (colour or grey: matching uses grey)")
    d.add_argument("--right", required=True, help="right image, same size")
    d.add_argument("--method", choices=("bm", "sgbm"), default="bm")
    d.add_argument("--num-disparities", type=positive_int, default=64,
                   help="a multiple of 16 (default 64, the paper's; rosebot's wrist camera, f = 600 px, needs 128 "
                        "to see its jaws: CameraModel.num_disparities)")
    d.add_argument("--block-size", type=positive_int, default=None,
                   help="odd window (px): default 15 for bm, 5 for sgbm")
    d.add_argument("--out", required=True, help="output file, must end in .npy (float32 px, NaN unknown)")
    d.add_argument("--gt", default=None, help="ground-truth disparity to compare with: .npy (px, NaN unknown), "
                   ".pfm (Middlebury) or 16-bit .png (KITTI)")
    d.add_argument("--json", default=None, help="with --gt: write the comparison (RMSE, bad-pixel rates) here")
    d.set_defaults(func=_cmd_disparity)

    r = sub.add_parser("reconstruct", help="3D branches of a rectified pair: reconstruction.json and .ply")
    r.add_argument("--left", required=True, help="left RGB colour image (a grey file is refused)")
    r.add_argument("--right", required=True, help="right RGB colour image, same size")
    r.add_argument("--camera", required=True, help="camera.json as written by `rosebot render`, for this image size")
    r.add_argument("--model", default=None, help="segmentation model .pt (default: the shipped FCSN)")
    r.add_argument("--method", choices=("bm", "sgbm"), default="bm")
    r.add_argument("--smooth-px", type=_smooth_px, default=0,
                   help="median of disparity along each branch, ± px (0..50; 0: none)")
    r.add_argument("--no-refine", action="store_true", help="keep BM's disparity (no segmentation-masked matching)")
    r.add_argument("--surface", action="store_true", help="keep the seen surface points (do not move them onto the "
                   "branch axis by half the branch width)")
    r.add_argument("--masks", action="store_true", help="also write mask.png, skeleton.png and disparity.npy")
    r.add_argument("--out", required=True, help="output folder (created if missing)")
    r.set_defaults(func=_cmd_reconstruct)

    t = sub.add_parser("train", help="train a segmentation network on a rosebot dataset")
    t.add_argument("--data", required=True, nargs="+", metavar="DIR",
                   help="dataset folder(s) made by `rosebot dataset make` (several are pooled)")
    t.add_argument("--out", required=True,
                   help="output model, must end in .pt (a .json training record is written beside it)")
    t.add_argument("--arch", choices=("fcsn", "unet"), default="fcsn")
    t.add_argument("--input-size", type=_size, default=(480, 320), help="network input WxH (px)")
    t.add_argument("--crop", type=_size, default=(256, 160), help="training crop WxH (px) at the input scale")
    t.add_argument("--crop-on-branch", type=_probability, default=0.5,
                   help="probability that a training crop is centred near a branch pixel")
    t.add_argument("--layers", type=positive_int, default=4, help="encoder (= decoder) layers, 1..8")
    t.add_argument("--filters", type=positive_int, default=32)
    t.add_argument("--kernel", type=positive_int, default=3, help="odd convolution size (px)")
    t.add_argument("--dropout", type=_dropout, default=0.5, help="dropout probability in [0, 1)")
    t.add_argument("--threshold", type=_threshold, default=0.3, help="δ in (0, 1) used when there is no validation "
                   "split")
    t.add_argument("--batch-size", type=positive_int, default=8)
    t.add_argument("--optimizer", choices=("adadelta", "adam"), default="adadelta")
    t.add_argument("--loss", choices=("bce", "bce+tversky+cldice"), default="bce",  # vision.losses.LOSSES
                   help="training loss: BCE, or BCE + Tversky + soft clDice (centreline Dice) for thin branches")
    t.add_argument("--lr", type=positive_float, default=1.0, help="learning rate > 0 (Adadelta: 1.0; Adam: ~1e-3)")
    t.add_argument("--rho", type=_rho, default=0.9, help="Adadelta decay of the squared-gradient averages, (0, 1]")
    t.add_argument("--eps", type=positive_float, default=1e-6, help="optimizer epsilon > 0")
    t.add_argument("--max-epochs", type=positive_int, default=300)
    t.add_argument("--patience", type=positive_int, default=15, help="early stopping: epochs without improvement")
    t.add_argument("--max-minutes", type=positive_float, default=None, help="stop after this much training time")
    t.add_argument("--fold", type=int, default=None,
                   help="hold this fold out of training (one of the dataset manifest's folds)")
    t.add_argument("--seed", type=seed, default=0)
    t.add_argument("--threads", type=positive_int, default=2, help="torch threads during training (>= 1)")
    t.add_argument("--limit", type=positive_int, default=None, help="use only the first N samples (N >= 1)")
    t.add_argument("--no-augment", action="store_true")
    t.add_argument("--checkpoint", default=None, help="checkpoint file (default: OUT with .ckpt)")
    t.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    t.add_argument("--init", default=None,
                   help="start from the weights of this saved model (same architecture, or a shallower FCSN to "
                        "deepen): fine-tuning")
    t.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                   help="bf16 autocast in training (auto: where the CPU has native bf16, AVX512-BF16 or AMX)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)

    e = sub.add_parser("eval", help="the paper's Tables 3-6 on a rosebot dataset, as text and JSON")
    e.add_argument("--data", required=True)
    e.add_argument("--model", default=None, help="FCSN model .pt (default: the shipped one)")
    e.add_argument("--unet", default=None, help="U-Net baseline .pt (default: assets/models/unet.pt if present)")
    e.add_argument("--fold", type=int, default=None,
                   help="evaluate only this fold, one of the dataset manifest's folds (default: all samples)")
    e.add_argument("--limit", type=positive_int, default=None, help="evaluate only the first N samples (N >= 1)")
    e.add_argument("--json", required=True, help="output JSON file")
    e.add_argument("--figures", default=None, help="folder for one picture per sample (created if missing)")
    e.add_argument("--quiet", action="store_true")
    e.set_defaults(func=_cmd_eval)
    return p


if __name__ == "__main__":
    import sys

    from rosebot.sim.cli import main

    sys.exit(main(["vision", *sys.argv[1:]]))
