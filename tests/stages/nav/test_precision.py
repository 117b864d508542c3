"""Every agent trains and predicts under a bf16 autocast (docs/validation.md 3.7): the validate
stage turns it on where the device multiplies bf16 natively (``stages.lib.precision``), so the
agents must not break there. Forced here on the CPU, whatever this machine's instructions are,
so that a dtype clash (a bf16 product written into an fp32 tensor, a bf16 RNN on a CPU oneDNN
has none for) fails on any machine, not only on one with bf16."""
from __future__ import annotations

import dataclasses

import pytest
import torch

from schemas.layout import Dataset
from stages.clip.model import load_clip
from stages.nav.agents import AGENTS, agent_config, make_policy
from stages.nav.agents.common import predict
from stages.nav.data import split_val_seen, training_episodes
from stages.nav.envdata import EnvData, speaker_tokenizer
from stages.nav.episodes import ObjectGoalConfig, goal_categories, house_episodes, nav_episodes
from stages.nav.spaces import make_env
from stages.nav.train import train
from stages.nav.viewstats import ViewTables


def _setup(root, agent):
    """(policy, cfg, env, training episodes) of ``agent`` on the tiny dataset's train houses."""
    ds = Dataset(root)
    scans = ds.houses(["train"])
    kind = AGENTS[agent][1]
    data = EnvData.from_dataset(ds, scans, views=ViewTables.build(ds, scans))
    text = load_clip(ds.root / "checkpoints" / "clip.pt").encode_text
    tok = speaker_tokenizer(ds)
    if kind.objectgoal:
        goals = ObjectGoalConfig(min_train_houses=1, min_heldout_houses=1)
        cats = goal_categories(ds, goals)
        episodes = nav_episodes([e for s in scans for e in house_episodes(ds, data, s, cats, goals).episodes])
        env = make_env(data, "lowlevel", max_steps=goals.max_actions, depth=True, objects=True)
    else:
        train_eps, _ = split_val_seen(ds.episodes("train"), 4)
        keep = {e.path_id for e in train_eps}
        episodes = [e for e in training_episodes(root, "train", "r2r") if int(e.instr_id.split("_")[0]) in keep]
        env = make_env(data, kind.space, backward=kind.backward, tokenizer=tok, depth=kind.views,
                       objects=kind.views)
    cfg = agent_config(agent)
    if hasattr(cfg, "pretrain_updates"):
        cfg = dataclasses.replace(cfg, pretrain_updates=1)
    torch.manual_seed(0)
    policy = make_policy(agent, cfg, len(tok), data.features.shape[-1], 4 * env.tile, text_encoder=text)
    return policy, cfg, env, episodes[:32]


@pytest.mark.parametrize("agent", sorted(AGENTS))
def test_agent_trains_and_predicts_under_bf16_autocast(tiny, agent):
    torch.set_num_threads(1)
    policy, cfg, env, episodes = _setup(tiny, agent)
    before = [p.detach().clone() for p in policy.parameters()]
    with torch.autocast("cpu", dtype=torch.bfloat16):
        curves = train(policy, cfg, env, episodes, None, 2, 16, seed=0)
        flat, lens = predict(policy, env, episodes)
    losses = curves.il_loss + curves.pretrain_loss + [r for r in curves.reward if r == r]
    assert losses and all(torch.isfinite(torch.tensor(losses))), losses
    assert all(p.dtype == torch.float32 for p in policy.parameters())  # the weights stay fp32
    assert any(not torch.equal(a, p) for a, p in zip(before, policy.parameters()))
    assert len(lens) == len(episodes) and (lens >= 1).all()
