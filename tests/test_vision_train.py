"""Training: augmentation geometry, a tiny run that learns, and checkpoint resume giving the same weights."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rosebot.vision.errors import VisionError
from rosebot.vision.segmentation import SegConfig, load_segmenter
from rosebot.vision.synthetic import write_dataset
from rosebot.vision.train import TrainConfig, augment, train

MODEL = SegConfig(input_width=96, input_height=64, layers=3, filters=6, kernel=3)


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("data"), n_samples=6, seed=3, width=192, height=128)


def _cfg(data, out, **kw):
    data = data if isinstance(data, list) else str(data)
    base = dict(data=data, out=str(out), model=MODEL, crop_width=64, crop_height=48, batch_size=4,
                max_epochs=4, patience=15, fold=1, seed=0, threads=1)
    return TrainConfig(**{**base, **kw})


def test_augment_keeps_image_and_mask_aligned():
    rng = np.random.default_rng(0)
    img = np.zeros((64, 96, 3), np.uint8)
    mask = np.zeros((64, 96), bool)
    mask[20:40, 30:50] = True
    img[mask] = 200
    for _ in range(20):
        a, m = augment(img, mask, rng, 64, 48)
        assert a.shape == (48, 64, 3) and m.shape == (48, 64)
        assert np.mean((a[:, :, 0] > 100) == m) > 0.97
    a, m = augment(img, mask, np.random.default_rng(1), 96, 64, enabled=False)
    assert np.array_equal(m, mask)  # no augmentation and a full-size crop: the identity


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Return the ROC-AUC of ``scores`` for bool ``labels``: the Mann-Whitney rank statistic, ties at mean ranks."""
    scores = np.asarray(scores, np.float64).ravel()
    labels = np.asarray(labels, bool).ravel()
    _, inverse, counts = np.unique(scores, return_inverse=True, return_counts=True)
    ranks = (np.cumsum(counts) - (counts - 1) / 2.0)[inverse]  # 1-based, ties share their mean rank
    n_pos = int(labels.sum())
    n_neg = labels.size - n_pos
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def test_roc_auc_matches_the_pair_count_definition():
    rng = np.random.default_rng(0)
    labels = rng.random(200) < 0.3
    scores = np.round(rng.random(200) + 0.5 * labels, 1)  # many ties
    pos, neg = scores[labels], scores[~labels]
    pairs = (pos[:, None] > neg[None]).mean() + 0.5 * (pos[:, None] == neg[None]).mean()
    assert roc_auc(scores, labels) == pytest.approx(pairs, abs=1e-12)
    assert roc_auc(labels.astype(float), labels) == 1.0 and roc_auc(np.zeros(200), labels) == 0.5


def _pixel_auc(seg, data) -> float:
    from rosebot.vision.dataset_io import load_manifest, load_sample

    probs, masks = [], []
    for e in load_manifest(data)["samples"]:
        s = load_sample(data, e)
        probs.append(seg.probability(s.left).ravel())
        masks.append(s.mask.ravel())
    return roc_auc(np.concatenate(probs), np.concatenate(masks))


@pytest.mark.parametrize("seed", [0, 1])
def test_tiny_training_learns_and_writes_a_record(tiny_data, tmp_path, seed):
    from rosebot.vision.preprocess import Normalizer
    from rosebot.vision.segmentation import Segmenter, build_network, init_weights

    # fp32 training and inference (bf16 depends on the CPU), and a criterion that holds on any CPU and thread
    # count: the pixel ROC-AUC on the training images beats the untrained network's by 0.2 or more. A ratio of
    # losses did not (it depends on a calibration 40 tiny epochs leave to thread count, seed and instruction
    # set). 8 filters: with 6, 2 of seeds 0-9 learned too little to tell (margin 0.01 and 0.13); with 8 the
    # margin was 0.25-0.55 (trained AUC 0.85-0.95, untrained 0.37-0.70) over seeds 0-29, and >= 0.32 over
    # seeds 0-9 with 2 threads and with ATen's default (no SIMD) kernels.
    model = SegConfig(**{**MODEL.__dict__, "filters": 8, "dropout": 0.0})
    cfg = _cfg(tiny_data, tmp_path / "m.pt", model=model, max_epochs=40, batch_size=2, optimizer="adam", lr=1e-2,
               val_fraction=0.0, fold=None, bf16=False, seed=seed)
    rec = train(cfg, command="test", progress=False)
    seg = load_segmenter(tmp_path / "m.pt", precision="fp32")
    net = build_network(model)
    init_weights(net, torch.Generator().manual_seed(seed))
    untrained = Segmenter(net=net, config=model, normalizer=seg.normalizer, precision="fp32")
    assert isinstance(seg.normalizer, Normalizer)
    auc_trained, auc_untrained = _pixel_auc(seg, tiny_data), _pixel_auc(untrained, tiny_data)
    assert auc_trained >= auc_untrained + 0.2, (auc_trained, auc_untrained)
    assert rec["data"]["held_out_fold"] is None and rec["data"]["n_train"] == 6
    saved = json.loads((tmp_path / "m.json").read_text())
    assert saved["command"] == "test" and saved["model_config"]["filters"] == 8
    assert 0.0 < seg.config.threshold < 1.0 and seg.meta["training"]["epochs"] == 40


