"""SSR's optional inputs and evaluation (docs/validation.md 3.5) on a constructed observation:
``depth`` feeds the current view's depth statistics to the policy, ``sample_eval`` makes the
greedy walk draw from the policy (argmax of logits plus Gumbel noise) in eval mode only."""
from __future__ import annotations

import numpy as np
import torch

from stages.nav.agents import agent_config, make_policy
from stages.nav.agents.ssr import ACTIONS, DEPTH_DIM
from stages.nav.env import Detections, Observation
from stages.nav.knowledge import load_graph

FEAT = 16


def _text(names):
    g = torch.Generator().manual_seed(len(names))
    return torch.randn(len(names), 8, generator=g).numpy()


def _obs(depth_scale: float = 1.0, rows: int = 3) -> Observation:
    kg = load_graph()
    goal = next(c for c in kg.mpcat40 if c is not None)
    g = torch.Generator().manual_seed(0)
    t = lambda *s: torch.rand(*s, generator=g)  # noqa: E731
    cls = torch.full((rows, 36, 8), -1, dtype=torch.long)
    cls[:, :, 0] = goal
    return Observation(rows=torch.arange(rows), keep=None, step=torch.zeros(rows, dtype=torch.long),
                       node=torch.zeros(rows, dtype=torch.long), view=torch.full((rows,), 13),
                       goal_class=torch.full((rows,), goal), view_angles=t(rows, 36, 4),
                       view_feats=t(rows, 36, FEAT), depth=t(rows, 36, DEPTH_DIM) * 5 * depth_scale,
                       objects=Detections(cls=cls, category=cls.clone(), instance=torch.zeros_like(cls),
                                          geom=t(rows, 36, 8, 6)))


def _policy(**overrides):
    torch.manual_seed(0)
    return make_policy("ssr", agent_config("ssr", overrides), 1, FEAT, 4, text_encoder=_text)


def _logits(policy, obs):
    with torch.no_grad():
        state = policy.start(obs, None)
        return policy.act(state, obs, None)[0]


def test_ssr_depth_reaches_the_policy_only_when_switched_on():
    on, off = _policy(depth=True), _policy()
    assert on.fc[0].in_features == off.fc[0].in_features + DEPTH_DIM
    near, far = _obs(0.2), _obs(1.0)
    assert not torch.allclose(_logits(on, near), _logits(on, far))
    assert torch.equal(_logits(off, near), _logits(off, far))  # the paper's inputs: depth unread


def test_ssr_sample_eval_draws_from_the_policy_in_eval_mode_only():
    p = _policy(sample_eval=True)
    obs = _obs()
    p.train()
    assert torch.equal(_logits(p, obs), _logits(p, obs))  # training: the rollout's own sampling
    plain = _policy()
    plain.eval()
    base = _logits(plain, obs)
    probs = torch.softmax(base[0, [int(a) for a in ACTIONS]], dim=0)
    p.eval()
    torch.manual_seed(1)
    picks = np.array([int(_logits(p, obs)[0].argmax()) for _ in range(3000)])
    freq = torch.tensor([(picks == int(a)).mean() for a in ACTIONS], dtype=torch.float32)
    assert torch.allclose(freq, probs, atol=0.03), (freq, probs)
    assert torch.isinf(_logits(p, obs)[0]).sum() == base.shape[1] - len(ACTIONS)  # absent actions stay -inf
