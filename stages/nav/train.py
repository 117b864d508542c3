"""One validation run: train an agent for a fixed number of updates, then evaluate it.

An update follows the agent's paper (its config's ``recipe``), gradients clipped at 40:

* ``il+a2c`` (EnvDrop, VLN-BERT): a teacher-forced rollout (the IL loss) and a sampled rollout
  (the A2C loss) over the same batch, ``il_weight * IL + A2C``;
* ``scheduled`` (seed 000): one rollout with scheduled sampling, the teacher's share falling
  linearly from 1 to ``final_teacher_prob`` over the run; IL + the auxiliary loss;
* ``student`` (KIM-Net): one student-forced rollout, IL + the matching losses;
* ``a2c`` (SSR): one sampled rollout, A2C with the config's ``reward``, ``gamma`` and
  ``entropy_weight``.

A config with ``pretrain_updates`` first trains that many updates on source batches alone:
``pretrain = "matching"`` trains the matching losses (KIM-Net: teacher and student rollouts in
turn, so that they see both on-track and off-track walks), ``"imitation"`` the IL loss of
teacher rollouts (SSR's behaviour-cloning warm start).

With an
augmentation pool (S+G, S+B) updates alternate source and pool batches 1:1 (EnvDrop's
``train_val_augment``), so every condition gets the same number of updates. A pool batch comes
with the dropout mask its instructions were written under (S+B: the speaker saw the same
environment the follower sees) or draws a new one.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from stages.nav.agents.common import Policy, feature_mask, rollout
from stages.nav.env import NavEnv, NavEpisode

Batch = tuple[list[NavEpisode], "torch.Tensor | None"]


@dataclass
class Pool:
    """Augmentation episodes, in chunks that share a dropout mask (None: draw one per batch)."""

    chunks: list[tuple[list[NavEpisode], torch.Tensor | None]]

    @classmethod
    def plain(cls, episodes: Sequence[NavEpisode]) -> "Pool":
        return cls([(list(episodes), None)])

    def __len__(self) -> int:
        return sum(len(c) for c, _ in self.chunks)


class Batches:
    """Endless shuffled batches of a list of episodes, epoch by epoch."""

    def __init__(self, episodes: Sequence[NavEpisode], batch_size: int, rng: np.random.Generator):
        if not episodes:
            raise ValueError("no episodes to train on")
        self.episodes, self.batch_size, self.rng = list(episodes), batch_size, rng
        self.order: list[int] = []

    def next(self) -> list[NavEpisode]:
        if len(self.order) < self.batch_size:
            self.order += self.rng.permutation(len(self.episodes)).tolist()
        take, self.order = self.order[:self.batch_size], self.order[self.batch_size:]
        return [self.episodes[i] for i in take]


@dataclass
class Curves:
    update: list[int] = field(default_factory=list)
    il_loss: list[float] = field(default_factory=list)
    aux_loss: list[float] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    evals: list[dict] = field(default_factory=list)
    pretrain_loss: list[float] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"update": self.update, "il_loss": self.il_loss, "aux_loss": self.aux_loss, "reward": self.reward,
                "evals": self.evals, "pretrain_loss": self.pretrain_loss}


def optimizer(policy: Policy, name: str, lr: float) -> torch.optim.Optimizer:
    if name == "rmsprop":
        return torch.optim.RMSprop(policy.parameters(), lr=lr)
    if name == "adam":
        return torch.optim.Adam(policy.parameters(), lr=lr)
    if name == "adamw":
        return torch.optim.AdamW(policy.parameters(), lr=lr, weight_decay=0.01)
    raise ValueError(f"unknown optimizer {name!r} (rmsprop, adam or adamw)")


def train(policy: Policy, cfg, env: NavEnv, source: Sequence[NavEpisode], pool: Pool | None,
          updates: int, batch_size: int, seed: int, rl: bool = True, curve_every: int = 0,
          evaluate: Callable[[Policy], dict] | None = None,
          progress: Callable[[int], None] | None = None) -> Curves:
    """Train ``policy`` in place for ``updates`` updates (after the recipe's pre-training, if
    any); returns its learning curves."""
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    opt = optimizer(policy, cfg.optimizer, cfg.lr)
    src = Batches(source, batch_size, rng)
    chunks = [Batches(c, batch_size, rng) for c, _ in pool.chunks] if pool is not None and len(pool) else []
    dim = env.data.features.shape[-1]
    curves = Curves()
    policy.train()

    def step(loss: torch.Tensor) -> None:
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 40.0)
        opt.step()

    for u in range(getattr(cfg, "pretrain_updates", 0)):  # KIM-Net and SSR pre-train
        batch = src.next()
        mask = feature_mask(cfg.envdrop, cfg.feature_dropout, len(batch), dim, gen)
        matching = cfg.pretrain == "matching"
        out = rollout(policy, env, batch, "student" if matching and u % 2 else "teacher", mask, generator=gen)
        loss = out.aux_loss if matching else out.il_loss
        step(loss)
        curves.pretrain_loss.append(float(loss.detach()))
    for u in range(updates):
        mask = None
        if chunks and u % 2 == 1:
            k = int(rng.integers(len(chunks)))
            batch, mask = chunks[k].next(), pool.chunks[k][1]
        else:
            batch = src.next()
        if mask is None:
            mask = feature_mask(cfg.envdrop, cfg.feature_dropout, len(batch), dim, gen)
        reward = float("nan")
        if cfg.recipe == "il+a2c":
            il = rollout(policy, env, batch, "teacher", mask)
            loss = il.il_loss + il.aux_loss
            if rl:
                sampled = rollout(policy, env, batch, "sample", mask, generator=gen)
                loss = cfg.il_weight * loss + sampled.rl_loss
                reward = sampled.reward
        elif cfg.recipe == "scheduled":
            p = 1.0 - (1.0 - cfg.final_teacher_prob) * u / max(1, updates - 1)
            il = rollout(policy, env, batch, "scheduled", mask, generator=gen, teacher_prob=p)
            loss = il.il_loss + il.aux_loss
        elif cfg.recipe == "student":
            il = rollout(policy, env, batch, "student", mask, generator=gen)
            loss = il.il_loss + il.aux_loss
        elif cfg.recipe == "a2c":
            il = rollout(policy, env, batch, "sample", mask, generator=gen, gamma=cfg.gamma,
                         entropy_weight=cfg.entropy_weight, reward=cfg.reward)
            loss = il.rl_loss + il.aux_loss
            reward = il.reward
        else:
            raise ValueError(f"unknown training recipe {cfg.recipe!r} (il+a2c, scheduled, student or a2c)")
        step(loss)
        # The IL loss per decision: comparable across batches of different path lengths.
        decisions = max(1, il.decisions)
        curves.update.append(u + 1)
        curves.il_loss.append(float(il.il_loss.detach()) * len(batch) / decisions)
        curves.aux_loss.append(float(il.aux_loss.detach()))
        curves.reward.append(reward)
        if evaluate is not None and curve_every and ((u + 1) % curve_every == 0 or u + 1 == updates):
            curves.evals.append({"update": u + 1, **evaluate(policy)})
        if progress is not None:
            progress(u + 1)
    return curves


def seconds_per_update(policy_factory: Callable[[], Policy], cfg, env, source, batch_size: int,
                       n: int = 20, seed: int = 0) -> float:
    """Wall seconds of one update of the agent's recipe (the first ``n`` timed): docs/validation.md 3.7's
    calibration, used by ``bench_validate`` to choose each agent's update count."""
    policy = policy_factory()
    t = time.perf_counter()
    train(policy, cfg, env, source, None, n, batch_size, seed)
    return (time.perf_counter() - t) / n
