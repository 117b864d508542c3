"""What the two trainers (CLIP-like encoder, speaker) share: atomic checkpoints, resuming, curves.

A trainer saves its resume state every few steps in its task's scratch folder (``ctx.scratch``,
not a task output: it must outlive a killed task; the runner empties it when the task's inputs
or config change and deletes it when the task succeeds). Batches and dropout are drawn from generators seeded
with (seed, step), so a resumed run draws exactly what the uninterrupted run would have, and
ends with the same weights.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
import torch

from pipeline.files import TMP_SUFFIX


def atomic_save(obj, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}{TMP_SUFFIX}")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def fingerprint(*parts) -> str:
    """Hash of what decides a training run (config, seed, data); a resume state must match it."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def load_resume(path: Path, key: str) -> dict | None:
    """The resume state at ``path`` if it belongs to the run ``key``, else None."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # a torn or foreign file: start over rather than fail
        return None
    return state if state.get("run") == key else None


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


def plot_curve(losses: list[float], path: Path, title: str) -> None:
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
    # savefig picks the format from the suffix; keep ".png" last for a staged temp name.
    fig.savefig(path, format="png", metadata={"Software": None})
    plt.close(fig)
