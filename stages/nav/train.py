"""One validation run: train an agent to the plateau of its val_seen SPL, then restore the best
checkpoint (docs/validation.md 3.7).

An update follows the agent's paper (its config's ``recipe``), gradients clipped at 40:

* ``il+a2c`` (EnvDrop, VLN-BERT): a teacher-forced rollout (the IL loss) and a sampled rollout
  (the A2C loss) over the same batch, ``il_weight * IL + A2C``;
* ``scheduled`` (seed 000): one rollout with scheduled sampling, the teacher's share falling
  linearly from 1 to ``final_teacher_prob`` over the cap of updates; IL + the auxiliary loss;
* ``student`` (KIM-Net): one student-forced rollout, IL + the matching losses;
* ``a2c`` (SSR): one sampled rollout, A2C with the config's ``reward``, ``gamma`` and
  ``entropy_weight``.

A config with ``pretrain_updates`` first trains that many updates on source batches alone:
``pretrain = "matching"`` trains the matching losses (KIM-Net: teacher and student rollouts in
turn, so that they see both on-track and off-track walks), ``"imitation"`` the IL loss of
teacher rollouts (SSR's behaviour-cloning warm start).

With an augmentation pool (S+G, S+B) the ``schedule`` decides what an update is:

* ``accumulate`` (R2R-EnvDrop's ``--accumulateGrad``, ``r2r_src/train.py`` ``train()`` and
  ``r2r_src/agent.py`` ``Seq2SeqAgent.accumulate_gradient`` / ``optim_step``): one source batch
  and one pool batch, the gradients of both losses summed, then one clipped optimizer step. An
  augmented run then sees exactly the source batches of S, in the same order (the source and the
  pool draw from streams of their own);
* ``alternate`` (EnvDrop's default branch of the same loop): source and pool batches alternate
  1:1, each its own update, so an augmented run sees half of S's source batches.

In both, EnvDrop weighs the IL term of an augmented batch 3 times a source batch's (``ml_weight``
0.6 against 0.2, set before each call in ``train()``; A2C's weight is 1 for both): the caller's
``pool_il_scale`` (the ``il+a2c`` recipe with A2C only). A pool batch comes with the dropout mask
its instructions were written under (S+B: the speaker saw the same environment the follower sees)
or draws a new one.

With a ``Selection`` the run evaluates every ``every`` updates: the ``seen`` callback scores the
fixed val_seen subset, and its SPL alone picks the best checkpoint (a copy of the state_dict in
memory) and stops the run after ``patience`` evaluations without a better one, or at the cap;
the ``watch`` callback (val_unseen) is only recorded on the curve, never read. The best
checkpoint is restored before the function returns.
"""
from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import torch

from stages.lib.precision import autocast
from stages.nav.agents.common import Policy, feature_mask, rollout
from stages.nav.env import NavEnv, NavEpisode

Batch = tuple[list[NavEpisode], "torch.Tensor | None"]
Schedule = Literal["accumulate", "alternate"]
SCHEDULES = ("accumulate", "alternate")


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
class Selection:
    """Checkpoint selection on val_seen: every ``every`` updates (and at the cap) ``seen(policy)``
    gives the val_seen subset's point (``{"SR": .., "SPL": ..}``); the best ``metric`` is kept,
    and the run stops after ``patience`` evaluations without a better one (0: only at the cap).
    ``watch(policy)`` gives the other splits' points (``{"val_unseen": {...}}``), recorded on the
    curve and never read here."""

    every: int
    patience: int
    seen: Callable[[Policy], dict[str, float]]
    watch: Callable[[Policy], dict[str, dict[str, float]]] | None = None
    metric: str = "SPL"


