"""Stage train-dreamer on a synthetic dataset: every loss term, outputs, resume after a kill."""
from __future__ import annotations

import logging
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import fakes
from pipeline.stage import TaskContext
from stages.dreamer.config import DreamerConfig
from stages.dreamer.sampler import PanoSampler
from stages.dreamer.stage import TrainDreamerStage, load_frozen
from stages.dreamer.train import Run, fit
from stages.lib.training import save_checkpoint

SMALL = dict(batch=2, resolution=(32, 64), channels=(8, 16, 16), tex_branch=(8, 8, 16), tex_channels=16,
             disc_channels=(8, 8, 16), tex_dim=8, ins_trajectories=2, grid_pairs=2)


@pytest.fixture()
def root(tmp_path):
    fakes.make_dataset(tmp_path, houses=3, vps=7, size=(32, 64))
    fakes.write_frozen_checkpoints(tmp_path)
    return tmp_path


def test_stage_trains_with_every_term_and_writes_outputs(root):
    params = DreamerConfig(steps=3, image_every=2, checkpoint_every=2, ablation_steps=2, **SMALL)
    stage = TrainDreamerStage(SimpleNamespace(dreamer=params, seed=0))
    assert stage.tasks(root) == ["dreamer"] and not stage.parallel
    ctx = TaskContext("train-dreamer", "dreamer", root, root / "staging", seed=5, scratch=root / "scratch")
    stats = stage.run(ctx)
    out = root / "staging" / "checkpoints"
    ckpt = torch.load(out / "dreamer.pt", weights_only=True)
    assert ckpt["config"]["steps"] == 3 and ckpt["step"] == 3
    for term in ("rec", "adv", "dec", "tex", "sec", "ins", "alpha", "d_total"):
        assert len(ckpt["history"][term]) == 3
    assert min(ckpt["history"]["sec"]) > 0 and min(ckpt["history"]["ins"]) > 0
    noreg = torch.load(out / "dreamer_noreg.pt", weights_only=True)
    assert noreg["settings"]["use_tex"] is False and max(noreg["history"]["ins"]) == 0
    assert (out / "dreamer" / "full_at_ablation.pt").is_file()
    names = {p.name for p in (out / "dreamer").iterdir()}
    assert {"full_grid_000002.png", "full_grid_000003.png", "full_losses.png", "noreg_grid_000002.png"} <= names
    assert stats["dreamer_steps"] == 3


class Killed(Exception):
    pass


class DiesAt:
    """A sampler that stops the run when asked for the batch of step ``at``."""

    def __init__(self, sampler, at):
        self.s, self.at, self.calls = sampler, at, 0

    def pairs(self, rng, n, device):
        if n == SMALL["batch"]:
            if self.calls == self.at:
                raise Killed
            self.calls += 1
        return self.s.pairs(rng, n, device)

    def trajectories(self, *a):
        return self.s.trajectories(*a)


def test_resumed_run_equals_uninterrupted(root):
    params = DreamerConfig(steps=4, image_every=2, checkpoint_every=2, ablation_steps=0, use_ins=False, **SMALL)
    frozen = load_frozen(root, params, "cpu")
    sampler = PanoSampler(root, params.resolution, classes=params.class_stats)
    run = Run("full", 4, params.settings(), "x.pt", "full")
    log = logging.getLogger("test")
    whole, figs = fit(params, run, sampler, frozen, 1, "cpu", root / "a", log)
    with pytest.raises(Killed):
        fit(params, run, DiesAt(sampler, 3), frozen, 1, "cpu", root / "b", log)
    assert (root / "b" / "full.pt").is_file()
    resumed, figs2 = fit(params, run, sampler, frozen, 1, "cpu", root / "b", log)
    assert resumed["history"] == whole["history"]
    for k, v in whole["model"].items():
        assert torch.equal(v, resumed["model"][k]), k
    assert figs.keys() == figs2.keys() and all(figs[k] == figs2[k] for k in figs)
    # The same state, the same bytes: a resumed optimiser's state is saved as the other's.
    save_checkpoint(whole, root / "whole.pt")
    save_checkpoint(resumed, root / "resumed.pt")
    assert (root / "whole.pt").read_bytes() == (root / "resumed.pt").read_bytes()


def test_a_killed_run_goes_on_with_more_steps_and_keeps_its_snapshot_step(root):
    params = DreamerConfig(steps=6, image_every=3, checkpoint_every=2, ablation_steps=0, use_ins=False, **SMALL)
    frozen = load_frozen(root, params, "cpu")
    sampler = PanoSampler(root, params.resolution, classes=params.class_stats)
    log = logging.getLogger("test")
    whole, _ = fit(params, Run("full", 6, params.settings(), "x.pt", "full", snapshot_at=1), sampler, frozen,
                   1, "cpu", root / "a", log)
    short = params.model_copy(update={"steps": 4})
    with pytest.raises(Killed):  # killed at step 3 of 4: its checkpoint is at step 2, after the snapshot
        fit(short, Run("full", 4, short.settings(), "x.pt", "full", snapshot_at=1), DiesAt(sampler, 3), frozen,
            1, "cpu", root / "b", log)
    assert torch.load(root / "b" / "full.pt", weights_only=True)["snapshot_at"] == 1
    other = DiesAt(sampler, 99)
    fit(params, Run("full", 6, params.settings(), "x.pt", "full", snapshot_at=3), other, frozen,
        1, "cpu", root / "b", log)
    assert other.calls == 1 + 6  # the preview grid's pairs, then all 6 steps: a snapshot from step 1
    # cannot stand for step 3, so it started again
    longer = DiesAt(sampler, 99)
    with pytest.raises(Killed):
        fit(short, Run("full", 4, short.settings(), "x.pt", "full", snapshot_at=1), DiesAt(sampler, 3), frozen,
            1, "cpu", root / "c", log)
    resumed, _ = fit(params, Run("full", 6, params.settings(), "x.pt", "full", snapshot_at=1), longer, frozen,
                     1, "cpu", root / "c", log)
    assert longer.calls == 1 + 4  # the preview, then steps 3-6 only
    assert resumed["history"] == whole["history"]
    for k, v in whole["model"].items():
        assert torch.equal(v, resumed["model"][k]), k
    for k, v in whole["snapshot"].items():
        assert torch.equal(v, resumed["snapshot"][k]), k


def test_pairs_come_from_different_train_houses(root):
    fakes.make_dataset(root, houses=3, heldout=1, size=(32, 64))
    sampler = PanoSampler(root, (32, 64))
    assert "house3" not in sampler.scans
    _, _, picks = sampler.pairs(np.random.default_rng(0), 50, "cpu")
    assert all(a != b for a, _, b, _ in picks)
    assert {a for a, *_ in picks} == set(sampler.scans)


def test_a_seed_path_off_the_graph_is_named_before_training(root):
    import json

    from schemas.errors import DataError

    path = root / "annotations" / "R2R_source.json"
    episodes = json.loads(path.read_text())
    episodes[1]["path"][2] = "nowhere"
    path.write_text(json.dumps(episodes))
    with pytest.raises(DataError) as err:
        PanoSampler(root, (32, 64), episodes=True)
    assert err.value.record == 1 and err.value.field == "path[2]" and "nowhere" in str(err.value)
