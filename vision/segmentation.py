"""Branch segmentation (paper section 3.1): the FCSN selectional auto-encoder and a U-Net baseline.

The FCSN is a fully convolutional auto-encoder: ``layers`` strided convolutions (stride 2) encode, as many
transposed convolutions decode, the encoder output of each resolution is *added* to the decoder output of
the same resolution (residual skips), every convolution is followed by batch norm, ReLU and dropout, and a
last convolution with a sigmoid gives the per-pixel branch probability; pixels above the selectional
threshold δ are branch pixels. The networks return logits; :class:`Segmenter` applies the sigmoid.

Inference accepts any image size: the (HSV-equalised, normalised) image is resized to the configured input
size, segmented, and the probability map is resized back to the image size.
"""

from __future__ import annotations

import copy
import functools
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from rosebot.assets import ASSETS_DIR
from rosebot.vision.errors import VisionError, check_choice
from rosebot.vision.preprocess import Normalizer, check_rgb, equalize_hsv, resize_rgb

__all__ = [
    "ARCHS",
    "DEFAULT_MODEL_PATH",
    "DEFAULT_UNET_PATH",
    "FCSN",
    "SegConfig",
    "Segmenter",
    "UNet",
    "build_network",
    "default_segmenter",
    "fuse_for_inference",
    "load_segmenter",
    "segment",
]

ARCHS = ("fcsn", "unet")
PRECISIONS = ("auto", "fp32", "bf16")
#: The shipped FCSN weights (see assets/models/README.md for how they were trained).
DEFAULT_MODEL_PATH = ASSETS_DIR / "models" / "fcsn.pt"
#: The U-Net baseline trained the same way (for ``rosebot vision eval``).
DEFAULT_UNET_PATH = ASSETS_DIR / "models" / "unet.pt"
_FORMAT = "rosebot.segmenter/1"


@dataclass(frozen=True)
class SegConfig:
    """Network configuration: architecture, input size (px), depth, filters, kernel, dropout and threshold δ."""

    arch: str = "fcsn"
    input_width: int = 480
    input_height: int = 320
    layers: int = 4
    filters: int = 32
    kernel: int = 3
    dropout: float = 0.5
    threshold: float = 0.3
    equalize: str = "hsv"

    def __post_init__(self) -> None:
        check_choice("arch", self.arch, ARCHS)
        check_choice("equalize", self.equalize, ("hsv", "none"))
        if not (1 <= self.layers <= 8):
            raise VisionError(f"layers must be in 1..8, got {self.layers}")
        step = 2**self.layers
        for name in ("input_width", "input_height"):
            v = getattr(self, name)
            if v <= 0 or v % step:
                raise VisionError(f"{name}={v} must be a positive multiple of 2**layers={step}")
        if self.filters < 1:
            raise VisionError(f"filters must be positive, got {self.filters}")
        if self.kernel < 1 or self.kernel % 2 == 0:
            raise VisionError(f"kernel must be a positive odd size, got {self.kernel}")
        if not (0.0 <= self.dropout < 1.0):
            raise VisionError(f"dropout must be in [0, 1), got {self.dropout}")
        if not (0.0 < self.threshold < 1.0):
            raise VisionError(f"threshold must be in (0, 1), got {self.threshold}")

    @classmethod
    def from_dict(cls, d: dict) -> SegConfig:
        """Return a SegConfig from a dict of its fields (unknown keys are an error)."""
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise VisionError(f"unknown SegConfig keys {unknown}; valid keys: {sorted(cls.__dataclass_fields__)}")
        return cls(**d)


