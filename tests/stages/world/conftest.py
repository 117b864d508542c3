"""A tiny world dataset (3 houses of 4-5 rooms, 128x64 panoramas), written once per session."""
from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline

TINY = ["world.num_train_houses=2", "world.num_heldout_houses=1", "world.min_rooms=4", "world.max_rooms=5",
        "world.pano_width=128", "world.pano_height=64", "world.episodes_per_house=10"]


def run_world(root: Path, extra: list[str] = ()) -> Path:
    cfg = load_config("tiny", overrides=TINY + list(extra))
    run_pipeline(cfg, root, ["world"], RunOptions(progress=False, workers=1), echo=lambda *_: None)
    return root


@pytest.fixture(scope="session")
def world_root(tmp_path_factory) -> Path:
    return run_world(tmp_path_factory.mktemp("world"))


@pytest.fixture(scope="session")
def world_runner():
    return run_world