def test_training_restores_the_torch_thread_count(tiny_data, tmp_path, monkeypatch):
    import rosebot.vision.train as train_module

    seen = []
    real_epoch = train_module._epoch

    def spy(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return real_epoch(*args, **kwargs)

    def boom(*args, **kwargs):
        raise RuntimeError("interrupted")

    before = torch.get_num_threads()
    try:
        for caller, ours in ((1, 2), (2, 1)):
            torch.set_num_threads(caller)
            seen.clear()
            with monkeypatch.context() as m:
                m.setattr(train_module, "_epoch", spy)
                train(_cfg(tiny_data, tmp_path / f"t{ours}.pt", max_epochs=1, threads=ours), progress=False)
            assert seen == [ours] and torch.get_num_threads() == caller
            with monkeypatch.context() as m:  # an exception in the middle of an epoch
                m.setattr(train_module, "augment", boom)
                with pytest.raises(RuntimeError, match="interrupted"):
                    train(_cfg(tiny_data, tmp_path / f"x{ours}.pt", max_epochs=1, threads=ours), progress=False)
            assert torch.get_num_threads() == caller
    finally:
        torch.set_num_threads(before)


def test_resume_continues_exactly(tiny_data, tmp_path):
    train(_cfg(tiny_data, tmp_path / "full.pt", max_epochs=4), progress=False)
    train(_cfg(tiny_data, tmp_path / "part.pt", max_epochs=2), progress=False)
    train(_cfg(tiny_data, tmp_path / "part.pt", max_epochs=4, resume=True), progress=False)
    a = load_segmenter(tmp_path / "full.pt").net.state_dict()
    b = load_segmenter(tmp_path / "part.pt").net.state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], msg=k)


def test_training_leaves_the_global_torch_rng_alone(tiny_data, tmp_path):
    torch.manual_seed(123)
    before = torch.get_rng_state().clone()
    train(_cfg(tiny_data, tmp_path / "g.pt", max_epochs=1), progress=False)
    assert torch.equal(before, torch.get_rng_state())


def test_bad_training_config(tiny_data, tmp_path):
    with pytest.raises(VisionError, match="multiple"):
        _cfg(tiny_data, tmp_path / "x.pt", crop_width=50)
    with pytest.raises(VisionError, match="checkpoint"):
        train(_cfg(tiny_data, tmp_path / "y.pt", resume=True), progress=False)
    with pytest.raises(VisionError, match="not a rosebot dataset"):
        train(_cfg(tmp_path, tmp_path / "z.pt"), progress=False)


@pytest.mark.parametrize("field, value", [
    ("lr", -1.0), ("lr", 0.0), ("lr", float("nan")), ("lr", float("inf")), ("eps", 0.0), ("eps", -1e-6),
    ("rho", 0.0), ("rho", 1.5), ("threads", 0), ("threads", 1.5), ("max_minutes", 0.0), ("max_minutes", -3.0),
    ("crop_on_branch", -0.1), ("crop_on_branch", 1.1), ("crop_on_branch", "0.5"), ("rho", None), ("limit", 0),
    ("limit", -1), ("seed", -1), ("fold", "1"),
])
def test_training_config_refuses_out_of_range_numbers(tiny_data, tmp_path, field, value):
    with pytest.raises(VisionError, match=field):
        _cfg(tiny_data, tmp_path / "x.pt", **{field: value})


def test_dropout_must_be_below_one():
    with pytest.raises(VisionError, match="dropout"):
        SegConfig(**{**MODEL.__dict__, "dropout": 1.0})


def test_fold_must_be_one_of_the_dataset_folds(tiny_data, tmp_path):
    with pytest.raises(VisionError, match=r"fold=9 is not a fold of the dataset; its folds are \[0, 1\]"):
        train(_cfg(tiny_data, tmp_path / "f.pt", fold=9), progress=False)
    assert not (tmp_path / "f.pt").exists() and not (tmp_path / "f.ckpt").exists()


