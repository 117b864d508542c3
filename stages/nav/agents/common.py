"""What every agent shares: feature dropout, rollouts and the losses.

An agent is a ``Policy``. It sees the observations and the environment's ``EnvInfo``; while it
trains, ``rollout`` also hands it the environment's ``Supervision`` (the teacher, the distance
to the goal, the gold path), from which agents with auxiliary losses draw their labels; in
greedy evaluation (``argmax``) it gets none. ``start`` reads the instructions of a freshly
reset batch and returns its recurrent state, ``act`` scores the actions of one observation (panoramic: slot 0 is STOP,
then the candidates; low-level: one logit per ``Low`` action, -inf for those the agent lacks)
and returns the critic's value and the next state, ``select`` keeps the rows of the state that
are still navigating (``Observation.keep``). A state may carry ``"aux"``, the step's auxiliary
loss summed over rows (a progress monitor, matching modules), and ``correct`` may move episodes
before a decision through the ``walk`` it is given (KIM-Net's backtracking). ``rollout`` drives a ``NavEnv`` with one of
five feedbacks, as EnvDrop's ``rollout(feedback=...)`` does:

* ``teacher``: the shortest-path teacher's action is taken and the cross-entropy to it is the
  imitation (IL) loss;
* ``student``: actions are sampled from the policy, the cross-entropy is to the teacher's
  action where the agent stands (R2R's student forcing; KIM-Net);
* ``scheduled``: the teacher's action with probability ``teacher_prob``, else a sampled one,
  cross-entropy to the teacher's (scheduled sampling; seed 000);
* ``sample``: actions are sampled from the policy; the A2C loss uses the ``reward`` (``envdrop``:
  +2 / -2 at STOP within / beyond 3 m of the goal, +1 / -1 per move by the sign of the distance
  it gained; ``ssr``: -0.01 a step, +10 at a successful STOP, SSR s4.2), returns discounted by
  ``gamma``, the critic's value as the baseline;
* ``argmax``: greedy evaluation.

Feature dropout is drawn once per batch (docs/validation.md 3.7: a per-step ``bernoulli_`` was a
quarter of a step): ``feature`` draws a channel mask per episode, ``environment`` one mask for
the whole batch (EnvDrop's environmental dropout: the batch sees one "new" environment).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Literal

import torch
import torch.nn.functional as F
from torch import nn

from stages.lib.precision import autocast
from stages.nav.env import STOP, EnvInfo, NavEnv, NavEpisode, Observation, Space, Supervision
from stages.nav.metrics import MetricOptions

Feedback = Literal["teacher", "student", "scheduled", "sample", "argmax"]
IMITATION = ("teacher", "student", "scheduled")
"""Feedbacks whose loss is the cross-entropy to the teacher."""
DropMode = Literal["none", "feature", "environment"]

SUCCESS_M = MetricOptions().threshold
"""R2R's success radius (the metrics' d_th): the reward at STOP and the learning curves' SR use it."""


def feature_mask(mode: DropMode, p: float, batch: int, dim: int, generator: torch.Generator | None) -> torch.Tensor | None:
    """(B or 1, D) inverted-dropout mask over feature channels, or None for no dropout."""
    if mode == "none" or p <= 0:
        return None
    rows = 1 if mode == "environment" else batch
    keep = torch.rand((rows, dim), generator=generator) >= p  # drawn on the CPU: one stream on any device
    return keep.float() / (1.0 - p)


def masked(feats: torch.Tensor, mask: torch.Tensor | None, rows: torch.Tensor) -> torch.Tensor:
    """``feats`` (A, N, D) of the observation's rows with their batch's dropout mask applied."""
    if mask is None:
        return feats
    m = mask.to(feats.device)
    m = m if m.shape[0] == 1 else m[rows]
    return feats * m[:, None, :]