@dataclass
class Curves:
    update: list[int] = field(default_factory=list)
    il_loss: list[float] = field(default_factory=list)
    aux_loss: list[float] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    evals: list[dict] = field(default_factory=list)
    pretrain_loss: list[float] = field(default_factory=list)
    updates_run: int = 0              # updates trained (pre-training not counted)
    updates_to_best: int | None = None  # the update of the restored checkpoint (None: no selection)
    best: float | None = None         # its val_seen value of the selection metric
    stopped: str = "cap"              # "cap" or "patience"

    def as_dict(self) -> dict:
        return {"update": self.update, "il_loss": self.il_loss, "aux_loss": self.aux_loss, "reward": self.reward,
                "evals": self.evals, "pretrain_loss": self.pretrain_loss, "updates_run": self.updates_run,
                "updates_to_best": self.updates_to_best, "best": self.best, "stopped": self.stopped}


def optimizer(policy: Policy, name: str, lr: float) -> torch.optim.Optimizer:
    if name == "rmsprop":
        return torch.optim.RMSprop(policy.parameters(), lr=lr)
    if name == "adam":
        return torch.optim.Adam(policy.parameters(), lr=lr)
    if name == "adamw":
        return torch.optim.AdamW(policy.parameters(), lr=lr, weight_decay=0.01)
    raise ValueError(f"unknown optimizer {name!r} (rmsprop, adam or adamw)")