def test_inputs_are_checked_before_any_image_is_loaded(tiny_data, tmp_path, monkeypatch):
    import rosebot.vision.train as train_module

    def never(*args, **kwargs):
        raise AssertionError("images loaded before the inputs were checked")

    monkeypatch.setattr(train_module, "load_training_images", never)
    with pytest.raises(VisionError, match="checkpoint .* does not exist"):
        train(_cfg(tiny_data, tmp_path / "r.pt", resume=True), progress=False)
    with pytest.raises(VisionError, match="model file .* does not exist"):
        train(_cfg(tiny_data, tmp_path / "i.pt", init=str(tmp_path / "none.pt")), progress=False)
    with pytest.raises(VisionError, match="not a fold"):
        train(_cfg(tiny_data, tmp_path / "f.pt", fold=5), progress=False)


def test_init_fine_tunes_from_a_saved_model(tiny_data, tmp_path):
    train(_cfg(tiny_data, tmp_path / "base.pt", max_epochs=3), progress=False)
    # A vanishing learning rate leaves the convolution weights where the init model had them.
    rec = train(_cfg(tiny_data, tmp_path / "ft.pt", max_epochs=1, optimizer="adam", lr=1e-12,
                     init=str(tmp_path / "base.pt")), progress=False)
    base, ft = load_segmenter(tmp_path / "base.pt"), load_segmenter(tmp_path / "ft.pt")
    for k, v in base.net.state_dict().items():
        if k.endswith("weight") and v.ndim == 4:
            torch.testing.assert_close(ft.net.state_dict()[k], v, atol=1e-6, rtol=0, msg=k)
    assert ft.normalizer.to_dict() == base.normalizer.to_dict()
    assert rec["init"]["path"] == str(tmp_path / "base.pt") and rec["init"]["training"]["epochs"] == 3
    assert ft.meta["training"]["init"]["path"] == str(tmp_path / "base.pt")


def test_init_must_match_the_architecture(tiny_data, tmp_path):
    train(_cfg(tiny_data, tmp_path / "base.pt", max_epochs=1), progress=False)
    other = SegConfig(**{**MODEL.__dict__, "filters": MODEL.filters + 2})
    with pytest.raises(VisionError, match="init model .* architecture"):
        train(_cfg(tiny_data, tmp_path / "x.pt", model=other, init=str(tmp_path / "base.pt")), progress=False)


def test_a_deepened_fcsn_starts_from_the_shallower_segmentation():
    from rosebot.vision.segmentation import FCSN, build_network, init_weights
    from rosebot.vision.train import deepen_fcsn

    shallow_cfg = SegConfig(input_width=64, input_height=32, layers=3, filters=4, kernel=3, dropout=0.0)
    shallow = build_network(shallow_cfg)
    init_weights(shallow, torch.Generator().manual_seed(0))
    deep = build_network(SegConfig(**{**shallow_cfg.__dict__, "layers": 5}))
    init_weights(deep, torch.Generator().manual_seed(1))
    x = torch.randn(2, 3, 32, 64, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        before = (deep.eval()(x) - shallow.eval()(x)).abs().max()
        deepen_fcsn(shallow, deep, gain=1e-4)
        after = (deep(x) - shallow(x)).abs().max()
    assert isinstance(deep, FCSN) and after < 1e-2 * before
    with pytest.raises(VisionError, match="more levels"):
        deepen_fcsn(deep, shallow)


def test_several_datasets_are_pooled(tiny_data, tmp_path):
    other = write_dataset(tmp_path / "other", n_samples=4, seed=9, width=192, height=128)
    cfg = _cfg([str(tiny_data), str(other)], tmp_path / "pooled.pt", max_epochs=1, fold=None, val_fraction=0.0)
    assert cfg.datasets == (str(tiny_data), str(other))
    rec = train(cfg, progress=False)
    assert rec["data"]["path"] == [str(tiny_data), str(other)] and rec["data"]["n_train"] == 10
    assert rec["data"]["manifest_seed"] == [3, 9]
    # Plant numbers repeat between the two datasets; the validation split keeps them apart.
    from rosebot.vision.train import _split

    entries = [{"env": "e", "plant": 0, "plant_seed": 1, "fold": 0, "_dataset": d} for d in (0, 1)]
    tr, va = _split(entries, None, 0.5, 0)
    assert len(tr) == 1 and len(va) == 1
    # One folder stays a plain string, as older configurations and checkpoints have it.
    assert _cfg([str(tiny_data)], tmp_path / "one.pt").data == str(tiny_data)
    with pytest.raises(VisionError, match="twice"):
        _cfg([str(tiny_data), str(tiny_data)], tmp_path / "x.pt")
