"""Training the speaker with teacher forcing on the seed pairs (stage ``train-speaker``, ``stage.py``).

Reads top to bottom: the seed episodes of the train and held-out houses, their view features
from the frozen CLIP-like encoder, the vocabulary of the train instructions, the training
loop (resuming from the last saved step after a kill), caption metrics (BLEU, ROUGE-L, CIDEr,
METEOR where Java is) and diversity on the held-out houses against always writing the most
common training instruction, then the checkpoint, its loss curve and its metrics.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pydantic import Field

from schemas.errors import DataError
from schemas.layout import Dataset
from stages.lib import textmetrics
from stages.speaker.data import TrajectoryFeatures, house_trajectory_features
from stages.speaker.decoding import Decoding
from stages.speaker.model import Speaker, SpeakerModelConfig
from stages.lib.precision import autocast
from stages.lib.text import Tokenizer, pad_batch
from stages.lib.training import TrainerConfig, fit


class SpeakerConfig(TrainerConfig):
    steps: int = Field(4000, ge=0, description="Training steps (batches of instructions).")
    batch_size: int = Field(64, ge=1, description="Instructions per batch.")
    grad_clip: float = Field(5.0, gt=0, description="Largest gradient norm (clipped above it).")
    word_dim: int = Field(128, description="Word embedding size.")
    hidden: int = Field(256, description="LSTM hidden size of encoder and decoder.")
    dropout: float = Field(0.2, description="Dropout on features, embeddings and decoder outputs.")
    max_len: int = Field(60, description="Longest instruction, in tokens with bos and eos (longer ones are cut).")
    min_word_count: int = Field(1, description="Words seen fewer times in training become <unk>.")
    eval_decoding: Decoding = Field(default_factory=Decoding, description="Decoding of the held-out instructions the metrics score.")
    java_metrics: bool = Field(True, description="Also METEOR (and SPICE where CoreNLP is) when a java is on the PATH (20-90 s to start).")
    eval_r2r: str = Field("", description="An R2R file whose episodes in the dataset's eval_splits houses are the held-out set, "
                                          "instead of those houses' seed episodes (the twin profile: R2R_val_seen.json, whose "
                                          "paths lie in the train houses, with people's references); '' for the seed episodes.")


@dataclass
class EpisodeSet:
    """Speaker inputs of a set of seed episodes: one row per path, instructions per path."""

    trajectories: TrajectoryFeatures
    instructions: list[list[str]]


def load_episodes(root: Path, scans: list[str], clip, device="cpu", episodes=None) -> EpisodeSet:
    """Every seed episode of ``scans`` (or every one of ``episodes`` there) with its trajectory features."""
    by_scan: dict[str, list] = {}
    for ep in Dataset(root).episodes("source") if episodes is None else episodes:
        by_scan.setdefault(ep.scan, []).append(ep)
    parts, texts = [], []
    for scan in scans:
        eps = by_scan.get(scan, [])
        if not eps:
            continue
        parts.append(house_trajectory_features(clip, root, scan, [(e.path, e.heading) for e in eps], device))
        texts += [list(e.instructions) for e in eps]
    if not texts:
        raise DataError(Dataset(root).r2r_path("source"), "-", "scan", f"no seed episode in houses {scans}")
    return EpisodeSet(TrajectoryFeatures.concat(parts), texts)


def most_common_instruction(texts: list[list[str]]) -> str:
    counts = Counter(t for ts in texts for t in ts)
    return min(counts, key=lambda t: (-counts[t], t))


def train_speaker(p: SpeakerConfig, data: EpisodeSet, tok: Tokenizer, seed: int, device="cpu",
                  resume_path: Path | None = None, stop_after: int | None = None, log=None):
    """Teacher-forced training on ``data``; returns (model in eval mode, per-step losses)."""
    torch.manual_seed(seed)
    traj = data.trajectories.to(device)
    cfg = SpeakerModelConfig(feat_dim=traj.views.shape[-1], vocab_size=len(tok), word_dim=p.word_dim,
                             hidden=p.hidden, dropout=p.dropout, max_len=p.max_len)
    model = Speaker(cfg, tok).to(device)
    pairs = [(i, tok.encode(t, p.max_len)) for i, ts in enumerate(data.instructions) for t in ts]
    batch = min(p.batch_size, len(pairs))

    def step_loss(step: int, rng: np.random.Generator) -> torch.Tensor:
        pick = np.sort(rng.choice(len(pairs), batch, replace=False))
        rows = torch.tensor([pairs[k][0] for k in pick], device=device)
        ids, lengths = pad_batch([pairs[k][1] for k in pick])
        pano, view_ix, angles, steps = traj.batch(rows)
        # Mixed precision for training only: decoding (evaluation, captions) stays fp32, since a
        # bf16 LSTM state would drift over an 80-word instruction.
        with autocast(device):
            return model.nll(pano, view_ix, angles, torch.tensor(ids, device=device), lengths, steps).mean()

    losses = fit(model, p, step_loss, seed, "train-speaker", resume_path, stop_after, log)
    return model, losses


@torch.inference_mode()
def describe(model: Speaker, traj: TrajectoryFeatures, decoding: Decoding, seed: int = 0, batch: int = 512) -> list[str]:
    """One instruction per trajectory of ``traj``."""
    gen = torch.Generator(device=model.device).manual_seed(seed)
    out: list[str] = []
    for i in range(0, len(traj), batch):
        pano, view_ix, angles, steps = traj.batch(slice(i, i + batch), model.device)
        out += model.decode_texts(model.generate(pano, view_ix, angles, steps, generator=gen, **decoding.kwargs()))
    return out


def evaluate(model: Speaker, held: EpisodeSet, train_texts: list[list[str]], decoding: Decoding, seed: int,
             java: bool = True) -> dict:
    """Caption metrics on the held-out paths, against always writing the commonest training instruction."""
    hyps = describe(model, held.trajectories, decoding, seed)
    baseline = most_common_instruction(train_texts)
    scores = textmetrics.score_systems({"speaker": hyps, "most_common_instruction": [baseline] * len(hyps)},
                                       held.instructions, java=None if java else False)
    return {
        **scores,
        "baseline_instruction": baseline,
        "diversity": textmetrics.diversity(hyps),
        "eval_paths": len(hyps),
        "decoding": decoding.model_dump(),
        "examples": [{"generated": h, "reference": r[0]} for h, r in zip(hyps[:12], held.instructions[:12])],
    }