class Policy(nn.Module):
    """The interface ``rollout`` drives (see the module docstring)."""

    space: ClassVar[Space] = "panoramic"
    """The action space of the agent's environment (``NavEnv``)."""
    backward: ClassVar[bool] = False
    """Low-level space: whether BACKWARD is an action."""
    views: ClassVar[bool] = False
    """Whether the agent reads per-view depth and object detections (``stages.nav.viewstats``)."""
    objectgoal: ClassVar[bool] = False
    """Whether the agent finds objects (object-goal episodes, docs/validation.md 4) rather than
    following instructions."""
    text: ClassVar[bool] = False
    """Whether the constructor takes ``text_encoder`` (texts -> embeddings: the dataset's CLIP)."""

    def start(self, obs: Observation, info: EnvInfo, sup: Supervision | None = None):
        """The state of a freshly reset batch (``sup``: training only, see the module docstring)."""
        raise NotImplementedError

    def act(self, state, obs: Observation, mask: torch.Tensor | None, sup: Supervision | None = None):
        """(logits before the candidate mask, value (A,), next state)."""
        raise NotImplementedError

    # The state is a dict of per-row tensors; ``act`` puts the observation's candidate angles
    # in it, so that the chosen one becomes the next step's previous-action feature.
    def remember(self, state, obs: Observation, action: torch.Tensor):
        """The state after choosing ``action``: the chosen candidate's angle feature is kept."""
        prev = state["cand_angles"][torch.arange(len(action), device=action.device), action]
        return {**state, "prev": prev}

    def select(self, state, keep: torch.Tensor):
        """The rows of the state still navigating (this step's candidate angles are dropped)."""
        return {k: v[keep] for k, v in state.items() if k != "cand_angles"}

    def correct(self, state, obs: Observation, walk):
        """(state, observation) before the next decision; ``walk(targets)`` moves the running
        episodes to viewpoints along shortest paths (the panoramic space's ``walk``). Agents
        that never move on their own return them as they are."""
        return state, obs


@dataclass
class Rollout:
    il_loss: torch.Tensor        # summed cross-entropy to the teacher / episodes (imitation feedbacks)
    rl_loss: torch.Tensor        # A2C loss / decisions (sample feedback)
    aux_loss: torch.Tensor       # the states' summed auxiliary losses / episodes
    decisions: int               # decisions taken by all episodes together
    reward: float                # mean return per episode (sample feedback)
    start: dict                  # the state the rollout began from (the encoded instructions)


Reward = Literal["envdrop", "ssr"]


def _move_rewards(before: torch.Tensor, after: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
    """EnvDrop's reward: at STOP +2 / -2 by success, else the sign of the distance gained."""
    at_stop = torch.where(after < SUCCESS_M, 2.0, -2.0)
    move = torch.sign(before - after)
    return torch.where(stop, at_stop, move.to(at_stop.dtype))


def _ssr_rewards(success: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
    """SSR's reward (s4.2): -0.01 a step, +10 for DONE at the goal, facing it."""
    return torch.where(stop & success, 10.0, 0.0) - 0.01


def rollout(policy: Policy, env: NavEnv, episodes: Sequence[NavEpisode], feedback: Feedback,
            mask: torch.Tensor | None = None, gamma: float = 0.9, entropy_weight: float = 0.01,
            critic_weight: float = 0.5, generator: torch.Generator | None = None,
            teacher_prob: float = 1.0, reward: Reward = "envdrop", start: dict | None = None) -> Rollout:
    """Run one batch of episodes to the end (see the module docstring); ``start``: the state
    another rollout of the same episodes began from (``Rollout.start``), reused instead of
    encoding the instructions again."""
    obs = env.reset(episodes)
    B = len(episodes)
    # What training may read: the teacher and distances for the losses, and for the policy's
    # auxiliary labels; greedy evaluation sees observations only.
    sup = None if feedback == "argmax" else env.supervision()
    state = policy.start(obs, env.info, sup) if start is None else start
    first = state
    walk = getattr(env, "walk", None)
    device = obs.node.device
    il = torch.zeros((), device=device)
    aux = torch.zeros((), device=device)
    steps: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]] = []
    decisions = 0
    while len(obs):
        state, obs = policy.correct(state, obs, walk)
        logits, value, state = policy.act(state, obs, mask, sup)
        if "aux" in state:
            aux = aux + state.pop("aux")
        # The actions that exist: the map's nodes (topo), the candidates (panoramic), or what
        # the agent's logits leave finite (low-level).
        valid = obs.map.mask if obs.map is not None else obs.cand.mask if obs.cand is not None else None
        if valid is not None:
            logits = logits.masked_fill(~valid, float("-inf"))
        rows = obs.rows
        teacher = sup.teacher() if feedback in IMITATION else None
        if feedback in IMITATION:
            # A teacher action the agent cannot take (a low-level agent without UP / DOWN on
            # stairs) is followed where the teacher drives, but not learnt.
            target = logits.gather(1, teacher[:, None]).squeeze(1)
            learnable = torch.isfinite(target)
            if learnable.any():
                il = il + F.cross_entropy(logits[learnable], teacher[learnable], reduction="sum")
        if feedback == "argmax":
            action = logits.argmax(dim=1)
        elif feedback == "teacher":
            action = teacher
        else:
            dist = torch.distributions.Categorical(logits=logits)
            # Sampled on the CPU from the generator, so that a seed draws the same actions anywhere.
            action = torch.multinomial(dist.probs.detach().cpu(), 1, generator=generator).squeeze(1).to(device)
            if feedback == "scheduled":
                take = torch.rand(len(action), generator=generator) < teacher_prob
                action = torch.where(take.to(device) | ~learnable, teacher, action)
        before = sup.dist_to_goal() if feedback == "sample" else None
        state = policy.remember(state, obs, action)
        decisions += len(rows)
        obs = env.step(action)
        if feedback == "sample":
            if reward == "ssr":
                success = torch.as_tensor(env.success(rows.cpu().numpy()), device=device)
                r = _ssr_rewards(success, action == STOP).float()
            else:
                after = torch.as_tensor(env.goal_distance(rows.cpu().numpy()), dtype=before.dtype, device=device)
                r = _move_rewards(before, after, action == STOP).float()
            steps.append((rows, r, value, dist.log_prob(action), dist.entropy()))
        if len(obs):
            state = policy.select(state, obs.keep)
    rl = torch.zeros((), device=device)
    mean_return = 0.0
    if steps:
        ret = torch.zeros(B, device=device)
        for rows, r, value, logp, ent in reversed(steps):
            # A row that ended at this step has no later step, so its entry of ``ret`` is 0.
            ret[rows] = r + gamma * ret[rows]
            r = ret[rows]
            adv = (r - value).detach()
            rl = rl + (-(logp * adv).sum() + critic_weight * 0.5 * ((r - value) ** 2).sum()
                       - entropy_weight * ent.sum())
        mean_return = float(ret.mean())
    # EnvDrop's normalize_loss='total': the A2C loss per decision, so that long sampled walks
    # do not outweigh the imitation term.
    return Rollout(il / B, rl / max(1, decisions), aux / B, decisions, mean_return, first)


