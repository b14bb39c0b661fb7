"""FCSN / U-Net shapes, inference at any image size, save/load, precision modes and the shipped weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rosebot.vision.errors import VisionError
from rosebot.vision.preprocess import Normalizer
from rosebot.vision.segmentation import (
    DEFAULT_MODEL_PATH,
    FCSN,
    SegConfig,
    Segmenter,
    UNet,
    build_network,
    default_segmenter,
    fuse_for_inference,
    init_weights,
    load_segmenter,
    segment,
)

TINY = SegConfig(input_width=64, input_height=32, layers=3, filters=4, kernel=3)


def _tiny(arch="fcsn", seed=0, precision="fp32") -> Segmenter:
    cfg = SegConfig(**{**TINY.__dict__, "arch": arch})
    net = build_network(cfg)
    init_weights(net, torch.Generator().manual_seed(seed))
    return Segmenter(net=net, config=cfg, normalizer=Normalizer((120.0, 110.0, 90.0), (60.0, 55.0, 50.0)),
                     precision=precision)


@pytest.mark.parametrize("layers, filters, kernel", [(2, 4, 3), (4, 8, 5), (3, 6, 7)])
def test_fcsn_keeps_the_input_size(layers, filters, kernel):
    cfg = SegConfig(input_width=64, input_height=48, layers=layers, filters=filters, kernel=kernel)
    net = FCSN(cfg).eval()
    assert net(torch.zeros(2, 3, 48, 64)).shape == (2, 1, 48, 64)
    assert len(net.encoder) == layers and len(net.decoder) == layers
    convs = [m for m in net.encoder.modules() if isinstance(m, torch.nn.Conv2d)]
    assert all(c.stride == (2, 2) and c.kernel_size == (kernel, kernel) for c in convs)
    assert all(isinstance(m, torch.nn.ConvTranspose2d) for blk in net.decoder for m in blk[:1])
    drops = [m.p for m in net.modules() if isinstance(m, torch.nn.Dropout)]
    assert drops and set(drops) == {0.5}


def test_fcsn_skips_are_additive():
    net = FCSN(SegConfig(input_width=32, input_height=32, layers=2, filters=4)).eval()
    seen = {}
    net.decoder[0].register_forward_hook(lambda m, i, o: seen.__setitem__("dec0", o))
    net.encoder[0].register_forward_hook(lambda m, i, o: seen.__setitem__("enc0", o))
    net.decoder[1].register_forward_pre_hook(lambda m, i: seen.__setitem__("dec1_in", i[0]))
    net(torch.randn(1, 3, 32, 32, generator=torch.Generator().manual_seed(0)))
    torch.testing.assert_close(seen["dec1_in"], seen["dec0"] + seen["enc0"])


def test_unet_keeps_the_input_size():
    net = UNet(SegConfig(arch="unet", input_width=64, input_height=32, layers=3, filters=4)).eval()
    assert net(torch.zeros(1, 3, 32, 64)).shape == (1, 1, 32, 64)


@pytest.mark.parametrize("shape", [(37, 53, 3), (120, 200, 3), (16, 16, 3)])
def test_predict_accepts_any_image_size(shape):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, size=shape).astype(np.uint8)
    seg = _tiny()
    prob = seg.probability(img)
    assert prob.shape == shape[:2] and prob.dtype == np.float32
    assert (prob >= 0).all() and (prob <= 1).all()
    mask = seg.predict(img)
    assert mask.dtype == bool and mask.shape == shape[:2]
    assert np.array_equal(mask, prob > seg.config.threshold)


def test_bf16_agrees_with_fp32():
    img = np.random.default_rng(1).integers(0, 256, size=(64, 96, 3)).astype(np.uint8)
    p32 = _tiny(precision="fp32").probability(img)
    p16 = _tiny(precision="bf16").probability(img)
    assert np.abs(p32 - p16).max() < 0.05


def test_save_load_round_trip(tmp_path):
    img = np.random.default_rng(2).integers(0, 256, size=(40, 70, 3)).astype(np.uint8)
    for arch in ("fcsn", "unet"):
        seg = _tiny(arch)
        seg.save(tmp_path / f"{arch}.pt", note="test")
        back = load_segmenter(tmp_path / f"{arch}.pt", precision="fp32")
        assert back.config == seg.config and back.normalizer == seg.normalizer and back.meta["note"] == "test"
        np.testing.assert_array_equal(back.probability(img), seg.probability(img))


def test_bad_model_inputs(tmp_path):
    with pytest.raises(VisionError, match="does not exist"):
        load_segmenter(tmp_path / "none.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(VisionError, match="not a rosebot"):
        load_segmenter(tmp_path / "junk.pt")
    with pytest.raises(VisionError, match="multiple"):
        SegConfig(input_width=100, input_height=64, layers=4)
    with pytest.raises(VisionError, match="arch"):
        SegConfig(arch="segnet")
    with pytest.raises(VisionError, match="grey"):
        _tiny().predict(np.zeros((32, 32), np.uint8))
    for grey in (np.zeros((32, 32), np.uint8), np.zeros((32, 32, 1), np.uint8)):
        with pytest.raises(VisionError, match=r"rgb is a grey image .*expected an RGB \(H, W, 3\) uint8 image"):
            segment(grey, model=_tiny())
    with pytest.raises(VisionError, match="model"):
        segment(np.zeros((32, 32, 3), np.uint8), model=3)


def test_shipped_weights_load_and_run_on_a_small_image():
    from rosebot.vision.synthetic import make_scene

    assert DEFAULT_MODEL_PATH.is_file(), "the shipped FCSN weights are missing"
    seg = default_segmenter()
    assert seg.config.arch == "fcsn" and seg.meta.get("training")
    assert DEFAULT_MODEL_PATH.stat().st_size < 5_000_000  # a few MB at most
    s = make_scene(seed=5, width=360, height=240)
    prob = seg.probability(s.left)
    mask = segment(s.left)
    assert mask.shape == (240, 360) and mask.dtype == bool
    assert np.array_equal(mask, prob > seg.config.threshold)
    assert 0.0 <= float(prob.min()) and float(prob.max()) <= 1.0 and mask.mean() < 0.5


@pytest.mark.parametrize("arch", ["fcsn", "unet"])
def test_folded_batch_norm_computes_the_same_logits(arch):
    seg = _tiny(arch, seed=3)
    gen = torch.Generator().manual_seed(1)
    for m in seg.net.modules():  # batch norms with statistics far from the identity
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.copy_(torch.randn(m.num_features, generator=gen))
            m.running_var.copy_(torch.rand(m.num_features, generator=gen) + 0.5)
            m.weight.data.copy_(torch.randn(m.num_features, generator=gen))
            m.bias.data.copy_(torch.randn(m.num_features, generator=gen))
    fused = fuse_for_inference(seg.net)
    assert not any(isinstance(m, (torch.nn.BatchNorm2d, torch.nn.Dropout)) for m in fused.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in seg.net.modules())  # the original is untouched
    x = torch.randn(2, 3, TINY.input_height, TINY.input_width, generator=gen)
    with torch.inference_mode():
        torch.testing.assert_close(fused(x), seg.net.eval()(x), atol=1e-4, rtol=1e-4)