def train(policy: Policy, cfg, env: NavEnv, source: Sequence[NavEpisode], pool: Pool | None,
          updates: int, batch_size: int, seed: int, rl: bool = True, schedule: Schedule = "alternate",
          pool_il_scale: float = 1.0, select: Selection | None = None,
          progress: Callable[[int], None] | None = None,
          on_batch: Callable[[str, list[NavEpisode], "torch.Tensor | None"], None] | None = None) -> Curves:
    """Train ``policy`` in place for at most ``updates`` updates (after the recipe's pre-training,
    if any), with ``select`` to the val_seen plateau and the best checkpoint restored; returns its
    learning curves. ``on_batch(kind, episodes, mask)`` sees every training batch ("pretrain",
    "source" or "pool") and its dropout mask as they are drawn."""
    if schedule not in SCHEDULES:
        raise ValueError(f"unknown schedule {schedule!r} ({' or '.join(SCHEDULES)})")
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)  # sampled actions
    # Streams of their own for the source's dropout masks (a fixed draw per batch, unlike the
    # sampling's, which follows the trajectories) and for the pool: the pool's draws leave the
    # source's batches and masks as S's.
    mask_gen = torch.Generator().manual_seed(seed + 104_729)
    pool_rng = np.random.default_rng([seed, 1])
    pool_gen = torch.Generator().manual_seed(seed + 7_919)
    torch.manual_seed(seed)
    opt = optimizer(policy, cfg.optimizer, cfg.lr)
    src = Batches(source, batch_size, rng)
    chunks = [Batches(c, batch_size, pool_rng) for c, _ in pool.chunks] if pool is not None and len(pool) else []
    dim = env.data.features.shape[-1]
    curves = Curves()
    policy.train()

    def step() -> None:
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 40.0)
        opt.step()
        opt.zero_grad(set_to_none=True)

    def draw(kind: str) -> tuple[list[NavEpisode], torch.Tensor | None, torch.Generator]:
        mask, g, mg = None, gen, mask_gen
        if kind == "pool":
            k = int(pool_rng.integers(len(chunks)))
            batch, mask, g, mg = chunks[k].next(), pool.chunks[k][1], pool_gen, pool_gen
        else:
            batch = src.next()
        if mask is None:
            mask = feature_mask(cfg.envdrop, cfg.feature_dropout, len(batch), dim, mg)
        if on_batch is not None:
            on_batch(kind, batch, mask)
        return batch, mask, g

    def batch_loss(batch, mask, g, u: int, il_scale: float):
        """(loss, the IL rollout, reward) of one batch under the recipe."""
        reward = float("nan")
        if cfg.recipe == "il+a2c":
            il = rollout(policy, env, batch, "teacher", mask)
            loss = il.il_loss + il.aux_loss
            if rl:
                # The instructions encoded once for both rollouts (one encoder pass and one
                # backward through it; EnvDrop encodes per rollout): docs/validation.md 3.7.
                sampled = rollout(policy, env, batch, "sample", mask, generator=g, start=il.start)
                loss = il_scale * cfg.il_weight * loss + sampled.rl_loss
                reward = sampled.reward
        elif cfg.recipe == "scheduled":
            p = 1.0 - (1.0 - cfg.final_teacher_prob) * u / max(1, updates - 1)
            il = rollout(policy, env, batch, "scheduled", mask, generator=g, teacher_prob=p)
            loss = il.il_loss + il.aux_loss
        elif cfg.recipe == "student":
            il = rollout(policy, env, batch, "student", mask, generator=g)
            loss = il.il_loss + il.aux_loss
        elif cfg.recipe == "a2c":
            il = rollout(policy, env, batch, "sample", mask, generator=g, gamma=cfg.gamma,
                         entropy_weight=cfg.entropy_weight, reward=cfg.reward)
            loss = il.rl_loss + il.aux_loss
            reward = il.reward
        else:
            raise ValueError(f"unknown training recipe {cfg.recipe!r} (il+a2c, scheduled, student or a2c)")
        return loss, il, reward

    # bf16 matrix products where the device multiplies them natively (stages.lib.precision); the
    # recurrent layers, losses and weights stay fp32.
    device = next(policy.parameters()).device
    opt.zero_grad(set_to_none=True)
    for u in range(getattr(cfg, "pretrain_updates", 0)):  # KIM-Net and SSR pre-train
        batch, mask, _ = draw("pretrain")
        matching = cfg.pretrain == "matching"
        with autocast(device):
            out = rollout(policy, env, batch, "student" if matching and u % 2 else "teacher", mask, generator=gen)
        loss = out.aux_loss if matching else out.il_loss
        loss.backward()
        step()
        curves.pretrain_loss.append(float(loss.detach()))

    best_state, best, since_best = None, -math.inf, 0
    for u in range(updates):
        if chunks and schedule == "alternate" and u % 2 == 1:
            kinds = ["pool"]
        elif chunks and schedule == "accumulate":
            kinds = ["source", "pool"]
        else:
            kinds = ["source"]
        for i, kind in enumerate(kinds):
            batch, mask, g = draw(kind)
            with autocast(device):
                loss, il, reward = batch_loss(batch, mask, g, u, pool_il_scale if kind == "pool" else 1.0)
            loss.backward()  # summed with the batch before it: EnvDrop's accumulated self.loss
            if i == 0:  # the curve follows the update's first batch (accumulate: the source batch)
                decisions = max(1, il.decisions)  # IL per decision: comparable across path lengths
                curves.update.append(u + 1)
                curves.il_loss.append(float(il.il_loss.detach()) * len(batch) / decisions)
                curves.aux_loss.append(float(il.aux_loss.detach()))
                curves.reward.append(reward)
        step()
        curves.updates_run = u + 1
        if progress is not None:
            progress(u + 1)
        if select is not None and select.every and ((u + 1) % select.every == 0 or u + 1 == updates):
            seen = select.seen(policy)
            value = float(seen[select.metric])
            value = -math.inf if math.isnan(value) else value
            if best_state is None or value > best:
                best_state, best, since_best = copy.deepcopy(policy.state_dict()), value, 0
                curves.updates_to_best, curves.best = u + 1, float(seen[select.metric])
            else:
                since_best += 1
            # Recorded after the decision, and never read: val_unseen cannot steer selection.
            watched = select.watch(policy) if select.watch is not None else {}
            curves.evals.append({"update": u + 1, "val_seen": dict(seen), **watched})
            if select.patience and since_best >= select.patience:
                curves.stopped = "patience"
                break
    if best_state is not None:
        policy.load_state_dict(best_state)
    return curves


def seconds_per_update(policy_factory: Callable[[], Policy], cfg, env, source, batch_size: int,
                       n: int = 20, seed: int = 0) -> float:
    """Wall seconds of one update of the agent's recipe (the first ``n`` timed): docs/validation.md 3.7's
    calibration, used by ``bench_validate`` to choose each agent's update count."""
    policy = policy_factory()
    t = time.perf_counter()
    train(policy, cfg, env, source, None, n, batch_size, seed)
    return (time.perf_counter() - t) / n
