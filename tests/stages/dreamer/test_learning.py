"""The dreamer learns on rendered panoramas: reconstruction falls, and swapping codes moves
colour statistics towards B's while the structure (edges) stays A's."""
from __future__ import annotations

import copy
import logging

import cv2
import numpy as np
import pytest
import torch

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from schemas.layout import Dataset
from stages.dreamer import fidelity
from stages.dreamer.data import load_house, read_classes
from stages.dreamer.dream import dream_panoramas, plan_dream
from stages.dreamer.losses import Frozen
from stages.dreamer.metrics import resize_to
from stages.dreamer.truth import GroundTruth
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
    sampler = PanoSampler(root, params.resolution, classes=params.class_stats)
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
    # Matched class by class to A's own statistics, even the untrained G's grey luminance is near
    # A, so the loss starts low (about 0.023 here) and training takes a fifth off, not half.
    assert np.mean(rec[-10:]) < 0.8 * np.mean(rec[:10])
    with torch.no_grad():
        before = (untrained.swap(pano_a, pano_a) - pano_a[:, :3]).abs().mean()
        after = (model.swap(pano_a, pano_a) - pano_a[:, :3]).abs().mean()
    assert after < 0.8 * before


def test_swap_takes_texture_from_b_and_structure_from_a(trained):
    model, _, _, pano_a, pano_b, _ = trained
    with torch.no_grad():
        pano_c = model.swap(pano_b, pano_a)  # G([f_B^T, f_A^S])
    pano_a, pano_b = pano_a[:, :3], pano_b[:, :3]  # RGB; the class maps ride along as a fourth channel
    to_b, to_a = histogram_distance(pano_c, pano_b).mean(), histogram_distance(pano_c, pano_a).mean()
    assert to_b < to_a, f"C's colours are nearer A's ({to_a:.3f}) than B's ({to_b:.3f})"
    like_a, like_b = edge_correlation(pano_c, pano_a).mean(), edge_correlation(pano_c, pano_b).mean()
    assert like_a > like_b + 0.1, f"C's edges follow A ({like_a:.3f}) no better than B ({like_b:.3f})"


def swap_fidelity(model, root, size) -> dict[str, float]:
    """Mean PSNR and colour distance of ``model``'s dreams of every ordered pair of train houses
    against their ground-truth swaps, at the dreamer's resolution."""
    ds, truth = Dataset(root), GroundTruth(root)
    scores = []
    scans = ds.houses(["train"])
    for i, (a_scan, b_scan) in enumerate([(a, b) for a in scans for b in scans if a != b]):
        a, b = load_house(root, a_scan), load_house(root, b_scan)
        plan = plan_dream(a, b, np.random.default_rng(i))
        dreamt = dream_panoramas(model, root, a, b, plan, size, 8, "cpu")
        gt = truth.swaps(a_scan, b_scan, plan.texture_source)
        for vp, img in dreamt.items():
            sem = resize_to(read_classes(ds.pano_path(a_scan, vp, "sem")), size, cv2.INTER_NEAREST)
            want = resize_to(gt[vp].rgb, size)
            scores.append((fidelity.psnr(resize_to(img, size), want), fidelity.colour_distance(resize_to(img, size), want, sem)))
    psnr, colour = np.mean(scores, axis=0)
    return {"psnr": float(psnr), "colour_distance": float(colour)}


def test_a_dreamer_that_ignores_the_texture_code_is_further_from_the_truth(trained):
    """The same trained dreamer, once with f^T of B's view (Algorithm 1) and once with one fixed
    code for every view (the mean code of real panoramas): against the ground-truth swaps, the
    one that reads f^T is closer in colour and in pixels."""
    model, _, _, pano_a, pano_b, root = trained
    run_pipeline(load_config("tiny", overrides=WORLD), root, ["partition"], RunOptions(progress=False, workers=1),
                 echo=lambda *_: None)
    size = tuple(PARAMS["resolution"])
    with torch.no_grad():
        mean_code = model.E.texture(torch.cat([pano_a, pano_b])).mean(0, keepdim=True)
    ignoring = copy.deepcopy(model)
    ignoring.E.texture = lambda images: mean_code.expand(len(images), -1, -1, -1)
    uses, ignores = swap_fidelity(model, root, size), swap_fidelity(ignoring, root, size)
    assert uses["colour_distance"] < 0.9 * ignores["colour_distance"], (uses, ignores)
    assert uses["psnr"] > ignores["psnr"], (uses, ignores)