def _block(conv: nn.Module, filters: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(conv, nn.BatchNorm2d(filters), nn.ReLU(inplace=True), nn.Dropout(dropout))


class FCSN(nn.Module):
    """The selectional auto-encoder of the paper; ``forward`` returns branch logits (N, 1, H, W)."""

    def __init__(self, config: SegConfig) -> None:
        super().__init__()
        f, k, p = config.filters, config.kernel, config.dropout
        self.encoder = nn.ModuleList(
            _block(nn.Conv2d(3 if i == 0 else f, f, k, stride=2, padding=k // 2, bias=False), f, p)
            for i in range(config.layers)
        )
        self.decoder = nn.ModuleList(
            _block(
                nn.ConvTranspose2d(f, f, k, stride=2, padding=k // 2, output_padding=1, bias=False), f, p
            )
            for _ in range(config.layers)
        )
        self.head = nn.Conv2d(f, 1, k, padding=k // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return logits (N, 1, H, W) for normalised images (N, 3, H, W), H and W multiples of 2**layers."""
        skips = []
        for enc in self.encoder:
            x = enc(x)
            skips.append(x)
        n = len(self.decoder)
        for i, dec in enumerate(self.decoder):
            x = dec(x)
            j = n - 2 - i
            if j >= 0:
                x = x + skips[j]
        return self.head(x)


def _double_conv(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    """U-Net baseline (Ronneberger et al.): max-pool encoder, concatenating skips; returns logits (N, 1, H, W).

    ``filters`` is the width of the first level and doubles at each of the ``layers`` levels; dropout is
    applied at the bottleneck as in the original network.
    """

    def __init__(self, config: SegConfig) -> None:
        super().__init__()
        f = config.filters
        widths = [f * 2**i for i in range(config.layers + 1)]
        self.down = nn.ModuleList(_double_conv(3 if i == 0 else widths[i - 1], widths[i]) for i in range(config.layers))
        self.bottom = nn.Sequential(_double_conv(widths[-2], widths[-1]), nn.Dropout(config.dropout))
        self.up = nn.ModuleList(
            nn.ConvTranspose2d(widths[i + 1], widths[i], 2, stride=2) for i in reversed(range(config.layers))
        )
        self.merge = nn.ModuleList(_double_conv(2 * widths[i], widths[i]) for i in reversed(range(config.layers)))
        self.pool = nn.MaxPool2d(2)
        self.head = nn.Conv2d(f, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return logits (N, 1, H, W) for normalised images (N, 3, H, W), H and W multiples of 2**layers."""
        skips = []
        for down in self.down:
            x = down(x)
            skips.append(x)
            x = self.pool(x)
        x = self.bottom(x)
        for up, merge, skip in zip(self.up, self.merge, reversed(skips), strict=True):
            x = merge(torch.cat([up(x), skip], dim=1))
        return self.head(x)


def build_network(config: SegConfig) -> nn.Module:
    """Return a network (FCSN or U-Net) for ``config``; the global torch RNG is left as it was.

    Its layers' default initialisation draws from a forked RNG; use :func:`init_weights` to seed them.
    """
    with torch.random.fork_rng(devices=[]):
        return FCSN(config) if config.arch == "fcsn" else UNet(config)


def init_weights(net: nn.Module, generator: torch.Generator, prior: float = 0.05) -> None:
    """Re-initialise every convolution of ``net`` (He uniform, zero bias) from ``generator``; returns None.

    The output layer starts small with its bias at the logit of ``prior`` (the expected fraction of branch
    pixels), so training does not begin with large, confident errors on the background.
    """
    for m in net.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.kaiming_uniform_(m.weight, a=0.0, nonlinearity="relu", generator=generator)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    head = getattr(net, "head", None)
    if isinstance(head, nn.Conv2d):
        with torch.no_grad():
            head.weight.mul_(0.1)
            head.bias.fill_(float(np.log(prior / (1.0 - prior))))


def fuse_for_inference(net: nn.Module) -> nn.Module:
    """Return an inference copy of ``net`` (eval mode) with each batch norm folded into the convolution before it.

    Dropout becomes the identity it is in eval mode anyway. The copy computes the same logits (to float
    rounding) with one pass over each feature map less per layer; ``net`` itself is not changed.
    """
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    fused = copy.deepcopy(net).eval()
    for mod in fused.modules():
        if not isinstance(mod, nn.Sequential):
            continue
        for i in range(len(mod)):
            cur = mod[i]
            if isinstance(cur, nn.Dropout):
                mod[i] = nn.Identity()
            elif isinstance(cur, nn.BatchNorm2d) and i > 0 and isinstance(mod[i - 1], (nn.Conv2d, nn.ConvTranspose2d)):
                mod[i - 1] = fuse_conv_bn_eval(mod[i - 1], cur, transpose=isinstance(mod[i - 1], nn.ConvTranspose2d))
                mod[i] = nn.Identity()
    return fused.to(memory_format=torch.channels_last)


def bf16_supported() -> bool:
    """Return True when this CPU runs bf16 convolutions natively (AVX512-BF16 or AMX), False otherwise."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # pragma: no cover - depends on the torch build
        return False


@dataclass
class Segmenter:
    """A trained network with its configuration and input statistics; call ``predict`` on RGB images.

    ``precision`` is ``"fp32"``, ``"bf16"`` (CPU autocast) or ``"auto"`` (bf16 where the CPU has native
    bf16 support: 3-4x faster there, fp32 elsewhere). Tensors are kept channels-last, which oneDNN runs
    2-3x faster than contiguous NCHW on CPU.
    """

    net: nn.Module
    config: SegConfig
    normalizer: Normalizer
    precision: str = "auto"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice("precision", self.precision, PRECISIONS)
        self.net.eval()
        self.net.to(memory_format=torch.channels_last)
        self._inference_net = fuse_for_inference(self.net)

    @property
    def use_bf16(self) -> bool:
        """Return True when inference runs under bf16 autocast."""
        return self.precision == "bf16" or (self.precision == "auto" and bf16_supported())

    def prepare(self, rgb: np.ndarray) -> np.ndarray:
        """Return the normalised float32 network input (h, w, 3) at the configured size for an RGB image."""
        img = resize_rgb(rgb, self.config.input_width, self.config.input_height)
        if self.config.equalize == "hsv":
            img = equalize_hsv(img)
        return self.normalizer.apply(img)

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        """Return the branch probability in [0, 1] per pixel, float32 (H, W), for an RGB uint8 image."""
        rgb = check_rgb(rgb, "rgb")
        x = torch.from_numpy(self.prepare(rgb)).permute(2, 0, 1)[None]
        x = x.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.use_bf16):
            logits = self._inference_net(x)
        prob = torch.sigmoid(logits.float())[0, 0].numpy()
        h, w = rgb.shape[:2]
        if prob.shape != (h, w):
            prob = cv2.resize(prob, (w, h), interpolation=cv2.INTER_LINEAR)
        return prob

    def probability_window(self, rgb: np.ndarray, centre_px: object, size: tuple[int, int] = (352, 256)
                           ) -> np.ndarray:
        """Return the branch probability (H, W) float32 of an RGB image computed only in a window about
        ``centre_px`` (u, v pixels; 0 outside it): the image is prepared whole (its equalisation is global), the
        network runs on ``size`` (width, height, network pixels, multiples of 2**layers) of it."""
        rgb = check_rgb(rgb, "rgb")
        ww, wh = (int(v) for v in size)
        step = 2 ** self.config.layers if self.config.arch == "fcsn" else 16
        W, H = self.config.input_width, self.config.input_height
        if ww <= 0 or wh <= 0 or ww % step or wh % step:
            raise VisionError(f"size must be positive multiples of {step} (network pixels), got {size!r}")
        ww, wh = min(ww, W), min(wh, H)
        c = np.asarray(centre_px, dtype=float).reshape(-1)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise VisionError(f"centre_px must be a finite (u, v) pixel, got {centre_px!r}")
        h, w = rgb.shape[:2]
        x = self.prepare(rgb)
        u0 = int(np.clip(round(c[0] * W / w - ww / 2), 0, W - ww))
        v0 = int(np.clip(round(c[1] * H / h - wh / 2), 0, H - wh))
        crop = np.ascontiguousarray(x[v0:v0 + wh, u0:u0 + ww])
        t = torch.from_numpy(crop).permute(2, 0, 1)[None].contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.use_bf16):
            logits = self._inference_net(t)
        prob = np.zeros((H, W), np.float32)
        prob[v0:v0 + wh, u0:u0 + ww] = torch.sigmoid(logits.float())[0, 0].numpy()
        if prob.shape != (h, w):
            prob = cv2.resize(prob, (w, h), interpolation=cv2.INTER_LINEAR)
        return prob

    def predict(self, rgb: np.ndarray, threshold: float | None = None) -> np.ndarray:
        """Return the bool branch mask (H, W) of an RGB image: probability > threshold (default δ)."""
        t = self.config.threshold if threshold is None else float(threshold)
        if not (0.0 < t < 1.0):
            raise VisionError(f"threshold must be in (0, 1), got {t}")
        return self.probability(rgb) > t

    def save(self, path: str | Path, **meta: object) -> None:
        """Write the weights, configuration, normaliser and ``meta`` to ``path`` (torch file); returns None."""
        state = {k: v.detach().cpu().contiguous() for k, v in self.net.state_dict().items()}
        payload = {
            "format": _FORMAT,
            "config": asdict(self.config),
            "normalizer": self.normalizer.to_dict(),
            "meta": json.dumps({**self.meta, **meta}),
            "state_dict": state,
        }
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        torch.save(payload, str(path))


def load_segmenter(path: str | Path, precision: str = "auto") -> Segmenter:
    """Return the Segmenter stored at ``path`` by :meth:`Segmenter.save` (weights loaded safely)."""
    p = Path(path)
    if not p.is_file():
        raise VisionError(f"model file {str(p)!r} does not exist")
    try:
        payload = torch.load(str(p), map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several unrelated types for a corrupt or foreign file
        raise VisionError(f"model file {str(p)!r} is not a rosebot segmentation model: {e}") from e
    if not isinstance(payload, dict) or payload.get("format") != _FORMAT:
        raise VisionError(f"model file {str(p)!r} is not a {_FORMAT} file")
    config = SegConfig.from_dict(payload["config"])
    net = build_network(config)
    net.load_state_dict(payload["state_dict"])
    return Segmenter(
        net=net,
        config=config,
        normalizer=Normalizer.from_dict(payload["normalizer"]),
        precision=precision,
        meta=json.loads(payload.get("meta", "{}")),
    )


@functools.lru_cache(maxsize=4)
def _cached(path: str, precision: str) -> Segmenter:
    return load_segmenter(path, precision)


def default_segmenter(precision: str = "auto") -> Segmenter:
    """Return the shipped FCSN (``assets/models/fcsn.pt``), loaded once per process."""
    if not DEFAULT_MODEL_PATH.is_file():
        raise VisionError(f"the shipped model {str(DEFAULT_MODEL_PATH)!r} is missing; train one with "
                           "`rosebot vision train` or pass model=")
    return _cached(str(DEFAULT_MODEL_PATH), precision)


def segment(rgb: np.ndarray, model: Segmenter | str | Path | None = None, threshold: float | None = None) -> np.ndarray:
    """Return the bool branch mask (H, W) of an RGB uint8 image (left camera), with the given or shipped model.

    A grey ``(H, W)`` or ``(H, W, 1)`` array is refused with a VisionError: the networks are trained on colour.
    """
    if model is None:
        seg = default_segmenter()
    elif isinstance(model, Segmenter):
        seg = model
    elif isinstance(model, (str, Path)):
        seg = _cached(str(Path(model).resolve()), "auto")
    else:
        raise VisionError(f"model must be a Segmenter, a path or None, got {type(model).__name__}")
    return seg.predict(rgb, threshold)


def with_threshold(seg: Segmenter, threshold: float) -> Segmenter:
    """Return a copy of ``seg`` sharing its network but thresholding at ``threshold``."""
    return Segmenter(net=seg.net, config=replace(seg.config, threshold=threshold), normalizer=seg.normalizer,
                     precision=seg.precision, meta=dict(seg.meta))
