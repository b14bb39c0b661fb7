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


def _bce_on(seg, data) -> float:
    from rosebot.vision.dataset_io import load_manifest, load_sample

    total = []
    for e in load_manifest(data)["samples"]:
        s = load_sample(data, e)
        p = np.clip(seg.probability(s.left), 1e-6, 1 - 1e-6)
        total.append(-np.mean(np.where(s.mask, np.log(p), np.log(1 - p))))
    return float(np.mean(total))


def test_tiny_training_learns_and_writes_a_record(tiny_data, tmp_path):
    from rosebot.vision.preprocess import Normalizer
    from rosebot.vision.segmentation import Segmenter, build_network, init_weights

    model = SegConfig(**{**MODEL.__dict__, "dropout": 0.0})
    cfg = _cfg(tiny_data, tmp_path / "m.pt", model=model, max_epochs=40, batch_size=2, optimizer="adam", lr=1e-2,
               val_fraction=0.0, fold=None)
    rec = train(cfg, command="test", progress=False)
    seg = load_segmenter(tmp_path / "m.pt")
    net = build_network(model)
    init_weights(net, torch.Generator().manual_seed(0))
    untrained = Segmenter(net=net, config=model, normalizer=seg.normalizer)
    assert isinstance(seg.normalizer, Normalizer)
    assert _bce_on(seg, tiny_data) < 0.75 * _bce_on(untrained, tiny_data)
    assert rec["data"]["held_out_fold"] is None and rec["data"]["n_train"] == 6
    saved = json.loads((tmp_path / "m.json").read_text())
    assert saved["command"] == "test" and saved["model_config"]["filters"] == 6
    assert 0.0 < seg.config.threshold < 1.0 and seg.meta["training"]["epochs"] == 40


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
