"""Training losses for thin structures: BCE, Tversky and soft clDice (centreline Dice).

Soft clDice follows Shit et al., "clDice — a novel topology-preserving loss function for tubular structure
segmentation" (CVPR 2021): a differentiable skeleton from iterated min/max pooling, then the harmonic mean
of topology precision (predicted skeleton inside the true mask) and topology sensitivity (true skeleton
inside the predicted mask). A branch a few pixels wide weighs as much in it as a thick cane, where in BCE
or Dice it weighs by its area.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from rosebot.vision.errors import check_choice

__all__ = ["LOSSES", "segmentation_loss", "soft_cldice_loss", "soft_skeleton", "tversky_loss"]

LOSSES = ("bce", "bce+tversky+cldice")
"""The training losses ``segmentation_loss`` knows (``TrainConfig.loss``)."""

TVERSKY_ALPHA = 0.3
"""Weight of false positives in the Tversky index (false negatives weigh 1 - alpha): misses cost more."""

SKELETON_ITERATIONS = 8
"""Soft-skeleton erosions: enough for branches up to about 16 px wide at the network input."""

_SMOOTH = 1.0


def _soft_erode(x: torch.Tensor) -> torch.Tensor:
    p1 = -F.max_pool2d(-x, (3, 1), 1, (1, 0))
    p2 = -F.max_pool2d(-x, (1, 3), 1, (0, 1))
    return torch.minimum(p1, p2)


def _soft_dilate(x: torch.Tensor) -> torch.Tensor:
    return F.max_pool2d(x, 3, 1, 1)


def soft_skeleton(x: torch.Tensor, iterations: int = SKELETON_ITERATIONS) -> torch.Tensor:
    """Return the soft skeleton of probabilities ``x`` (N, 1, H, W), values in [0, 1], same shape."""
    skel = F.relu(x - _soft_dilate(_soft_erode(x)))
    for _ in range(iterations):
        x = _soft_erode(x)
        delta = F.relu(x - _soft_dilate(_soft_erode(x)))
        skel = skel + F.relu(delta - skel * delta)
    return skel


def soft_cldice_loss(prob: torch.Tensor, target: torch.Tensor, iterations: int = SKELETON_ITERATIONS) -> torch.Tensor:
    """Return 1 - soft clDice of probabilities ``prob`` against the 0/1 mask ``target`` (both (N, 1, H, W))."""
    sp, st = soft_skeleton(prob, iterations), soft_skeleton(target, iterations)
    tprec = ((sp * target).sum() + _SMOOTH) / (sp.sum() + _SMOOTH)
    tsens = ((st * prob).sum() + _SMOOTH) / (st.sum() + _SMOOTH)
    return 1.0 - 2.0 * tprec * tsens / (tprec + tsens)


def tversky_loss(prob: torch.Tensor, target: torch.Tensor, alpha: float = TVERSKY_ALPHA) -> torch.Tensor:
    """Return 1 - the Tversky index of ``prob`` against ``target`` (false positives weigh alpha, misses 1 - alpha)."""
    tp = (prob * target).sum()
    fp = (prob * (1.0 - target)).sum()
    fn = ((1.0 - prob) * target).sum()
    return 1.0 - (tp + _SMOOTH) / (tp + alpha * fp + (1.0 - alpha) * fn + _SMOOTH)


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor, kind: str = "bce") -> torch.Tensor:
    """Return the training loss ``kind`` (one of ``LOSSES``) of ``logits`` against the 0/1 mask ``target``.

    ``"bce"`` is the mean binary cross-entropy per pixel; ``"bce+tversky+cldice"`` adds the Tversky loss and
    the soft clDice loss, each with weight 1/2 (both are in [0, 1]).
    """
    check_choice("loss", kind, LOSSES)
    logits = logits.float()
    bce = F.binary_cross_entropy_with_logits(logits, target)
    if kind == "bce":
        return bce
    prob = torch.sigmoid(logits)
    return bce + 0.5 * tversky_loss(prob, target) + 0.5 * soft_cldice_loss(prob, target)
