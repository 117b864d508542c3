"""A tiny rendered dataset with the CLIP-like encoder and the speaker trained on it, once per session.

Five procedural houses (four train, one held out) at 128x64, then the two training stages run
through the real runner with settings small enough for a test (tens of seconds on 2 cores).
"""
from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline

WORLD = ["world.num_train_houses=4", "world.num_heldout_houses=1", "world.min_rooms=4", "world.max_rooms=5",
         "world.pano_width=128", "world.pano_height=64", "world.episodes_per_house=40", "world.write_mesh=false"]
MODELS = ["clip.steps=200", "clip.batch_size=64", "clip.widths=[8,16,32,64]", "clip.views_per_house=1000",
          "clip.eval_views=300", "clip.warmup=20", "clip.save_every=50",
          "speaker.steps=400", "speaker.batch_size=32", "speaker.hidden=96", "speaker.word_dim=48",
          "speaker.lr=0.005", "speaker.dropout=0.1", "speaker.warmup=20", "speaker.save_every=100"]


def tiny_config(extra: list[str] = ()):
    return load_config("tiny", overrides=WORLD + MODELS + list(extra))


def run_stages(root: Path, names: list[str], extra: list[str] = ()) -> Path:
    run_pipeline(tiny_config(extra), root, names, RunOptions(progress=False, workers=1), echo=lambda *_: None)
    return root


@pytest.fixture(scope="session")
def models_root(tmp_path_factory) -> Path:
    """World, train-clip and train-speaker done; later tests add their own stages to a copy."""
    return run_stages(tmp_path_factory.mktemp("models"), ["world", "train-clip", "train-speaker"])
