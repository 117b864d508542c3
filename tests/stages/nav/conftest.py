"""Fixtures of the validation tests: a hand-drawn house and the tiny rendered dataset.

``tee`` is a house small enough to work every metric out by hand:

    e (3, 4)
    |  4 m
    a ---- b ---- c          a (0, 0), b (3, 0), c (6, 0); 3 m edges; e off b by 4 m
    (x excluded, at (9, 9), unobstructed to c)

``tiny`` is the tiny profile's dataset (all stages up to export), built once per session by
the real pipeline; tests that need its features, candidates, houses and panoramas use it.
"""
from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import pytest

TEE = {"a": (0.0, 0.0), "b": (3.0, 0.0), "c": (6.0, 0.0), "e": (3.0, 4.0), "x": (9.0, 9.0)}
TEE_EDGES = [("a", "b"), ("b", "c"), ("b", "e"), ("c", "x")]


def tee_connectivity() -> list[dict]:
    names = list(TEE)
    n = len(names)
    unob = [[False] * n for _ in range(n)]
    for a, b in TEE_EDGES:
        i, j = names.index(a), names.index(b)
        unob[i][j] = unob[j][i] = True
    return [{"image_id": v, "pose": [1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, 1.5, 0, 0, 0, 1], "included": v != "x",
             "visible": unob[k], "unobstructed": unob[k], "height": 1.5} for k, (v, (x, y)) in enumerate(TEE.items())]


def write_tee(root: Path, episodes: list[dict]) -> Path:
    (root / "connectivity").mkdir(parents=True, exist_ok=True)
    (root / "annotations").mkdir(parents=True, exist_ok=True)
    (root / "connectivity" / "tee_connectivity.json").write_text(json.dumps(tee_connectivity()))
    (root / "connectivity" / "scans.txt").write_text("tee\n")
    (root / "annotations" / "R2R_check.json").write_text(json.dumps(episodes))
    return root


TEE_EPISODES = [
    {"path_id": 1, "scan": "tee", "path": ["a", "b", "c"], "heading": 0.0, "distance": 6.0,
     "instructions": ["walk to the end.", "go to c."]},
    {"path_id": 2, "scan": "tee", "path": ["e", "b", "a"], "heading": math.pi, "distance": 7.0,
     "instructions": ["go down and left."]},
]


@pytest.fixture
def tee_dataset(tmp_path) -> Path:
    return write_tee(tmp_path / "tee", TEE_EPISODES)


# The navigation tests need every split's graphs, features and episodes, not good models:
# short trainings keep the fixture to about a minute.
SHORT = ["clip.steps=30", "speaker.steps=40", "dreamer.steps=10", "dreamer.image_every=10",
         "dreamer.checkpoint_every=10", "dreamer.ablation_steps=0", "sample.target_pairs=60"]
STAGES = ["world", "partition", "train-clip", "train-speaker", "train-dreamer", "dream", "sample", "features",
          "caption", "export"]


@pytest.fixture(scope="session")
def tiny(tmp_path_factory) -> Path:
    """The tiny profile through the export stage (train, heldout and generated houses)."""
    from pipeline.config import RunOptions, load_config
    from pipeline.runner import run_pipeline

    # ENVDREAM_TEST_TINY=DIR keeps the dataset in DIR between pytest runs (the runner resumes, so a
    # finished one costs nothing): for iterating on the navigation code, not for CI.
    keep = os.environ.get("ENVDREAM_TEST_TINY")
    root = Path(keep) if keep else tmp_path_factory.mktemp("tiny")
    run_pipeline(load_config("tiny", overrides=SHORT), root, STAGES, RunOptions(progress=False, workers=1),
                 echo=lambda *_: None)
    return root


def copy_dataset(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".state"))
    return dst
