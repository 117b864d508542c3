"""Training to the val_seen plateau (``stages.nav.train``, docs/validation.md 3.7): the two
schedules of the augmented conditions and honest checkpoint selection, on the tiny dataset."""
from __future__ import annotations

import copy

import pytest
import torch

from schemas.layout import Dataset
from stages.nav.agents import agent_config, make_policy
from stages.nav.data import split_val_seen, training_episodes
from stages.nav.envdata import EnvData, speaker_tokenizer
from stages.nav.spaces import make_env
from stages.nav.train import Pool, Selection, train


@pytest.fixture(scope="module")
def setup(tiny):
    ds = Dataset(tiny)
    train_eps, _ = split_val_seen(ds.episodes("train"), 4)
    keep = {e.path_id for e in train_eps}
    source = [e for e in training_episodes(tiny, "train", "r2r") if int(e.instr_id.split("_")[0]) in keep]
    generated = training_episodes(tiny, "generated", "r2r")
    data = EnvData.from_dataset(ds, sorted({e.scan for e in source} | {e.scan for e in generated}))
    tok = speaker_tokenizer(ds)
    env = make_env(data, "panoramic", tokenizer=tok)
    return source, generated, data, env, tok


def _policy(setup, seed=0):
    _, _, data, env, tok = setup
    cfg = agent_config("envdrop")
    torch.manual_seed(seed)
    return cfg, make_policy("envdrop", cfg, len(tok), data.features.shape[-1], 4 * env.tile)


def _source_batches(setup, pool, schedule, updates=4):
    source, _, _, env, _ = setup
    cfg, policy = _policy(setup)
    drawn = {"source": [], "pool": []}
    masks = []

    def seen(kind, batch, mask):
        drawn[kind].append([e.instr_id for e in batch])
        if kind == "source":
            masks.append(mask)

    train(policy, cfg, env, source, pool, updates, 4, seed=3, schedule=schedule, pool_il_scale=3.0, on_batch=seen)
    return drawn, masks


def test_accumulate_gives_the_augmented_run_the_source_batches_of_s(setup):
    torch.set_num_threads(1)
    _, generated, _, _, _ = setup
    pool = Pool.plain(generated)
    s, s_masks = _source_batches(setup, None, "accumulate")
    sg, sg_masks = _source_batches(setup, pool, "accumulate")
    assert len(s["source"]) == 4 and not s["pool"]
    assert sg["source"] == s["source"]  # the same episodes, in the same order
    assert all(a is not None and torch.equal(a, b) for a, b in zip(s_masks, sg_masks, strict=True))  # same masks
    assert len(sg["pool"]) == 4  # and one pool batch in every update
    alt, _ = _source_batches(setup, pool, "alternate")
    assert alt["source"] == s["source"][:2] and len(alt["pool"]) == 2  # alternate: half of them


def test_checkpoint_selection_never_reads_val_unseen(setup):
    """val_seen SPL peaks at the 2nd evaluation, val_unseen at the 4th: the run keeps the 2nd's
    weights, stops by patience at the 4th, and another val_unseen curve changes nothing."""
    torch.set_num_threads(1)
    source, _, _, env, _ = setup
    seen_spl = [0.1, 0.5, 0.3, 0.2, 0.9, 0.9]

    def run(unseen_spl):
        cfg, policy = _policy(setup)
        snapshots = []

        def seen(policy):
            snapshots.append(copy.deepcopy(policy.state_dict()))
            return {"SR": 0.0, "SPL": seen_spl[len(snapshots) - 1]}

        watch = None if unseen_spl is None else (
            lambda policy: {"val_unseen": {"SR": 0.0, "SPL": unseen_spl[len(snapshots) - 1]}})
        curves = train(policy, cfg, env, source, None, 10, 4, seed=0,
                       select=Selection(every=1, patience=2, seen=seen, watch=watch))
        return curves, policy.state_dict(), snapshots

    curves, weights, snapshots = run([0.0, 0.1, 0.2, 0.9, 0.0, 0.0])
    assert (curves.updates_to_best, curves.updates_run, curves.stopped) == (2, 4, "patience")
    assert curves.best == 0.5 and len(curves.evals) == 4
    assert [e["val_unseen"]["SPL"] for e in curves.evals] == [0.0, 0.1, 0.2, 0.9]  # recorded for the plot
    assert all(torch.equal(weights[k], snapshots[1][k]) for k in weights)  # the val_seen-best weights
    assert not all(torch.equal(weights[k], snapshots[3][k]) for k in weights)  # not the val_unseen-best
    for other in ([0.9, 0.0, 0.0, 0.0, 0.9, 0.9], None):  # another val_unseen curve, or none at all
        again, w, _ = run(other)
        assert (again.updates_to_best, again.updates_run) == (2, 4)
        assert all(torch.equal(weights[k], w[k]) for k in weights)