@torch.no_grad()
def predict(policy: Policy, env: NavEnv, episodes: Sequence[NavEpisode], batch_size: int = 256,
            desc: str | None = None, outcomes: bool = False):
    """Greedy trajectories of ``episodes``: (flat global nodes, lengths) in their order; with
    ``outcomes``, ((flat, lengths), final views, stopped, actions taken): what object-goal
    scoring reads. With ``desc``, a bar over the batches (when step bars are on: the flywheel
    scores 500K pairs)."""
    import numpy as np

    from pipeline.progress import step_range

    was = policy.training
    policy.eval()
    parts = []
    batches = range(0, len(episodes), batch_size)
    for b in (step_range(0, len(batches), desc, unit="batch") if desc else range(len(batches))):
        lo = batches[b]
        with autocast(next(policy.parameters()).device):  # bf16 where native, as in training
            rollout(policy, env, episodes[lo:lo + batch_size], "argmax")
        parts.append((*env.paths(), env.final_views(), env.stopped.copy(), env.steps.copy()))
    policy.train(was)
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        parts = [(empty, empty, empty, np.zeros(0, dtype=bool), empty)]
    flat, lens, views, stopped, steps = (np.concatenate([q[i] for q in parts]) for i in range(5))
    return ((flat, lens), views, stopped, steps) if outcomes else (flat, lens)


class SoftDotAttention(nn.Module):
    """EnvDrop's ``SoftDotAttention``: query -> weighted context (and, with ``output``, the
    tanh of the query and the context combined, the "h tilde")."""

    def __init__(self, query_dim: int, ctx_dim: int, output: bool = True):
        super().__init__()
        self.linear_in = nn.Linear(query_dim, ctx_dim, bias=False)
        self.linear_out = nn.Linear(query_dim + ctx_dim, query_dim, bias=False) if output else None

    def scores(self, h: torch.Tensor, ctx: torch.Tensor) -> torch.Tensor:
        return torch.bmm(ctx, self.linear_in(h).unsqueeze(2)).squeeze(2)

    def forward(self, h: torch.Tensor, ctx: torch.Tensor, mask: torch.Tensor | None = None):
        logits = self.scores(h, ctx)
        if mask is not None:
            logits = logits.masked_fill(~mask, float("-inf"))
        attn = torch.softmax(logits, dim=1)
        weighted = torch.bmm(attn.unsqueeze(1), ctx).squeeze(1)
        if self.linear_out is None:
            return weighted
        return torch.tanh(self.linear_out(torch.cat([weighted, h], dim=1))), weighted
