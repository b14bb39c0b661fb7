"""Training of the segmentation networks (paper section 3.1): BCE, Adadelta, mini-batch 8, early stopping.

(Adam is an option: on this project's 2-core budget it converges in minutes where Adadelta needs hours.)

The training images (left images of a ``rosebot dataset make`` dataset, all folds but the held-out one)
are resized to the network input size and HSV-equalised once. Each step draws a mini-batch, applies the
paper's augmentations (horizontal flip, ±10 % shifts, ±10 % zoom, ±5° rotation; each with probability
1/2), normalises, and trains on a crop at the input size's scale, most often around branch pixels (a fully
convolutional network: a crop costs less and sees the same pixel scale as inference). One epoch is one pass over the
training images. A validation split (``val_fraction`` of the plants) gives the early-stopping loss and,
at the end, the threshold δ that maximises its F1 (the paper learns δ in training).

Checkpoints (every epoch) hold the network, optimiser, best weights and counters; ``resume=True`` goes on
from one. ``init`` starts from the weights (and normaliser) of a saved model of the same architecture
instead of random weights: a fine-tuning stage, e.g. with a lower learning rate (an FCSN may also grow
deeper from a shallower one, see :func:`deepen_fcsn`). Randomness comes from ``seed`` only: numpy
Generators per epoch, a torch Generator for the initial weights, and dropout under a forked, seeded torch
RNG (the global RNG is left as it was).
"""

from __future__ import annotations

import itertools
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from rosebot.vision.dataset_io import check_fold, load_manifest, read_rgb
from rosebot.vision.errors import VisionError, check_choice
from rosebot.vision.losses import LOSSES, segmentation_loss
from rosebot.vision.metrics import pixel_metrics
from rosebot.vision.preprocess import Normalizer, equalize_hsv, resize_rgb
from rosebot.vision.segmentation import FCSN, SegConfig, Segmenter, build_network, init_weights, load_segmenter

__all__ = ["TrainConfig", "augment", "deepen_fcsn", "load_training_images", "train"]


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (sizes in px, time in minutes).

    ``data`` is one dataset folder or several (their samples are pooled; plants are told apart per dataset).
    """

    data: str | tuple[str, ...]
    out: str
    model: SegConfig = field(default_factory=SegConfig)
    crop_width: int = 256
    crop_height: int = 160
    batch_size: int = 8
    max_epochs: int = 300
    patience: int = 15
    val_fraction: float = 0.1
    fold: int | None = None
    seed: int = 0
    threads: int = 2
    max_minutes: float | None = None
    augment: bool = True
    crop_on_branch: float = 0.5
    bf16: bool = True
    optimizer: str = "adadelta"
    lr: float = 1.0
    rho: float = 0.9
    eps: float = 1e-6
    checkpoint: str | None = None
    resume: bool = False
    limit: int | None = None
    init: str | None = None
    loss: str = "bce"

    def __post_init__(self) -> None:
        if not isinstance(self.data, str):
            roots = tuple(str(d) for d in self.data)
            if not roots:
                raise VisionError("data must name at least one dataset folder")
            if len(set(roots)) != len(roots):
                raise VisionError(f"data names a dataset twice: {list(roots)}")
            # One folder is kept as a plain string, as configurations (and checkpoints) always had it.
            object.__setattr__(self, "data", roots[0] if len(roots) == 1 else roots)
        step = 2**self.model.layers
        for name in ("crop_width", "crop_height"):
            v = getattr(self, name)
            if v <= 0 or v % step:
                raise VisionError(f"{name}={v} must be a positive multiple of 2**layers={step}")
        if self.crop_width > self.model.input_width or self.crop_height > self.model.input_height:
            raise VisionError("the crop must fit in the network input size")
        if self.batch_size < 1 or self.max_epochs < 1 or self.patience < 1:
            raise VisionError("batch_size, max_epochs and patience must be >= 1")
        check_choice("optimizer", self.optimizer, ("adadelta", "adam"))
        check_choice("loss", self.loss, LOSSES)
        if not (0.0 <= self.val_fraction < 1.0):
            raise VisionError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        for name in ("lr", "eps"):
            if not _finite_positive(getattr(self, name)):
                raise VisionError(f"{name} must be a finite number > 0, got {getattr(self, name)!r}")
        if not (_real(self.rho) and 0.0 < self.rho <= 1.0):
            raise VisionError(f"rho must be in (0, 1], got {self.rho!r}")
        if not (_real(self.crop_on_branch) and 0.0 <= self.crop_on_branch <= 1.0):
            raise VisionError(f"crop_on_branch must be a probability in [0, 1], got {self.crop_on_branch!r}")
        if self.max_minutes is not None and not _finite_positive(self.max_minutes):
            raise VisionError(f"max_minutes must be a finite number > 0 (or None: no time budget), got "
                              f"{self.max_minutes!r}")
        # (model.dropout in [0, 1) is SegConfig's own check.) The fold is checked against the dataset in train().
        for name, low, optional in (("threads", 1, False), ("seed", 0, False), ("limit", 1, True),
                                    ("fold", None, True)):
            v = getattr(self, name)
            if v is None and optional:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or (low is not None and v < low):
                what = "an integer" + (f" >= {low}" if low is not None else "") + (" (or None)" if optional else "")
                raise VisionError(f"{name} must be {what}, got {v!r}")

    @property
    def datasets(self) -> tuple[str, ...]:
        """Return the dataset folders trained on, in the order given."""
        return (self.data,) if isinstance(self.data, str) else self.data

    @property
    def checkpoint_path(self) -> Path:
        """Return the checkpoint file (default: the model path with ``.ckpt``)."""
        return Path(self.checkpoint) if self.checkpoint else Path(self.out).with_suffix(".ckpt")


def _real(v: object) -> bool:
    """Return True when ``v`` is a real number (not a bool)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _finite_positive(v: object) -> bool:
    """Return True when ``v`` is a real number, finite and > 0."""
    return _real(v) and 0 < v < math.inf


