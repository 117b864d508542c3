"""The dreamer's networks and KED's losses, on small random inputs."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from dataclasses import replace

from stages.dreamer.fidelity import nyquist_peak, structure_score
from stages.dreamer.data import to_uint8
from stages.dreamer.losses import LossSettings, discriminator_loss, generated_loss, real_loss, reweighting, total_loss
from stages.dreamer.model import Dreamer, DreamerNetConfig, PanoConv, checkpoint_dict, load_dreamer, structure_map

SMALL = DreamerNetConfig(channels=(8, 16, 16), tex_branch=(8, 8, 16), tex_channels=16, tex_dim=8,
                         disc_channels=(8, 8, 16))


@pytest.mark.parametrize("sem_stride, upsample, every, decoder", [(8, "shuffle", False, "synth"), (8, "resize", False, "synth"), (4, "resize", True, "synth"),
                                                         (4, "shuffle", True, "synth"), (2, "resize", True, "synth"),
                                                         (8, "resize", False, "modulate"), (4, "shuffle", False, "modulate"),
                                                         (4, "resize", True, "modulate"), (4, "resize", False, "stats")])
def test_heading_rotation_rolls_semantics_and_keeps_texture(sem_stride, upsample, every, decoder):
    torch.manual_seed(0)
    stats = decoder == "stats"
    model = Dreamer(replace(SMALL, sem_stride=sem_stride, upsample=upsample, tex_every_stage=every,
                            decoder="modulate" if stats else decoder, colour_stats=stats)).eval()
    pano = torch.rand(2, 3, 32, 64)
    rolled = pano.roll(16, dims=3)  # two stride-8 cells
    with torch.no_grad():
        t, s = model.E(pano)
        t2, s2 = model.E(rolled)
        out, out2 = model.G(t, s), model.G(t2, s2)
    assert s.shape[-2:] == (32 // sem_stride, 64 // sem_stride)
    assert torch.allclose(t, t2, atol=1e-5)
    assert torch.allclose(s.roll(16 // sem_stride, dims=3), s2, atol=1e-4)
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


def test_alpha_at_the_gan_equilibrium_is_off_with_log_losses_and_not_with_least_squares():
    """D unsure of everything: a logit of 0 (BCE), a score of 1/2 (LSGAN)."""
    unsure = {"bce": torch.zeros(4, 1, 2, 2), "lsgan": torch.full((4, 1, 2, 2), 0.5)}
    alphas = {}
    for kind, scores in unsure.items():
        adv, dec = generated_loss(scores, kind), generated_loss(scores, kind) + generated_loss(scores, kind)
        alphas[kind] = float(reweighting(adv, dec))
    assert alphas["bce"] == 0.0  # 1 - 3 log 2 / 2 < 0, clamped
    assert alphas["lsgan"] == pytest.approx(1 - 3 * 0.25 / 2)
    # Least squares: generated images are pushed to 1 by D and to 0 by G; real ones to 0.
    x = torch.tensor([0.0, 1.0])
    assert torch.allclose(torch.stack([generated_loss(v, "lsgan") for v in x]), torch.tensor([0.0, 1.0]))
    assert torch.allclose(torch.stack([real_loss(v, "lsgan") for v in x]), torch.tensor([1.0, 0.0]))
    d = discriminator_loss(torch.zeros(2), torch.ones(2), torch.ones(2), torch.ones(2), "lsgan")
    assert float(d["d_total"]) == 0.0, "a perfect D has no loss"


def test_resize_upsampling_leaves_no_checkerboard_at_initialisation():
    """A pixel-shuffle G has four sets of weights per 2x2 cell and paints a checkerboard before
    training; bilinear upsampling then a convolution does not."""
    peaks = {}
    for upsample in ("shuffle", "resize"):
        torch.manual_seed(0)
        model = Dreamer(replace(SMALL, upsample=upsample)).eval()
        with torch.no_grad():
            out = model.swap(torch.rand(2, 3, 64, 128), torch.rand(2, 3, 64, 128))
        peaks[upsample] = max(nyquist_peak(img) for img in to_uint8(out))
    assert peaks["shuffle"] > 5 and peaks["resize"] < 2, peaks


def test_a_modulating_decoder_paints_a_s_edges_before_any_training():
    """G(decoder="modulate") colours A's own standardised luminance, which f^S carries at full
    resolution: the edges of the swap are A's from the first step, whatever f^T is; a
    synthesising G's untrained output has none of them."""
    a = torch.zeros(2, 3, 64, 128)
    a[:, :, :, 40:90] = 0.8  # a bright door in a dark wall
    a[:, :, 44:, :] += 0.35  # and a lighter floor
    b = torch.rand(2, 3, 64, 128)
    scores = {}
    for decoder in ("synth", "modulate"):
        torch.manual_seed(0)
        model = Dreamer(replace(SMALL, upsample="resize", decoder=decoder)).eval()
        with torch.no_grad():
            out = model.swap(b, a)
        scores[decoder] = min(structure_score(img, ref) for img, ref in zip(to_uint8(out), to_uint8(a)))
    assert scores["modulate"] > 0.9 and scores["synth"] < 0.5, scores


