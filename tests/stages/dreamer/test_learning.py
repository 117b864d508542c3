"""The dreamer learns on rendered panoramas: reconstruction falls, and swapping codes moves
colour statistics towards B's while the structure (edges) stays A's."""
from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from stages.dreamer.losses import Frozen
from stages.dreamer.model import dreamer_from_checkpoint
from stages.dreamer.config import DreamerConfig
from stages.dreamer.sampler import PanoSampler
from stages.dreamer.train import Run, fit

WORLD = ["world.num_train_houses=2", "world.num_heldout_houses=0", "world.min_rooms=4", "world.max_rooms=5",
         "world.pano_width=128", "world.pano_height=64", "world.episodes_per_house=4"]
PARAMS = dict(steps=150, batch=8, lr=1e-3, resolution=(32, 64), image_every=10**6, checkpoint_every=10**6,
              ablation_steps=0, use_sec=False, use_ins=False, use_tex=False, lambda_adv=0.0, lambda_dec=0.0,
              channels=(16, 32, 64), tex_branch=(8, 16, 32), tex_channels=64, disc_channels=(8, 16, 32), tex_dim=16)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("world")
    run_pipeline(load_config("tiny", overrides=WORLD), root, ["world"], RunOptions(progress=False, workers=1),
                 echo=lambda *_: None)
    torch.set_num_threads(1)
    params = DreamerConfig(**PARAMS)
    sampler = PanoSampler(root, params.resolution)
    final, _ = fit(params, Run("t", params.steps, params.settings(), "t.pt", "t"), sampler, Frozen(), 0, "cpu",
                   root / "scratch", logging.getLogger("test"))
    untrained = fit(params.model_copy(update={"steps": 1, "lr": 1e-12}), Run("u", 1, params.settings(), "u.pt", "u"),
                    sampler, Frozen(), 0, "cpu", root / "scratch", logging.getLogger("test"))[0]
    pano_a, pano_b, picks = sampler.pairs(np.random.default_rng(123), 12, "cpu")
    return dreamer_from_checkpoint(final).eval(), dreamer_from_checkpoint(untrained).eval(), final, pano_a, pano_b, root


def colour_histograms(x: torch.Tensor, bins: int = 4) -> torch.Tensor:
    q = (x.clamp(0, 0.999) * bins).long()
    idx = (q[:, 0] * bins + q[:, 1]) * bins + q[:, 2]
    return torch.stack([torch.bincount(i.flatten(), minlength=bins**3).float() / i.numel() for i in idx])


def histogram_distance(x, y) -> torch.Tensor:
    return 0.5 * (colour_histograms(x) - colour_histograms(y)).abs().sum(1)


def edge_correlation(x, y) -> torch.Tensor:
    def edges(im):
        g = im.mean(1)
        return torch.cat([(g - g.roll(1, 2)).abs().flatten(1), (g[:, 1:] - g[:, :-1]).abs().flatten(1)], 1)

    ex, ey = edges(x), edges(y)
    ex, ey = ex - ex.mean(1, keepdim=True), ey - ey.mean(1, keepdim=True)
    return (ex * ey).sum(1) / (ex.norm(dim=1) * ey.norm(dim=1) + 1e-8)


def test_reconstruction_loss_falls(trained):
    model, untrained, final, pano_a, _, _ = trained
    rec = final["history"]["rec"]
    assert np.mean(rec[-10:]) < 0.6 * np.mean(rec[:10])
    with torch.no_grad():
        before = (untrained.swap(pano_a, pano_a) - pano_a).abs().mean()
        after = (model.swap(pano_a, pano_a) - pano_a).abs().mean()
    assert after < 0.6 * before


def test_swap_takes_texture_from_b_and_structure_from_a(trained):
    model, _, _, pano_a, pano_b, _ = trained
    with torch.no_grad():
        pano_c = model.swap(pano_b, pano_a)  # G([f_B^T, f_A^S])
    to_b, to_a = histogram_distance(pano_c, pano_b).mean(), histogram_distance(pano_c, pano_a).mean()
    assert to_b < to_a, f"C's colours are nearer A's ({to_a:.3f}) than B's ({to_b:.3f})"
    like_a, like_b = edge_correlation(pano_c, pano_a).mean(), edge_correlation(pano_c, pano_b).mean()
    assert like_a > like_b + 0.1, f"C's edges follow A ({like_a:.3f}) no better than B ({like_b:.3f})"


def test_texture_metric_scores_the_images_with_one_embedding(trained):
    """QA's texture consistency encodes every model's dreamt views with the full model's E and M:
    an ablation that dreams the same panoramas scores the same, whatever its own M (L_tex off
    leaves it untrained, its batch-norm statistics at their start)."""
    from stages.dreamer.metrics import compute_dreamer_metrics
    from stages.dreamer.model import Dreamer, checkpoint_dict
    from stages.dreamer.config import ABLATION_CHECKPOINT, CHECKPOINT
    from stages.training import save_checkpoint

    _, _, final, pano_a, _, root = trained
    run_pipeline(load_config("tiny", overrides=WORLD), root, ["partition"], RunOptions(progress=False, workers=1),
                 echo=lambda *_: None)
    full = dreamer_from_checkpoint(final)
    full.M.norm.momentum = None  # statistics as L_tex's training would leave them: of real views
    with torch.no_grad():
        full.M.train()(full.E.texture(pano_a))
    ablation = Dreamer(full.cfg)
    ablation.load_state_dict({**full.state_dict(), **{f"M.{k}": v for k, v in ablation.M.state_dict().items()}})
    for model, rel in ((full, CHECKPOINT), (ablation, ABLATION_CHECKPOINT)):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        save_checkpoint(checkpoint_dict(model, step=PARAMS["steps"], resolution=list(PARAMS["resolution"])), root / rel)
    metrics = compute_dreamer_metrics(root, houses=1)
    assert metrics["full"]["texture_other_room"] < 0.99  # the embedding tells the rooms apart
    for key in ("texture_same_room", "texture_other_room", "texture_gap"):
        assert metrics["noreg"][key] == pytest.approx(metrics["full"][key], abs=1e-6), key
    # And it does score the ablation's own dreams: one whose G differs scores differently.
    with torch.no_grad():
        for p in ablation.G.parameters():
            p.add_(0.05 * torch.randn_like(p))
    save_checkpoint(checkpoint_dict(ablation, step=PARAMS["steps"], resolution=list(PARAMS["resolution"])),
                    root / ABLATION_CHECKPOINT)
    changed = compute_dreamer_metrics(root, houses=1)
    assert changed["full"] == metrics["full"]
    assert abs(changed["noreg"]["texture_gap"] - metrics["full"]["texture_gap"]) > 1e-3
