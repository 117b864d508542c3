"""What the trainers share: their common config fields, the training loop, checkpoints, curves.

One resume scheme for every trainer: the runner gives each task a scratch folder keyed by the
task's config and inputs (``TaskContext.scratch``; it is emptied when either changes, kept
across a kill, deleted on success), and a trainer saves its state there every few steps. A
state found there belongs to this run by construction, so the trainers keep no fingerprint of
their own. Batches and dropout are drawn from generators seeded with (seed, step), so a resumed
run draws exactly what the uninterrupted run would have, and ends with the same weights.
"""
from __future__ import annotations

import io
import math
import sys
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pipeline.files import atomic_write_bytes
from pipeline.progress import step_range


class TrainerConfig(BaseModel):
    """Fields every AdamW trainer of the pipeline has (CLIP-like encoder, speaker)."""

    model_config = ConfigDict(extra="forbid")

    steps: int = Field(1000, ge=0, description="Training steps (batches).")
    batch_size: int = Field(64, ge=1, description="Examples per batch.")
    lr: float = Field(2e-3, gt=0, description="Peak AdamW learning rate (warm-up, then cosine decay).")
    weight_decay: float = Field(0.0, ge=0, description="AdamW weight decay.")
    warmup: int = Field(100, ge=0, description="Warm-up steps.")
    grad_clip: float = Field(1.0, gt=0, description="Largest gradient norm (clipped above it).")
    save_every: int = Field(200, ge=1, description="Steps between resume checkpoints.")
    train_splits: list[str] = Field(["train"], description="House splits trained on.")
    eval_splits: list[str] = Field(["heldout"], description="House splits the model is measured on.")


def save_checkpoint(obj, path: Path) -> None:
    """``torch.save`` through memory, then an atomic write: the archive torch writes records the
    file name it is given, so saving under a temporary name would make the bytes depend on it.
    The tree is saved in ``canonical`` form, so that the same state gives the same bytes."""
    buf = io.BytesIO()
    torch.save(canonical(obj), buf)
    atomic_write_bytes(Path(path), buf.getvalue())


def canonical(obj):
    """The same tree with fresh containers and interned strings. A pickle refers back to an
    object it has written already, so its bytes depend on which objects are shared, not only on
    the values: a resumed optimiser's state keys are strings read from a file, where an
    uninterrupted one's are the interned literals that other keys share (the dreamer's checkpoint
    differed so after a kill and resume). Tensors are left as they are (torch stores each
    storage once, by identity, either way)."""
    if isinstance(obj, str):
        return sys.intern(obj)
    if isinstance(obj, OrderedDict):  # a module's state_dict, with the version table it carries
        out = OrderedDict((canonical(k), canonical(v)) for k, v in obj.items())
        if hasattr(obj, "_metadata"):
            out._metadata = canonical(obj._metadata)
        return out
    if isinstance(obj, dict):
        return {canonical(k): canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(canonical(v) for v in obj)
    return obj


def step_rng(seed: int, step: int) -> np.random.Generator:
    return np.random.default_rng([seed, step])


def seed_torch(seed: int, step: int) -> None:
    """Seed torch's global generator (dropout) from (seed, step)."""
    torch.manual_seed((seed * 1_000_003 + step) % (2**63))


def lr_at(step: int, total: int, base: float, warmup: int) -> float:
    """Linear warm-up, then cosine decay to a tenth of ``base``."""
    if step < warmup:
        return base * (step + 1) / warmup
    t = (step - warmup) / max(1, total - warmup)
    return base * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, t))))


def fit(model: torch.nn.Module, p: TrainerConfig, step_loss: Callable[[int, np.random.Generator], torch.Tensor],
        seed: int, name: str, resume_path: Path | None = None, stop_after: int | None = None,
        log=None) -> list[float]:
    """Train ``model`` for ``p.steps`` with AdamW; ``step_loss(step, rng)`` draws a batch from
    ``rng`` and returns its loss. Resumes from ``resume_path`` when a state is there; returns
    the per-step losses. ``stop_after`` ends the run early, as a kill would (for tests)."""
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    losses: list[float] = []
    start = 0
    if resume_path is not None and Path(resume_path).is_file():
        state = torch.load(resume_path, map_location="cpu", weights_only=True)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optim"])
        start, losses = state["step"], list(state["losses"])
        if log:
            log.info("%s: resuming at step %d", name, start)
    model.train()
    for step in step_range(start, p.steps, name):
        if stop_after is not None and step >= stop_after:
            break
        seed_torch(seed, step)
        for g in opt.param_groups:
            g["lr"] = lr_at(step, p.steps, p.lr, p.warmup)
        loss = step_loss(step, step_rng(seed, step))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), p.grad_clip)
        opt.step()
        losses.append(loss.item())
        done = step + 1
        if resume_path is not None and (done % p.save_every == 0 or done == p.steps):
            save_checkpoint({"step": done, "model": model.state_dict(), "optim": opt.state_dict(),
                             "losses": losses}, resume_path)
        if log and done % 100 == 0:
            log.info("%s: step %d/%d loss %.3f", name, done, p.steps, losses[-1])
    model.eval()
    return losses


def loss_curve_png(losses: list[float], title: str) -> bytes:
    """A PNG of per-step losses with their running mean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3), dpi=100)
    ax.plot(np.arange(1, len(losses) + 1), losses, lw=0.8, label="batch")
    if len(losses) >= 10:
        k = max(5, len(losses) // 50)
        smooth = np.convolve(losses, np.ones(k) / k, mode="valid")
        ax.plot(np.arange(k, len(losses) + 1), smooth, lw=1.5, label=f"mean of {k}")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
