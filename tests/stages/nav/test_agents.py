"""The agents learn: on the tiny dataset's training episodes the IL loss falls and the success
rate rises above the random walk's, for both agents, with IL + A2C as the validate stage trains."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from schemas.layout import Dataset
from stages.nav.agents import ABLATIONS, agent_config, make_policy, switch_overrides
from stages.nav.agents.common import feature_mask, predict, rollout
from stages.nav.baselines import random_walk_predictions
from stages.nav.data import split_val_seen, training_episodes
from stages.nav.spaces import make_env
from stages.nav.envdata import EnvData, speaker_tokenizer
from stages.nav.evaluate import R2REvaluation
from stages.nav.train import train


def _setup(root):
    ds = Dataset(root)
    train_eps, _ = split_val_seen(ds.episodes("train"), 4)
    keep = {e.path_id for e in train_eps}
    source = [e for e in training_episodes(root, "train", "r2r") if int(e.instr_id.split("_")[0]) in keep]
    data = EnvData.from_dataset(ds, sorted({e.scan for e in source}))
    tok = speaker_tokenizer(ds)
    return ds, train_eps, source, data, make_env(data, "panoramic", tokenizer=tok), tok


def _sr(evaluation, flat, lens) -> float:
    return evaluation.score_arrays(flat, lens).summary["SR"]


@pytest.mark.parametrize("agent,updates", [("envdrop", 60), ("vlnbert", 60)])
def test_agent_learns_above_the_random_walk(tiny, agent, updates):
    torch.set_num_threads(1)
    ds, train_eps, source, data, env, tok = _setup(tiny)
    evaluation = R2REvaluation(train_eps, data.graphs)
    cfg = agent_config(agent)
    torch.manual_seed(0)
    policy = make_policy(agent, cfg, len(tok), data.features.shape[-1], 4 * env.tile)
    before = _sr(evaluation, *predict(policy, env, source))
    curves = train(policy, cfg, env, source, None, updates, 32, seed=0)
    after = _sr(evaluation, *predict(policy, env, source))
    random_sr = evaluation.score(random_walk_predictions(data, source)).summary["SR"]
    loss = np.asarray(curves.il_loss)
    assert loss[-10:].mean() < 0.7 * loss[:10].mean(), f"IL loss {loss[:10].mean():.2f} -> {loss[-10:].mean():.2f}"
    assert after > random_sr + 0.1, f"SR on training episodes {after:.2f}, random walk {random_sr:.2f}"
    assert after > before


@pytest.mark.parametrize("agent", ["envdrop", "vlnbert"])
def test_key_idea_switch_changes_the_computation(tiny, agent):
    """The switch that removes each agent's key idea changes what a training rollout computes
    from the same weights, batch and random stream (EnvDrop's: no environmental dropout mask;
    VLN-BERT's: no recurrent state); a switch that did nothing would give the same loss."""
    ds, _, source, data, env, tok = _setup(tiny)
    batch = source[:16]

    def loss(cfg) -> float:
        torch.manual_seed(0)
        policy = make_policy(agent, cfg, len(tok), data.features.shape[-1], 4 * env.tile).eval()
        mask = feature_mask(cfg.envdrop, cfg.feature_dropout, len(batch), data.features.shape[-1],
                            torch.Generator().manual_seed(0))
        with torch.no_grad():
            return float(rollout(policy, env, batch, "teacher", mask).il_loss)

    full = loss(agent_config(agent))
    assert loss(agent_config(agent)) == full  # the same computation gives the same loss
    assert loss(agent_config(agent, switch_overrides(agent, ABLATIONS[agent][0]))) != pytest.approx(full, rel=1e-6)


def test_unknown_agent_setting_is_named():
    with pytest.raises(ValueError, match="no setting 'hidden_size'"):
        agent_config("envdrop", {"hidden_size": 3})