def load_training_images(root: str | Path, entries: list[dict], width: int, height: int):
    """Return (images (N, h, w, 3) uint8, masks (N, h, w) bool) of the samples, resized to ``width`` x ``height``."""
    root = Path(root)
    imgs, masks = [], []
    for e in entries:
        files = e["files"]
        rgb = read_rgb(root / files["left"])
        m = cv2.imread(str(root / files["mask"]), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise VisionError(f"sample {e['id']}: could not read {files['mask']!r}")
        imgs.append(resize_rgb(rgb, width, height))
        m = cv2.resize((m > 0).astype(np.float32), (width, height), interpolation=cv2.INTER_AREA)
        masks.append(m > 0.5)
    return np.stack(imgs), np.stack(masks)


def _load_pooled(roots: list[Path], entries: list[dict], width: int, height: int):
    """Return load_training_images of entries that may come from several datasets (``_dataset`` index)."""
    if len(roots) == 1:
        return load_training_images(roots[0], entries, width, height)
    parts = [load_training_images(roots[i], list(group), width, height)
             for i, group in itertools.groupby(entries, key=lambda e: e["_dataset"])]
    if not parts:
        return np.zeros((0, height, width, 3), np.uint8), np.zeros((0, height, width), bool)
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def augment(img: np.ndarray, mask: np.ndarray, rng: np.random.Generator, out_w: int, out_h: int,
            enabled: bool = True, on_branch: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Return a randomly flipped, shifted, zoomed, rotated and cropped (out_h, out_w) copy of image and mask.

    With probability ``on_branch`` the crop is centred near a random branch pixel (plants can fill a
    small part of the view), else anywhere.
    """
    h, w = mask.shape
    half = 0.5
    flip = enabled and rng.random() < half
    angle = rng.uniform(-5, 5) if enabled and rng.random() < half else 0.0
    zoom = 1.0 + (rng.uniform(-0.1, 0.1) if enabled and rng.random() < half else 0.0)
    if enabled and rng.random() < half:
        shift = rng.uniform(-0.1, 0.1, size=2) * np.array([w, h])
    else:
        shift = np.zeros(2)
    # Centre of the crop in the source image, then rotation/zoom about it.
    cx = rng.uniform(out_w / 2, w - out_w / 2)
    cy = rng.uniform(out_h / 2, h - out_h / 2)
    if enabled and rng.random() < on_branch:
        vs, us = np.nonzero(mask)
        if vs.size:
            k = int(rng.integers(vs.size))
            cx = float(np.clip(us[k] + rng.uniform(-out_w / 3, out_w / 3), out_w / 2, w - out_w / 2))
            cy = float(np.clip(vs[k] + rng.uniform(-out_h / 3, out_h / 3), out_h / 2, h - out_h / 2))
    cx, cy = cx + shift[0], cy + shift[1]
    a = cv2.getRotationMatrix2D((float(cx), float(cy)), float(angle), float(zoom))
    a[:, 2] += np.array([out_w / 2 - cx, out_h / 2 - cy])
    src = img[:, ::-1] if flip else img
    msk = mask[:, ::-1] if flip else mask
    o_img = cv2.warpAffine(np.ascontiguousarray(src), a, (out_w, out_h), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
    o_msk = cv2.warpAffine(np.ascontiguousarray(msk).astype(np.uint8), a, (out_w, out_h), flags=cv2.INTER_NEAREST,
                           borderMode=cv2.BORDER_REFLECT)
    return o_img, o_msk.astype(bool)


def _plant_key(e: dict) -> tuple:
    key = (e.get("env"), e.get("plant"), e.get("plant_seed"))
    return key if "_dataset" not in e else (e["_dataset"], *key)


def _split(entries: list[dict], fold: int | None, val_fraction: float, seed: int):
    train = [e for e in entries if fold is None or int(e["fold"]) != fold]
    if not train:
        raise VisionError(f"no training samples left after holding out fold {fold}")
    # Validation by plant so that views of one plant do not leak between the two sets.
    plants = sorted({_plant_key(e) for e in train}, key=str)
    rng = np.random.default_rng([seed, 7])
    n_val = int(round(val_fraction * len(plants)))
    if val_fraction > 0 and len(plants) > 1:
        n_val = max(1, min(n_val, len(plants) - 1))
    chosen = {plants[i] for i in rng.permutation(len(plants))[:n_val]}
    val = [e for e in train if _plant_key(e) in chosen]
    train = [e for e in train if _plant_key(e) not in chosen]
    if not train:
        raise VisionError("the validation split took every training plant; lower val_fraction")
    return train, val


def _to_tensor(batch: list[np.ndarray], norm: Normalizer) -> torch.Tensor:
    x = np.stack([norm.apply(b) for b in batch])
    return torch.from_numpy(x).permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)


def _validate(net, imgs_eq, masks, norm, bf16, loss: str = "bce") -> tuple[float, np.ndarray]:
    """Return the validation loss (``loss``, per pixel for BCE, per image otherwise) and the probabilities."""
    net.eval()
    losses, probs = [], []
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        for i in range(0, len(imgs_eq), 4):
            x = _to_tensor(list(imgs_eq[i : i + 4]), norm)
            y = torch.from_numpy(masks[i : i + 4].astype(np.float32))[:, None]
            logits = net(x).float()
            if loss == "bce":
                losses.append(float(F.binary_cross_entropy_with_logits(logits, y, reduction="sum")))
            else:
                losses.append(sum(float(segmentation_loss(logits[j : j + 1], y[j : j + 1], loss))
                                  for j in range(len(y))))
            probs.append(torch.sigmoid(logits)[:, 0].numpy())
    net.train()
    total = masks.size if loss == "bce" else len(masks)
    return sum(losses) / total, np.concatenate(probs)


def _best_threshold(probs: np.ndarray, masks: np.ndarray, default: float) -> tuple[float, float]:
    probs, masks = probs.reshape(-1, probs.shape[-1]), masks.reshape(-1, masks.shape[-1])
    best_t, best_f1 = default, -1.0
    for t in np.round(np.arange(0.1, 0.91, 0.05), 2):
        f1 = pixel_metrics(probs > t, masks)["f1"]
        if f1 > best_f1 + 1e-9:
            best_t, best_f1 = float(t), f1
    return best_t, best_f1


@dataclass
class _Data:
    """What a training run trains and validates on (images HSV-equalised at the network input size)."""

    roots: list[Path]
    manifests: list[dict]
    train_e: list[dict]
    val_e: list[dict]
    imgs_eq: np.ndarray
    masks: np.ndarray
    v_eq: np.ndarray | None
    v_masks: np.ndarray | None
    norm: Normalizer
    init_seg: Segmenter | None


@dataclass
class _Run:
    """The counters of a training run (checkpointed as ``state``) and the best weights so far."""

    state: dict
    best_state: dict


def train(cfg: TrainConfig, command: str | None = None, progress: bool = True) -> dict:
    """Train a network as ``cfg`` says, write the best weights to ``cfg.out`` and a JSON record beside it.

    Returns the training record (config, data, per-epoch history, validation metrics). The dataset, the
    held-out fold, the ``init`` model and (with ``resume``) the checkpoint are checked before any image is
    loaded. torch runs on ``cfg.threads`` threads meanwhile; the caller's thread count is restored on exit.
    """
    t_start = time.time()
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        saved = _read_checkpoint(cfg) if cfg.resume else None
        data = _load_data(cfg)
        net, opt = _build(cfg, data.init_seg)
        run = _resume(net, opt, saved)
        stopped = _fit(cfg, net, opt, data, run, progress)
        return _finish(cfg, net, data, run, stopped, command, t_start)
    finally:
        torch.set_num_threads(previous_threads)


def _read_checkpoint(cfg: TrainConfig) -> dict:
    """Return the checkpoint to resume from, after checking it exists and was written by this configuration."""
    ckpt = cfg.checkpoint_path
    if not ckpt.is_file():
        raise VisionError(f"resume=True but checkpoint {str(ckpt)!r} does not exist")
    saved = torch.load(str(ckpt), map_location="cpu", weights_only=True)
    # bf16 is how this machine computes, not what is trained: a run may resume on a CPU without it.
    mine, theirs = _config_dict(cfg, exclude_resume=True), json.loads(saved["config"])
    mine.pop("bf16", None)
    theirs.pop("bf16", None)
    if mine != theirs:
        raise VisionError(f"checkpoint {str(ckpt)!r} was written by a different training configuration")
    return saved


def _load_data(cfg: TrainConfig) -> _Data:
    """Return the training and validation images of ``cfg`` (resized, equalised), its normaliser and init model."""
    roots = [Path(d) for d in cfg.datasets]
    manifests = [load_manifest(r) for r in roots]
    check_fold(cfg.fold, manifests, "fold")
    if len(roots) == 1:
        entries = manifests[0].get("samples", [])
    else:  # each entry remembers its dataset (plant numbers and seeds may repeat between datasets)
        entries = [{**e, "_dataset": i} for i, m in enumerate(manifests) for e in m.get("samples", [])]
    if cfg.limit is not None:
        entries = entries[: cfg.limit]
    train_e, val_e = _split(entries, cfg.fold, cfg.val_fraction, cfg.seed)
    mc = cfg.model
    init_seg = _load_init(cfg.init, mc) if cfg.init else None
    imgs, masks = _load_pooled(roots, train_e, mc.input_width, mc.input_height)
    eq = (lambda im: equalize_hsv(im)) if mc.equalize == "hsv" else (lambda im: im)
    imgs_eq = np.stack([eq(im) for im in imgs])
    del imgs
    # A fine-tuned network keeps the normalisation its weights were trained with.
    norm = init_seg.normalizer if init_seg is not None else Normalizer.fit(imgs_eq)
    v_eq = v_masks = None
    if val_e:
        v_imgs, v_masks = _load_pooled(roots, val_e, mc.input_width, mc.input_height)
        v_eq = np.stack([eq(im) for im in v_imgs])
    return _Data(roots=roots, manifests=manifests, train_e=train_e, val_e=val_e, imgs_eq=imgs_eq, masks=masks,
                 v_eq=v_eq, v_masks=v_masks, norm=norm, init_seg=init_seg)


def _build(cfg: TrainConfig, init_seg: Segmenter | None) -> tuple[torch.nn.Module, torch.optim.Optimizer]:
    """Return (network with seeded or ``init`` weights, channels-last; its optimiser)."""
    mc = cfg.model
    gen = torch.Generator().manual_seed(cfg.seed)
    net = build_network(mc)
    init_weights(net, gen)
    if init_seg is not None:
        if init_seg.config.layers == mc.layers:
            net.load_state_dict(init_seg.net.state_dict())
        else:
            deepen_fcsn(init_seg.net, net)
    net = net.to(memory_format=torch.channels_last)
    if cfg.optimizer == "adadelta":
        opt = torch.optim.Adadelta(net.parameters(), lr=cfg.lr, rho=cfg.rho, eps=cfg.eps)
    else:
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, eps=cfg.eps)
    return net, opt


def _resume(net: torch.nn.Module, opt: torch.optim.Optimizer, saved: dict | None) -> _Run:
    """Return the run's counters and best weights: fresh ones, or those of ``saved`` (loaded into net and opt)."""
    if saved is None:
        state = {"epoch": 0, "best_loss": math.inf, "bad_epochs": 0, "history": [], "elapsed_s": 0.0}
        return _Run(state=state, best_state={k: v.clone() for k, v in net.state_dict().items()})
    net.load_state_dict(saved["net"])
    opt.load_state_dict(saved["opt"])
    return _Run(state=json.loads(saved["state"]), best_state=saved["best"])


def _fit(cfg: TrainConfig, net: torch.nn.Module, opt: torch.optim.Optimizer, data: _Data, run: _Run,
         progress: bool) -> str:
    """Return why training stopped, after training epochs (each one checkpointed) until a stopping rule holds."""
    stopped = "max_epochs"
    net.train()
    while run.state["epoch"] < cfg.max_epochs:
        t0 = time.time()
        train_loss = _epoch(cfg, net, opt, data, run.state["epoch"], progress)
        _end_epoch(cfg, net, opt, data, run, train_loss, t0, progress)
        if run.state["bad_epochs"] >= cfg.patience:
            stopped = f"early stopping: no validation improvement in {cfg.patience} epochs"
            break
        if cfg.max_minutes is not None and run.state["elapsed_s"] / 60.0 >= cfg.max_minutes:
            stopped = f"time budget of {cfg.max_minutes} min reached"
            break
    return stopped


def _epoch(cfg: TrainConfig, net: torch.nn.Module, opt: torch.optim.Optimizer, data: _Data, epoch: int,
           progress: bool) -> float:
    """Return the mean training loss (``cfg.loss``) of one pass over the training images (epoch ``epoch``, from 0)."""
    steps = max(1, len(data.imgs_eq) // cfg.batch_size)
    rng = np.random.default_rng([cfg.seed, epoch])
    order = rng.permutation(len(data.imgs_eq))
    total = 0.0
    bar = tqdm(range(steps), desc=f"{cfg.model.arch} epoch {epoch + 1}", disable=not progress, leave=False,
               mininterval=2.0, file=sys.stderr)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed * 100003 + epoch)  # dropout masks; restored on exit
        for s in bar:
            idx = order[s * cfg.batch_size : (s + 1) * cfg.batch_size]
            xb, yb = [], []
            for i in idx:
                a, m = augment(data.imgs_eq[i], data.masks[i], rng, cfg.crop_width, cfg.crop_height, cfg.augment,
                               cfg.crop_on_branch)
                xb.append(a)
                yb.append(m)
            x = _to_tensor(xb, data.norm)
            y = torch.from_numpy(np.stack(yb).astype(np.float32))[:, None]
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
                logits = net(x)
            loss = segmentation_loss(logits, y, cfg.loss)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach())
            bar.set_postfix(loss=f"{total / (s + 1):.4f}")
    bar.close()
    return total / steps


def _end_epoch(cfg: TrainConfig, net: torch.nn.Module, opt: torch.optim.Optimizer, data: _Data, run: _Run,
               train_loss: float, t0: float, progress: bool) -> None:
    """Return None; validate the epoch just trained, update the counters and best weights, write the checkpoint."""
    state = run.state
    epoch = state["epoch"]
    if data.val_e:
        val_loss, _ = _validate(net, data.v_eq, data.v_masks, data.norm, cfg.bf16, cfg.loss)
    else:
        val_loss = train_loss
    improved = val_loss < state["best_loss"] - 1e-6
    if improved:
        state["best_loss"] = val_loss
        state["bad_epochs"] = 0
        run.best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
    else:
        state["bad_epochs"] += 1
    state["epoch"] = epoch + 1
    state["elapsed_s"] += time.time() - t0
    state["history"].append({"epoch": epoch + 1, "train_loss": round(train_loss, 6), "val_loss": round(val_loss, 6),
                             "seconds": round(time.time() - t0, 2)})
    if progress:
        print(f"{cfg.model.arch} epoch {epoch + 1}: train {train_loss:.4f} val {val_loss:.4f}"
              f"{' *' if improved else ''} ({time.time() - t0:.1f} s)", file=sys.stderr, flush=True)
    ckpt = cfg.checkpoint_path
    ckpt.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"config": json.dumps(_config_dict(cfg, exclude_resume=True)), "net": net.state_dict(),
                "opt": opt.state_dict(), "best": run.best_state, "state": json.dumps(state)}, str(ckpt))


