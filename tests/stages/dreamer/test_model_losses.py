"""The dreamer's networks and KED's losses, on small random inputs."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from stages.dreamer.losses import LossSettings, reweighting, total_loss
from stages.dreamer.model import Dreamer, DreamerNetConfig, PanoConv, checkpoint_dict, load_dreamer

SMALL = DreamerNetConfig(channels=(8, 16, 16), tex_branch=(8, 8, 16), tex_channels=16, tex_dim=8,
                         disc_channels=(8, 8, 16))


def test_heading_rotation_rolls_semantics_and_keeps_texture():
    torch.manual_seed(0)
    model = Dreamer(SMALL).eval()
    pano = torch.rand(2, 3, 32, 64)
    rolled = pano.roll(16, dims=3)  # two stride-8 cells
    with torch.no_grad():
        t, s = model.E(pano)
        t2, s2 = model.E(rolled)
        out, out2 = model.G(t, s), model.G(t2, s2)
    assert torch.allclose(t, t2, atol=1e-5)
    assert torch.allclose(s.roll(2, dims=3), s2, atol=1e-4)
    assert torch.allclose(out.roll(16, dims=3), out2, atol=1e-4)
    assert out.shape == pano.shape and 0 <= out.min() and out.max() <= 1


def test_texture_code_is_what_changes_colour():
    """G(f^T, f^S): the semantic code of a colour-shifted panorama is unchanged (luminance, normalised)."""
    torch.manual_seed(0)
    model = Dreamer(SMALL).eval()
    pano = torch.rand(1, 3, 32, 64)
    with torch.no_grad():
        s = model.E.semantic(pano)
        s_bright = model.E.semantic(pano * 0.5 + 0.25)
    assert torch.allclose(s, s_bright, atol=1e-3)


def test_alpha_is_eq7_clamped_and_constant():
    adv = torch.tensor(0.2, requires_grad=True)
    dec = torch.tensor(0.4, requires_grad=True)
    assert torch.isclose(reweighting(adv, dec), torch.tensor(0.7))
    assert reweighting(torch.tensor(1.5), torch.tensor(1.5)) == 0.0
    assert reweighting(torch.tensor(0.0), torch.tensor(0.0)) == 1.0
    assert not reweighting(adv, dec).requires_grad

    terms = {"rec": torch.tensor(0.1), "adv": adv, "dec": dec, "tex": torch.tensor(0.3),
             "sec": torch.tensor(0.2), "ins": torch.tensor(2.0)}
    s = LossSettings(lambda_rec=10, lambda_adv=1, lambda_dec=2, lambda_reg=3)
    out = total_loss(terms, s)
    assert torch.isclose(out["reg"], torch.tensor(0.7 * 2.5))
    assert torch.isclose(out["total"], torch.tensor(10 * 0.1 + 0.2 + 2 * 0.4 + 3 * 0.7 * 2.5))
    gadv, gdec = torch.autograd.grad(out["total"], [adv, dec])
    # alpha carries no gradient: d total / d L_adv is lambda_2 alone, not lambda_2 - lambda_4 * reg / 2.
    assert torch.isclose(gadv, torch.tensor(1.0)) and torch.isclose(gdec, torch.tensor(2.0))


def test_switches_drop_their_term():
    terms = {"rec": torch.tensor(0.1), "adv": torch.tensor(0.0), "dec": torch.tensor(0.0),
             "tex": torch.tensor(0.3), "sec": torch.tensor(0.2), "ins": torch.tensor(2.0)}
    assert torch.isclose(total_loss(terms, LossSettings(use_ins=False))["reg"], torch.tensor(0.5))
    assert total_loss(terms, LossSettings(use_tex=False, use_sec=False, use_ins=False))["reg"] == 0
    off = total_loss({**terms, "adv": torch.tensor(3.0)}, LossSettings(reweight=False))
    assert torch.isclose(off["alpha"], torch.tensor(1.0))


def test_checkpoint_loads_weights_only(tmp_path):
    model = Dreamer(SMALL)
    torch.save(checkpoint_dict(model, step=3, resolution=[32, 64]), tmp_path / "d.pt")
    loaded, ckpt = load_dreamer(tmp_path / "d.pt")
    assert ckpt["step"] == 3 and loaded.cfg == SMALL
    assert not any(p.requires_grad for p in loaded.parameters())


@pytest.mark.parametrize("stride", [1, 2])
@pytest.mark.parametrize("width", [8, 9, 16, 17])
def test_pano_conv_equals_circular_padding(stride, width):
    """PanoConv's edge-column correction is the convolution of the circularly padded input."""
    torch.manual_seed(width)
    conv = PanoConv(3, 5, stride=stride)
    x = torch.randn(2, 3, 7, width, requires_grad=True)
    ref = F.conv2d(F.pad(x, (1, 1, 0, 0), mode="circular"), conv.weight, conv.bias, conv.stride, (1, 0))
    out = conv(x)
    assert out.shape == ref.shape and torch.allclose(out, ref, atol=1e-5)
    grads = [torch.autograd.grad(y.square().sum(), (x, conv.weight)) for y in (conv(x), ref)]
    for a, b in zip(*grads):
        assert torch.allclose(a, b, atol=1e-4)
    # The wrapped neighbour matters: rolling the input along the width rolls the output.
    if stride == 1:
        assert torch.allclose(conv(x.roll(3, -1)), out.roll(3, -1), atol=1e-5)
