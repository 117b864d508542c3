"""One validation run: train an agent for a fixed number of updates, then evaluate it.

Every update is EnvDrop's: a teacher-forced rollout (the IL loss) and a sampled rollout (the A2C
loss) over the same batch, ``il_weight * IL + A2C``, gradients clipped at 40. With an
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

from stages.validate.agents.common import Policy, feature_mask, rollout
from stages.validate.env import GraphNavEnv, NavEpisode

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
    reward: list[float] = field(default_factory=list)
    evals: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"update": self.update, "il_loss": self.il_loss, "reward": self.reward, "evals": self.evals}


def optimizer(policy: Policy, name: str, lr: float) -> torch.optim.Optimizer:
    if name == "rmsprop":
        return torch.optim.RMSprop(policy.parameters(), lr=lr)
    if name == "adamw":
        return torch.optim.AdamW(policy.parameters(), lr=lr, weight_decay=0.01)
    raise ValueError(f"unknown optimizer {name!r} (rmsprop or adamw)")


def train(policy: Policy, cfg, env: GraphNavEnv, source: Sequence[NavEpisode], pool: Pool | None,
          updates: int, batch_size: int, seed: int, rl: bool = True, curve_every: int = 0,
          evaluate: Callable[[Policy], dict] | None = None,
          progress: Callable[[int], None] | None = None) -> Curves:
    """Train ``policy`` in place for ``updates`` updates; returns its learning curves."""
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    opt = optimizer(policy, cfg.optimizer, cfg.lr)
    src = Batches(source, batch_size, rng)
    chunks = [Batches(c, batch_size, rng) for c, _ in pool.chunks] if pool is not None and len(pool) else []
    dim = env.data.features.shape[-1]
    curves = Curves()
    policy.train()
    for u in range(updates):
        mask = None
        if chunks and u % 2 == 1:
            k = int(rng.integers(len(chunks)))
            batch, mask = chunks[k].next(), pool.chunks[k][1]
        else:
            batch = src.next()
        if mask is None:
            mask = feature_mask(cfg.envdrop, cfg.feature_dropout, len(batch), dim, gen)
        il = rollout(policy, env, batch, "teacher", mask)
        loss = il.il_loss
        reward = float("nan")
        if rl:
            sampled = rollout(policy, env, batch, "sample", mask, generator=gen)
            loss = cfg.il_weight * il.il_loss + sampled.rl_loss
            reward = sampled.reward
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 40.0)
        opt.step()
        # The IL loss per decision: comparable across batches of different path lengths.
        decisions = max(1, il.decisions)
        curves.update.append(u + 1)
        curves.il_loss.append(float(il.il_loss.detach()) * len(batch) / decisions)
        curves.reward.append(reward)
        if evaluate is not None and curve_every and ((u + 1) % curve_every == 0 or u + 1 == updates):
            curves.evals.append({"update": u + 1, **evaluate(policy)})
        if progress is not None:
            progress(u + 1)
    return curves


def seconds_per_update(policy_factory: Callable[[], Policy], cfg, env, source, batch_size: int,
                       n: int = 20, seed: int = 0) -> float:
    """Wall seconds of one IL + A2C update (the first ``n`` timed): VALIDATION.md 3.7's
    calibration, used by ``bench_validate`` to choose each agent's update count."""
    policy = policy_factory()
    t = time.perf_counter()
    train(policy, cfg, env, source, None, n, batch_size, seed)
    return (time.perf_counter() - t) / n