def _finish(cfg: TrainConfig, net: torch.nn.Module, data: _Data, run: _Run, stopped: str, command: str | None,
            t_start: float) -> dict:
    """Return the training record, after loading the best weights, choosing δ on validation and writing both files."""
    mc = cfg.model
    net.load_state_dict(run.best_state)
    threshold, val_scores = mc.threshold, {}
    if data.val_e:
        _, probs = _validate(net, data.v_eq, data.v_masks, data.norm, cfg.bf16)
        threshold, _ = _best_threshold(probs, data.v_masks, mc.threshold)
        w = probs.shape[-1]
        val_scores = pixel_metrics((probs > threshold).reshape(-1, w), data.v_masks.reshape(-1, w))
    final_cfg = replace(mc, threshold=threshold)
    roots, manifests, train_e, init_seg = data.roots, data.manifests, data.train_e, data.init_seg
    state = run.state
    record = {
        "format": "rosebot.training/1",
        "command": command,
        "data": {"path": str(roots[0]) if len(roots) == 1 else [str(r) for r in roots],
                 "manifest_seed": (manifests[0].get("seed") if len(roots) == 1 else [m.get("seed") for m in manifests]),
                 "held_out_fold": cfg.fold, "n_train": len(train_e), "n_val": len(data.val_e),
                 "train_envs": sorted({str(e.get("env")) for e in train_e})},
        "train_config": _config_dict(cfg, exclude_resume=False),
        "model_config": asdict(final_cfg),
        "normalizer": data.norm.to_dict(),
        "epochs": state["epoch"],
        "stopped": stopped,
        "best_val_loss": state["best_loss"],
        "validation": {"threshold": threshold, **val_scores},
        "init": None if init_seg is None else {"path": str(cfg.init), "layers": init_seg.config.layers,
                                                "training": init_seg.meta.get("training")},
        "train_minutes": round(state["elapsed_s"] / 60.0, 2),
        "wall_minutes": round((time.time() - t_start) / 60.0, 2),
        "torch": torch.__version__,
        "history": state["history"],
    }
    seg = Segmenter(net=net, config=final_cfg, normalizer=data.norm)
    out = Path(cfg.out)
    seg.save(out, training={k: record[k] for k in ("command", "data", "epochs", "stopped", "validation", "init")})
    out.with_suffix(".json").write_text(json.dumps(record, indent=1))
    return record


