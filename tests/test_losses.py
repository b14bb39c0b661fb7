"""The thin-structure training losses against shapes whose skeletons and overlaps are known exactly."""

import numpy as np
import pytest
import torch

from rosebot.vision.errors import VisionError
from rosebot.vision.losses import LOSSES, segmentation_loss, soft_cldice_loss, soft_skeleton, tversky_loss


def _bar(width: int, h: int = 40, w: int = 40, col: int = 20) -> torch.Tensor:
    m = torch.zeros(1, 1, h, w)
    m[..., 5:35, col - width // 2 : col - width // 2 + width] = 1.0
    return m


def test_soft_skeleton_of_a_binary_bar_is_thin_and_inside_it():
    bar = _bar(7)
    sk = soft_skeleton(bar)
    assert float(sk.max()) == pytest.approx(1.0)
    assert torch.all(sk[bar == 0] == 0)
    cols = torch.nonzero(sk[0, 0, 20] > 0.5).flatten().tolist()
    assert cols == [20]  # the centre column of a 7 px bar


def test_cldice_is_zero_for_the_truth_and_one_for_a_disjoint_mask():
    bar = _bar(5)
    assert float(soft_cldice_loss(bar, bar)) == pytest.approx(0.0, abs=1e-6)
    other = _bar(5, col=8)
    assert float(soft_cldice_loss(other, bar)) > 0.95


def test_cldice_weighs_a_missed_thin_branch_more_than_pixel_overlap_does():
    thick, thin = _bar(9, col=12), _bar(2, col=30)
    truth = torch.clamp(thick + thin, 0, 1)
    # Missing the thin branch loses about 18 % of the pixels but half the centreline.
    assert float(tversky_loss(thick, truth, alpha=0.5)) < 0.15
    assert float(soft_cldice_loss(thick, truth)) > 0.25


def test_tversky_weighs_misses_more_than_false_alarms():
    truth = _bar(6)
    under = _bar(4)  # misses 2 columns
    over = _bar(8)  # adds 2 columns
    assert float(tversky_loss(under, truth)) > float(tversky_loss(over, truth))


def test_segmentation_loss_kinds_and_gradients():
    torch.manual_seed(0)
    logits = torch.randn(2, 1, 32, 32, requires_grad=True)
    y = (torch.rand(2, 1, 32, 32) > 0.8).float()
    bce = segmentation_loss(logits, y, "bce")
    expected = torch.nn.functional.binary_cross_entropy_with_logits(logits.detach(), y)
    assert float(bce.detach()) == pytest.approx(float(expected))
    full = segmentation_loss(logits, y, "bce+tversky+cldice")
    assert float(full.detach()) > float(bce.detach())
    full.backward()
    assert logits.grad is not None and torch.isfinite(logits.grad).all() and float(logits.grad.abs().sum()) > 0
    assert set(LOSSES) == {"bce", "bce+tversky+cldice"}
    with pytest.raises(VisionError, match="loss"):
        segmentation_loss(logits, y, "dice")


def test_cli_offers_the_losses_the_trainer_knows():
    from rosebot.sim.cli import build_parser

    parser = build_parser()
    for kind in LOSSES:
        args = parser.parse_args(["vision", "train", "--data", "d", "--out", "m.pt", "--loss", kind])
        assert args.loss == kind


def test_cldice_metric_counts_a_missed_thin_branch_by_its_length():
    from rosebot.vision.metrics import centreline_metrics, pixel_metrics

    gt = np.zeros((60, 60), bool)
    gt[5:55, 10:22] = True  # a 12 px cane
    gt[5:55, 40:42] = True  # a 2 px twig
    thick_only = gt.copy()
    thick_only[:, 35:50] = False
    assert centreline_metrics(gt, gt)["cldice"] == pytest.approx(1.0)
    m = centreline_metrics(thick_only, gt)
    assert pixel_metrics(thick_only, gt)["f1"] > 0.9  # the twig is few pixels...
    assert m["cldice"] < 0.8 and m["skeleton_f1_d2"] < 0.8  # ...but half the centreline
    empty = np.zeros_like(gt)
    assert centreline_metrics(empty, empty) == {"cldice": 1.0, "skeleton_f1_d2": 1.0}
    assert centreline_metrics(empty, gt)["cldice"] == 0.0
