"""The CLIP-like encoder trained on rendered houses (the session's ``models_root``)."""
import json

import torch
from scipy.stats import binom

from schemas.layout import Dataset
from stages.clip.data import view_images
from stages.clip.model import load_clip
from stages.clip.train import ClipConfig, gather_pairs, train_clip
from stages.lib.text import Tokenizer
from tests.checks import assert_is_a_plot


def test_loss_falls_on_rendered_views(models_root):
    m = json.loads((models_root / "checkpoints" / "clip_metrics.json").read_text())
    assert m["steps"] > 0 and m["last_loss"] < 0.85 * m["first_loss"]
    assert_is_a_plot(models_root / "checkpoints" / "clip_loss.png")


def test_retrieval_on_heldout_houses_beats_chance(models_root):
    """Recall@5 on a house no training saw is far above chance: a random ranker would reach the
    measured number of hits with probability under 1e-3 (binomial over the queries; with
    per-query chances that differ, the true spread is narrower, so this is conservative). Two
    tiny train houses do not give a wide margin on every seed, so the test asks for significance,
    not a multiple of chance."""
    m = json.loads((models_root / "checkpoints" / "clip_metrics.json").read_text())
    assert m["eval_houses"] >= 1 and m["views"] >= 200
    for way, queries in (("image_to_text", m["views"]), ("text_to_image", m["texts"])):
        hits = round(m[f"{way}_r5"] * queries)
        assert binom.sf(hits - 1, queries, m[f"{way}_r5_chance"]) < 1e-3, (way, hits, queries, m)
        assert m[f"{way}_r1"] > m[f"{way}_r1_chance"], (way, m)


def test_checkpoint_loads_frozen_and_encodes_rendered_views(models_root):
    path = models_root / "checkpoints" / "clip.pt"
    ckpt = torch.load(path, weights_only=True)
    assert {"config", "model", "vocab", "step"} <= set(ckpt)
    clip = load_clip(path, "cpu")
    scan = Dataset(models_root).houses(["heldout"])[0]
    vp = json.loads((models_root / "houses" / f"{scan}.json").read_text())["viewpoints"][0]["id"]
    views = view_images(models_root, scan, [vp], clip.image_size)[0].float() / 255
    x = views.clone().requires_grad_(True)
    f = clip.encode_image(x)
    assert f.shape == (36, clip.cfg.embed_dim)
    f[:, 0].sum().backward()
    assert x.grad.abs().sum() > 0 and all(p.grad is None for p in clip.parameters())
    # Views of one panorama differ: the encoder is not constant.
    assert (f @ f.T).min() < 0.99


def test_training_resumes_after_interruption_to_the_same_weights(models_root, tmp_path):
    scan = Dataset(models_root).houses(["train"])[0]
    p = ClipConfig(steps=6, batch_size=16, widths=[8, 8, 16, 16], text_width=32, text_layers=1, save_every=2, warmup=2)
    images, variants, _ = gather_pairs(models_root, [scan], 48, (p.image_h, p.image_w), seed=0)
    tok = Tokenizer.build([v for vs in variants for v in vs])
    whole, losses = train_clip(p, images, variants, tok, seed=3)
    resume = tmp_path / "resume.pt"
    _, first = train_clip(p, images, variants, tok, seed=3, resume_path=resume, stop_after=3)  # "killed" at 3
    assert len(first) == 3 and torch.load(resume, weights_only=True)["step"] == 2
    again, rest = train_clip(p, images, variants, tok, seed=3, resume_path=resume)
    assert rest == losses
    for a, b in zip(whole.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)


def test_stage_with_external_clip_writes_a_pointer_checkpoint_and_metrics(models_root, tmp_path):
    from types import SimpleNamespace

    from pipeline.stage import TaskContext
    from stages.clip.stage import TrainClipStage
    from tests.stages.clip.test_model import _tiny_hf_clip

    (tmp_path / "hf").mkdir()
    _tiny_hf_clip(tmp_path / "hf")
    cfg = SimpleNamespace(seed=0, clip=ClipConfig(external_path=str(tmp_path / "hf"), eval_views=72))
    staging = tmp_path / "staging"
    stats = TrainClipStage(cfg).run(TaskContext("train-clip", "clip", models_root, staging, seed=1))
    ckpt = torch.load(staging / "checkpoints" / "clip.pt", weights_only=True)
    assert ckpt["kind"] == "external" and ckpt["external_path"] == str((tmp_path / "hf").resolve())
    metrics = json.loads((staging / "checkpoints" / "clip_metrics.json").read_text())
    assert metrics["views"] == 72 and stats["image_to_text_r5_chance"] > 0
    assert load_clip(staging / "checkpoints" / "clip.pt").image_size == (24, 32)


def test_stage_rejects_an_external_path_without_clip_weights(models_root, tmp_path):
    from types import SimpleNamespace

    import pytest

    from pipeline.stage import TaskContext
    from schemas.errors import DataError
    from stages.clip.stage import TrainClipStage

    cfg = SimpleNamespace(seed=0, clip=ClipConfig(external_path=str(tmp_path / "nothing-here")))
    with pytest.raises(DataError, match="external_path"):
        TrainClipStage(cfg).run(TaskContext("train-clip", "clip", models_root, tmp_path / "staging", seed=1))
