"""The data flywheel (``filter`` stage): a trained follower tells an instruction written for its
path from one written for another; the stage writes its scores, resumes and is reproducible."""
from __future__ import annotations

import json

import numpy as np
import torch

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from schemas.layout import Dataset
from schemas.layout import LAYOUT
from stages.filter.stage import FilterConfig, follow_scores, train_episodes, train_follower
from stages.nav.env import NavEpisode, r2r_episodes
from stages.nav.spaces import make_env
from stages.nav.envdata import EnvData, speaker_tokenizer
from tests.stages.nav.conftest import SHORT, copy_dataset


def test_a_trained_follower_scores_matched_instructions_higher(tiny):
    torch.set_num_threads(1)
    ds = Dataset(tiny)
    source = r2r_episodes(train_episodes(ds))
    data = EnvData.from_dataset(ds, sorted({e.scan for e in source}))
    tok = speaker_tokenizer(ds)
    env = make_env(data, "panoramic", tokenizer=tok)
    policy = train_follower(data, env, source, [], FilterConfig(follower_updates=60), seed=0, vocab=len(tok))
    # Each path with its own instruction, and with the instruction of another path of its house.
    mismatched = []
    for scan in sorted({e.scan for e in source}):
        eps = [e for e in source if e.scan == scan]
        shift = [e for e in eps if e.path != eps[0].path]
        others = [eps[(i + 3) % len(eps)] for i in range(len(eps))]
        for e, o in zip(eps, others):
            mismatched.append(NavEpisode(e.instr_id, e.scan, e.path, e.heading, o.instruction))
        assert shift
    matched = follow_scores(policy, env, source, data.graphs)["nDTW"]
    other = follow_scores(policy, env, mismatched, data.graphs)["nDTW"]
    assert matched.mean() > other.mean() + 0.1, (matched.mean(), other.mean())


def _filter(root, rounds: int):
    sets = SHORT + [f"filter.rounds={rounds}", "filter.follower_updates=12", "filter.speaker_steps=4",
                    "filter.batch_size=8"]
    return run_pipeline(load_config("tiny", overrides=sets), root, ["filter"], RunOptions(progress=False),
                        echo=lambda *_: None)


def test_filter_writes_scores_resumes_and_is_reproducible(tiny, tmp_path):
    a = copy_dataset(tiny, tmp_path / "a")
    b = copy_dataset(tiny, tmp_path / "b")
    (run,) = _filter(a, 2)
    assert run.ran == 1
    scores = json.loads((a / LAYOUT.flywheel_scores_path).read_text())
    assert [r["round"] for r in scores["rounds"]] == [1, 2]
    generated = Dataset(a).episodes("generated")
    pairs = sum(len(e.instructions) for e in generated)
    last = scores["rounds"][-1]
    assert last["pairs"] == pairs and len(last["ndtw"]) == pairs
    kept = Dataset(a).episodes("generated_filtered")
    assert sum(len(e.instructions) for e in kept) == last["kept"] == int((np.asarray(last["ndtw"]) >= 0.5).sum())
    assert (a / "checkpoints" / "speaker_flywheel.pt").is_file()
    (again,) = _filter(a, 2)
    assert again.ran == 0
    _filter(b, 2)
    for rel in (LAYOUT.flywheel_scores_path, LAYOUT.r2r_path("generated_filtered")):
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
