"""The seed papers' agents (docs/validation.md 3.3-3.6): seed 000's CNN+GRU fusion on low-level
actions, KIM-Net, SSR on object goals and VLN-KHVR on the topological map. Their parts on
constructed input (entity abstraction, the path raster, backtracking), then each learning on the
tiny dataset, and every ablation switch changing what the model computes."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from schemas.layout import Dataset
from stages.nav.agents import ABLATIONS, AGENTS, INFERENCE_SWITCHES, agent_config, make_policy, switch_overrides
from stages.clip.model import load_clip
from stages.nav.agents.common import predict, rollout
from stages.nav.agents.kimnet import abstract_words, raster_paths
from stages.nav.baselines import random_walk_predictions
from stages.nav.data import split_val_seen, training_episodes
from stages.nav.spaces import make_env
from stages.nav.envdata import EnvData, speaker_tokenizer
from stages.nav.evaluate import R2REvaluation
from stages.nav.train import train
from stages.nav.viewstats import ViewTables
from stages.world.catalog import MPCAT40_INDEX, ROOM_TYPES

SEED_AGENTS = ("cnngru", "kimnet", "khvr")


def test_entity_abstraction_of_hand_written_instructions():
    words, cats = abstract_words("Walk past the couch and stop at the dining table in the kitchen.")
    assert " ".join(words) == "walk past the X1 and stop at the X2 in the X3 ."
    assert cats == [MPCAT40_INDEX["sofa"], MPCAT40_INDEX["table"], len(MPCAT40_INDEX) + ROOM_TYPES.index("kitchen")]
    # Longest first ("chest of drawers", not "chest"), numbering per instruction, plain words kept.
    words, cats = abstract_words("Turn left at the chest of drawers, then wait by the lamp")
    assert " ".join(words) == "turn left at the X1 , then wait by the X2"
    assert cats == [MPCAT40_INDEX["chest_of_drawers"], MPCAT40_INDEX["lighting"]]
    assert abstract_words("go straight and stop") == (["go", "straight", "and", "stop"], [])


def test_path_raster_of_a_hand_drawn_path():
    # An L: 4 m east, then 2 m north, at 0.5 m a pixel from the centre (16, 16).
    pts = torch.tensor([[[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 0.0]]])
    img, scale = raster_paths(pts, torch.tensor([3]))
    assert scale.tolist() == [0.5]
    line = img[0, 0]
    expected = torch.zeros(32, 32)
    expected[16, 16:25] = 1   # east: columns 16..24 of the centre row
    expected[12:17, 24] = 1   # north: up from row 16 to row 12 in column 24
    assert torch.equal(line, expected)  # the fourth point lies beyond the path's length
    assert img[0, 1].sum() == 9 and img[0, 1, 15:18, 15:18].all()
    # A point 20 m away doubles the scale twice (0.5 -> 2 m a pixel: +-30 m fits).
    img, scale = raster_paths(torch.tensor([[[1.0, 1.0], [1.0, 21.0]]]), torch.tensor([2]))
    assert scale.tolist() == [2.0]
    assert img[0, 0, :, 16].nonzero().squeeze(1).tolist() == list(range(6, 17))


def _setup(root, agent):
    ds = Dataset(root)
    train_eps, _ = split_val_seen(ds.episodes("train"), 4)
    keep = {e.path_id for e in train_eps}
    source = [e for e in training_episodes(root, "train", "r2r") if int(e.instr_id.split("_")[0]) in keep]
    scans = sorted({e.scan for e in source})
    kind = AGENTS[agent][1]
    data = EnvData.from_dataset(ds, scans, views=ViewTables.build(ds, scans))
    tok = speaker_tokenizer(ds)
    env = make_env(data, kind.space, backward=kind.backward, tokenizer=tok, depth=True, objects=True)
    env.text_encoder = load_clip(ds.root / "checkpoints" / "clip.pt").encode_text  # for the agents with ``text``
    return train_eps, source, data, env, tok


@pytest.fixture(scope="module", params=SEED_AGENTS)
def setup(request, tiny):
    return request.param, _setup(tiny, request.param)


def _policy(agent, cfg, env, tok, seed=0):
    torch.manual_seed(seed)
    return make_policy(agent, cfg, len(tok), env.data.features.shape[-1], 4 * env.tile, text_encoder=env.text_encoder)


# The tiny profile's counts (KIM-Net with its tiny pre-training), with a margin. KHVR at 50 updates
# ended between SR 0.08 and 0.39 over four seeds on the tiny dataset of 2026-12-25 (seed 0 under the
# bar); at 80 between 0.22 and 0.36.
UPDATES = {"cnngru": 60, "kimnet": 80, "khvr": 80}
AUX_LOSS = {"cnngru", "kimnet"}
"""The agents with an auxiliary loss (CNN+GRU's progress monitor, KIM-Net's matching modules)."""


def test_seed_agent_learns_above_the_random_walk(setup):
    torch.set_num_threads(1)
    agent, (train_eps, source, data, env, tok) = setup
    cfg = agent_config(agent, {"pretrain_updates": 20} if agent == "kimnet" else {})
    policy = _policy(agent, cfg, env, tok)
    evaluation = R2REvaluation(train_eps, data.graphs)
    before = evaluation.score_arrays(*predict(policy, env, source)).summary["SR"]
    curves = train(policy, cfg, env, source, None, UPDATES[agent], 32, seed=0)
    after = evaluation.score_arrays(*predict(policy, env, source)).summary["SR"]
    random_sr = evaluation.score(random_walk_predictions(data, source)).summary["SR"]
    loss = np.asarray(curves.il_loss)
    assert loss[-10:].mean() < 0.85 * loss[:10].mean(), f"IL loss {loss[:10].mean():.2f} -> {loss[-10:].mean():.2f}"
    assert after > random_sr + 0.1, f"SR on training episodes {after:.2f}, random walk {random_sr:.2f}"
    assert after > before
    aux = np.asarray(curves.aux_loss)
    if agent in AUX_LOSS:  # the progress monitor / the matching modules learn too
        assert (aux > 0).all(), f"{agent}'s auxiliary loss is zero at {np.flatnonzero(aux <= 0)[:5]}"
        assert aux[-10:].mean() < aux[:10].mean()
    else:
        assert not aux.any()
    if agent == "kimnet":
        assert np.mean(curves.pretrain_loss[-5:]) < np.mean(curves.pretrain_loss[:5])


def test_every_switch_changes_the_computation(setup):
    """Each ablation, from the same initial weights, scores the same batch differently."""
    agent, (_, source, _, env, tok) = setup
    batch = source[:16]

    def loss(overrides):
        policy = _policy(agent, agent_config(agent, overrides), env, tok).eval()
        with torch.no_grad():
            out = rollout(policy, env, batch, "teacher")
        return float(out.il_loss)

    full = loss({})
    for switch in ABLATIONS[agent]:
        assert loss(switch_overrides(agent, switch)) != pytest.approx(full, rel=1e-6), switch


def test_kimnet_backtracks_when_phi_drops(tiny):
    """A constructed case: phi_t forced to 0 makes the agent walk back to its last landmark
    (the start), exclude the branch it took and choose again; with self-correction off it never
    walks back. At most two backtracks an episode."""
    train_eps, source, data, env, tok = _setup(tiny, "kimnet")
    assert INFERENCE_SWITCHES["kimnet"] == ["self_correction=false"]
    policy = _policy("kimnet", agent_config("kimnet"), env, tok).eval()
    with torch.no_grad():
        policy.phi_out.bias.fill_(-50.0)   # phi_t ~ 0: always off track
        policy.psi_out.bias.fill_(-50.0)   # Psi_t ~ 0: no landmark reached, so the start stays the last
    batch = source[:8]
    seen = {"back": 0}
    correct, act = type(policy).correct, type(policy).act

    def counting(self, state, obs, walk):
        before = state["backtracks"].clone()
        state, obs = correct(self, state, obs, walk)
        back = state["backtracks"] > before
        seen["back"] += int(back.sum())
        assert torch.equal(obs.node[back], state["lm_node"][back])  # walked back to the landmark
        assert (state["exclude"][back] >= 0).all()                   # and will not take that branch again
        return state, obs

    def never_stop(self, state, obs, mask, sup=None):  # keeps walking, so that phi_t is read again and again
        logits, value, state = act(self, state, obs, mask, sup)
        return logits.index_fill(1, torch.tensor([0]), float("-inf")), value, state

    policy.act = never_stop.__get__(policy)
    policy.correct = counting.__get__(policy)
    with torch.no_grad():
        rollout(policy, env, batch, "argmax")
    with_back = env.trajectories()
    assert 0 < seen["back"] <= 2 * len(batch)
    starts = [e.path[0] for e in batch]
    assert any(t.count(s) > 1 for t, s in zip(with_back, starts)), "no trajectory came back to its start"

    policy.cfg = agent_config("kimnet", {"self_correction": False})
    seen["back"] = 0
    with torch.no_grad():
        rollout(policy, env, batch, "argmax")
    assert seen["back"] == 0
    assert env.trajectories() != with_back


def _objectgoal_setup(root):
    from stages.clip.model import load_clip
    from stages.nav.episodes import ObjectGoalConfig, goal_categories, house_episodes

    ds = Dataset(root)
    scans = ds.houses(["train"])
    data = EnvData.from_dataset(ds, scans, views=ViewTables.build(ds, scans))
    cfg = ObjectGoalConfig(min_train_houses=1, min_heldout_houses=1)
    cats = goal_categories(ds, cfg)
    episodes = [e for s in scans for e in house_episodes(ds, data, s, cats, cfg).episodes]
    env = make_env(data, "lowlevel", max_steps=cfg.max_actions, depth=True, objects=True)
    return episodes, data, env, load_clip(ds.root / "checkpoints" / "clip.pt").encode_text


def _objectgoal_sr(policy, env, data, episodes) -> float:
    from stages.nav.episodes import nav_episodes, score_objectgoal

    policy.eval()
    with torch.no_grad():
        rollout(policy, env, nav_episodes(episodes), "argmax")
    policy.train()
    return score_objectgoal(episodes, data, env.paths(), env.final_views(), env.stopped, env.steps)["SR"]


def test_ssr_learns_object_goals_above_random_and_its_switch_matters(tiny):
    from stages.nav.agents.ssr import ACTIONS
    from stages.nav.episodes import nav_episodes, score_objectgoal

    torch.set_num_threads(1)
    episodes, data, env, text = _objectgoal_setup(tiny)
    few = episodes[:: max(1, len(episodes) // 300)]
    rng = np.random.default_rng(0)
    obs = env.reset(nav_episodes(few))
    while len(obs):
        obs = env.step(rng.choice([int(a) for a in ACTIONS], len(obs)))
    random_sr = score_objectgoal(few, data, env.paths(), env.final_views(), env.stopped, env.steps)["SR"]

    # The warm start (300 behaviour-cloning updates, the agent's default) must find goals well
    # above chance. SR after A2C is not asserted: 60 updates on these tiny houses move it either
    # way with the dataset's last bits (1% to 13% on builds of the same profile with other thread
    # counts); A2C's own signal, its return rising, is checked from a weaker start (150 updates),
    # over 120 updates: over 60 the return rose for two of three seeds on the tiny dataset of
    # 2026-12-25 (seed 0: 0.045 -> -0.041), over 120 for seed 0 too (0.045 -> 0.257).
    cfg = agent_config("ssr")
    torch.manual_seed(0)
    policy = make_policy("ssr", cfg, 1, data.features.shape[-1], 4 * env.tile, text_encoder=text)
    before = _objectgoal_sr(policy, env, data, few)
    warm = train(policy, cfg, env, nav_episodes(episodes), None, 0, 32, seed=0)
    warm_sr = _objectgoal_sr(policy, env, data, few)
    bc = np.asarray(warm.pretrain_loss)
    assert bc[-10:].mean() < 0.8 * bc[:10].mean(), f"imitation loss {bc[:10].mean():.2f} -> {bc[-10:].mean():.2f}"
    assert warm_sr > max(before, random_sr) + 0.03, f"SR {before:.3f} -> {warm_sr:.3f}, random {random_sr:.3f}"
    short = dataclasses.replace(cfg, pretrain_updates=150)
    torch.manual_seed(0)
    a2c = make_policy("ssr", short, 1, data.features.shape[-1], 4 * env.tile, text_encoder=text)
    curves = train(a2c, short, env, nav_episodes(episodes), None, 120, 32, seed=0)
    assert np.mean(curves.reward[-10:]) > np.mean(curves.reward[:10])  # A2C's return rises

    # gcn=false: the same weights, without the semantic-scene module, score a batch differently.
    off = make_policy("ssr", agent_config("ssr", {"gcn": False}), 1, data.features.shape[-1], 4 * env.tile,
                      text_encoder=text)
    off.load_state_dict(policy.state_dict())
    losses = []
    for p in (policy.eval(), off.eval()):
        with torch.no_grad():
            losses.append(float(rollout(p, env, nav_episodes(episodes[:16]), "teacher").il_loss))
    assert losses[0] != pytest.approx(losses[1], rel=1e-6)