def deepen_fcsn(shallow: torch.nn.Module, deep: torch.nn.Module, gain: float = 0.01) -> None:
    """Return None; set ``deep`` (an FCSN with more levels) to compute nearly what the FCSN ``shallow`` computes.

    ``shallow``'s encoder levels, decoder levels and head go to the top of ``deep``; the new bottom levels
    keep their initial weights, and the batch-norm scale of each new decoder level starts at ``gain`` with
    zero shift, so what they add to the skip connection starts near zero (not at zero: ReLU passes no
    gradient there) and the deeper network starts from the shallower one's segmentation.
    """
    k, n = len(shallow.encoder), len(deep.encoder)
    if not (isinstance(shallow, FCSN) and isinstance(deep, FCSN)) or k >= n:
        raise VisionError(f"deepen_fcsn needs two FCSNs, the second with more levels; got {k} and {n} levels")
    for i in range(k):
        deep.encoder[i].load_state_dict(shallow.encoder[i].state_dict())
        deep.decoder[n - k + i].load_state_dict(shallow.decoder[i].state_dict())
    deep.head.load_state_dict(shallow.head.state_dict())
    with torch.no_grad():
        for i in range(n - k):
            bn = deep.decoder[i][1]
            bn.weight.fill_(gain)
            bn.bias.zero_()


def _load_init(path: str, model: SegConfig) -> Segmenter:
    """Return the saved Segmenter to fine-tune from: ``model``'s architecture, or a shallower FCSN to deepen."""
    seg = load_segmenter(path, precision="fp32")
    keys = ("arch", "layers", "filters", "kernel")
    got, want = {k: getattr(seg.config, k) for k in keys}, {k: getattr(model, k) for k in keys}
    if got["arch"] == want["arch"] == "fcsn" and got["layers"] < want["layers"]:
        got["layers"] = want["layers"]  # deepened by deepen_fcsn
    if got != want:
        raise VisionError(f"init model {path!r} has architecture {got}, but the training configuration asks "
                           f"for {want}")
    return seg


def _config_dict(cfg: TrainConfig, exclude_resume: bool) -> dict:
    d = asdict(cfg)
    if d["init"] is None:  # as checkpoints written before fine-tuning existed have it
        d.pop("init")
    if d["loss"] == "bce":  # as checkpoints written before the thin-structure losses existed have it
        d.pop("loss")
    if exclude_resume:
        for k in ("resume", "max_epochs", "max_minutes", "checkpoint", "out"):
            d.pop(k, None)
    return d