def test_the_structure_map_survives_f_s_round_trip():
    """The modulating f^S is the code, then A's standardised luminance packed space-to-depth."""
    torch.manual_seed(0)
    cfg = replace(SMALL, decoder="modulate", sem_stride=4)
    model = Dreamer(cfg).eval()
    pano = torch.rand(2, 3, 32, 64)
    with torch.no_grad():
        f_sem = model.E.semantic(pano)
    assert f_sem.shape == (2, cfg.sem_channels + 16, 8, 16)
    luma = F.instance_norm((pano * torch.tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1)).sum(1, keepdim=True))
    assert torch.allclose(structure_map(f_sem, cfg.sem_channels, 4), luma, atol=1e-5)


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


def test_class_aware_swap_takes_each_class_colour_from_b_and_keeps_a_classes():
    """With ``class_stats`` every class of A's panorama comes out with the mean colour that class
    has in B's view; a class B's view does not show takes B's whole-view mean."""
    torch.manual_seed(0)
    cfg = replace(SMALL, decoder="modulate", colour_stats=True, class_stats=True, sem_stride=4, upsample="resize")
    model = Dreamer(cfg).eval()
    h, w = 32, 64
    classes_a = torch.zeros(1, 1, h, w)
    classes_a[..., 20:, :] = 2  # floor below, wall above
    classes_a[..., 8:16, 10:30] = 5  # a picture B's view lacks
    rgb_a = torch.rand(1, 3, h, w) * 0.2 + 0.4
    classes_b = torch.zeros(1, 1, h, w)
    classes_b[..., 16:, :] = 2
    rgb_b = torch.empty(1, 3, h, w)
    rgb_b[:, :, :16] = torch.tensor([0.7, 0.2, 0.1]).view(1, 3, 1, 1)
    rgb_b[:, :, 16:] = torch.tensor([0.1, 0.3, 0.8]).view(1, 3, 1, 1)
    rgb_b += torch.rand(1, 3, h, w) * 0.1
    with torch.no_grad():
        out = model.swap(torch.cat([rgb_b, classes_b], 1), torch.cat([rgb_a, classes_a], 1))
    assert out.shape == (1, 3, h, w)
    for cls in (0, 2):
        got = out[0][:, classes_a[0, 0] == cls].mean(1)
        want = rgb_b[0][:, classes_b[0, 0] == cls].mean(1)
        assert torch.allclose(got, want, atol=0.02), (cls, got, want)
    picture = out[0][:, classes_a[0, 0] == 5].mean(1)
    assert torch.allclose(picture, rgb_b[0].flatten(1).mean(1), atol=0.02), picture
    with pytest.raises(ValueError, match="class map"):
        model.swap(rgb_b, rgb_a)
