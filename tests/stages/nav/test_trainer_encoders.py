"""A trainer encoder (``features.encoder``) changes what the export writes for the trainers, not
what the pipeline's own stages read: with ResNet-152 or CLIP ViT-B/16 (random weights of the real
architectures, made here) the tiny dataset goes through features, filter and QA, every check
passing, and the filter reads our CLIP-like features as before."""
from __future__ import annotations

import json

import h5py
import pytest
import torch

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from tests.stages.nav.conftest import SHORT, copy_dataset


def _resnet(tmp_path) -> dict:
    from stages.encoders.resnet import ResNet

    torch.manual_seed(0)
    torch.save(ResNet().state_dict(), tmp_path / "resnet152-random.pth")
    return {"features.encoder": "resnet152", "features.weights": str(tmp_path / "resnet152-random.pth"),
            "features.resnet_view_size": [24, 32]}


def _clip_vit(tmp_path) -> dict:
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    torch.manual_seed(0)
    cfg = CLIPVisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
                           image_size=32, patch_size=16, projection_dim=24)
    CLIPVisionModelWithProjection(cfg).save_pretrained(tmp_path / "clip-vit")
    return {"features.encoder": "clip-vit-b16", "features.weights": str(tmp_path / "clip-vit")}


@pytest.mark.parametrize("encoder,settings,name,dim", [
    ("resnet152", _resnet, "ResNet-152-imagenet", 2048),
    ("clip-vit-b16", _clip_vit, "CLIP-ViT-B-16-views", 24),
])
def test_a_trainer_encoder_runs_features_filter_and_qa(tiny, tmp_path, encoder, settings, name, dim):
    root = copy_dataset(tiny, tmp_path / "ds")
    with h5py.File(tiny / "features" / "clip.hdf5", "r") as h5:
        clip_keys = sorted(h5)
    overrides = SHORT + [f"{k}={json.dumps(v)}" for k, v in settings(tmp_path).items()] + [
        "filter.follower_updates=6", "filter.batch_size=8"]
    summaries = run_pipeline(load_config("tiny", overrides=overrides), root, ["features", "filter", "qa"],
                             RunOptions(progress=False, workers=1), echo=lambda *_: None)
    assert [s.ran > 0 for s in summaries] == [True, True, True]
    for enc, width in ((name, dim), ("clip", None)):
        with h5py.File(root / "features" / f"{enc}.hdf5", "r") as h5:
            assert sorted(h5) == clip_keys
            assert width is None or h5[clip_keys[0]].shape == (36, width)
    assert (root / "features" / f"{name}.tsv").stat().st_size > 0
    assert json.loads((root / "features" / f"{name}.json").read_text())["encoder"] == encoder
    qa = json.loads((root / "qa" / "metrics.json").read_text())
    failed = [c for c in qa["checks"] if c["status"] == "failed"]
    assert not failed and any(c["status"] == "passed" for c in qa["checks"]), failed
    assert (root / "annotations" / "R2R_generated_filtered.json").is_file()
