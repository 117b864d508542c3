"""Stage ``train-speaker``: the speaker, trained with teacher forcing on the seed pairs.

Reads top to bottom: the seed episodes of the train and held-out houses, their view features
from the frozen CLIP-like encoder, the vocabulary of the train instructions, the training
loop (resuming from the last saved step after a kill), BLEU-4 on the held-out houses against
the most common training instruction, then the checkpoint, its loss curve and its metrics.
"""
from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pipeline.progress import step_range
from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError
from schemas.house import houses_in_splits
from schemas.r2r import load_r2r
from stages.clip import checkpoint as ck
from stages.clip.model import load_clip
from stages.clip.train import CHECKPOINT as CLIP_CHECKPOINT
from stages.speaker.data import house_trajectory_features
from stages.speaker.model import Speaker, SpeakerModelConfig, checkpoint_dict
from stages.text import Tokenizer, corpus_bleu, pad_batch

CHECKPOINT = "checkpoints/speaker.pt"
CURVE = "checkpoints/speaker_loss.png"
METRICS = "checkpoints/speaker_metrics.json"
SOURCE = "annotations/R2R_source.json"
"""Seed episodes of every source house (the world stage's file); house splits pick train and eval."""


class SpeakerConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    steps: int = Field(4000, description="Training steps (batches of instructions).")
    batch_size: int = Field(64, description="Instructions per batch.")
    lr: float = Field(2e-3, description="Peak AdamW learning rate (warm-up, then cosine decay).")
    weight_decay: float = Field(0.0, description="AdamW weight decay.")
    warmup: int = Field(100, description="Warm-up steps.")
    word_dim: int = Field(128, description="Word embedding size.")
    hidden: int = Field(256, description="LSTM hidden size of encoder and decoder.")
    dropout: float = Field(0.2, description="Dropout on features, embeddings and decoder outputs.")
    max_len: int = Field(60, description="Longest instruction, in tokens with bos and eos (longer ones are cut).")
    min_word_count: int = Field(1, description="Words seen fewer times in training become <unk>.")
    save_every: int = Field(200, description="Steps between resume checkpoints.")
    eval_method: Literal["greedy", "sample", "beam"] = Field("greedy", description="Decoding for the held-out BLEU: greedy, sample or beam.")
    beam: int = Field(4, description="Beam width when eval_method is beam.")
    train_splits: list[str] = Field(["train"], description="House splits trained on.")
    eval_splits: list[str] = Field(["heldout"], description="House splits BLEU is measured on.")


@dataclass
class EpisodeSet:
    """Speaker inputs of a set of seed episodes: one row per path, instructions per path."""

    feats: torch.Tensor  # [N,T,D]
    angles: torch.Tensor  # [N,T,4]
    steps: torch.Tensor  # [N]
    instructions: list[list[str]]


def load_episodes(root: Path, scans: list[str], clip, device="cpu") -> EpisodeSet:
    """Every seed episode of ``scans`` with its trajectory features."""
    by_scan: dict[str, list] = {}
    for ep in load_r2r(Path(root) / SOURCE):
        by_scan.setdefault(ep.scan, []).append(ep)
    feats, angles, steps, texts = [], [], [], []
    width = 0
    for scan in scans:
        eps = by_scan.get(scan, [])
        if not eps:
            continue
        f, a, n = house_trajectory_features(clip, root, scan, [(e.path, e.heading) for e in eps], device)
        feats.append(f), angles.append(a), steps.append(n)
        texts += [list(e.instructions) for e in eps]
        width = max(width, f.shape[1])
    if not texts:
        raise DataError(Path(root) / SOURCE, "-", "scan", f"no seed episode in houses {scans}")

    def pad(xs):
        return torch.from_numpy(np.concatenate([np.pad(x, ((0, 0), (0, width - x.shape[1]), (0, 0))) for x in xs]))

    return EpisodeSet(pad(feats), pad(angles), torch.from_numpy(np.concatenate(steps)), texts)


def most_common_instruction(texts: list[list[str]]) -> str:
    counts = Counter(t for ts in texts for t in ts)
    return min(counts, key=lambda t: (-counts[t], t))


def train_speaker(p: SpeakerConfig, data: EpisodeSet, tok: Tokenizer, seed: int, device="cpu",
                  resume_path: Path | None = None, stop_after: int | None = None, log=None):
    """Teacher-forced training on ``data``; returns (model in eval mode, per-step losses)."""
    torch.manual_seed(seed)
    cfg = SpeakerModelConfig(feat_dim=data.feats.shape[-1], vocab_size=len(tok), word_dim=p.word_dim,
                             hidden=p.hidden, dropout=p.dropout, max_len=p.max_len)
    model = Speaker(cfg, tok).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    pairs = [(i, tok.encode(t, p.max_len)) for i, ts in enumerate(data.instructions) for t in ts]
    run = ck.fingerprint(p.model_dump(mode="json"), seed, len(pairs), tok.words[:50], len(tok))
    start, losses = 0, []
    state = ck.load_resume(resume_path, run) if resume_path else None
    if state is not None:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optim"])
        start, losses = state["step"], list(state["losses"])
        if log:
            log.info("train-speaker: resuming at step %d", start)
    feats, angles, steps = data.feats.to(device), data.angles.to(device), data.steps.to(device)
    batch = min(p.batch_size, len(pairs))
    model.train()
    for step in step_range(start, p.steps, "train-speaker"):
        if stop_after is not None and step >= stop_after:
            break
        pick = np.sort(ck.step_rng(seed, step).choice(len(pairs), batch, replace=False))
        rows = torch.tensor([pairs[k][0] for k in pick], device=device)
        ids, lengths = pad_batch([pairs[k][1] for k in pick])
        ck.seed_torch(seed, step)
        for g in opt.param_groups:
            g["lr"] = ck.lr_at(step, p.steps, p.lr, p.warmup)
        nll = model.nll(feats[rows], angles[rows], torch.tensor(ids, device=device), lengths, steps[rows])
        loss = nll.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
        losses.append(loss.item())
        done = step + 1
        if resume_path and (done % p.save_every == 0 or done == p.steps):
            ck.atomic_save({"run": run, "step": done, "model": model.state_dict(),
                            "optim": opt.state_dict(), "losses": losses}, resume_path)
        if log and done % 100 == 0:
            log.info("train-speaker: step %d/%d loss %.3f", done, p.steps, losses[-1])
    model.eval()
    return model, losses


@torch.inference_mode()
def describe(model: Speaker, data: EpisodeSet, method: str = "greedy", beam: int = 4, seed: int = 0,
             batch: int = 512, temperature: float = 1.0) -> list[str]:
    """One instruction per path of ``data``."""
    gen = torch.Generator(device=model.device).manual_seed(seed)
    out: list[str] = []
    for i in range(0, len(data.steps), batch):
        sl = slice(i, i + batch)
        ids = model.generate(data.feats[sl].to(model.device), data.angles[sl].to(model.device),
                             data.steps[sl].to(model.device), method=method, beam=beam,
                             generator=gen, temperature=temperature)
        out += model.decode_texts(ids)
    return out


def evaluate(model: Speaker, held: EpisodeSet, train_texts: list[list[str]], method: str, beam: int, seed: int) -> dict:
    hyps = describe(model, held, method, beam, seed)
    baseline = most_common_instruction(train_texts)
    return {
        "bleu4": corpus_bleu(hyps, held.instructions),
        "bleu4_most_common_instruction": corpus_bleu([baseline] * len(hyps), held.instructions),
        "most_common_instruction": baseline,
        "eval_paths": len(hyps),
        "method": method,
        "examples": [{"generated": h, "reference": r[0]} for h, r in zip(hyps[:12], held.instructions[:12])],
    }


class TrainSpeakerStage(Stage):
    name = "train-speaker"
    config_key = "speaker"
    reads = f"{SOURCE}, {CLIP_CHECKPOINT}, panos/, connectivity/ (train and held-out houses)"
    writes = f"{CHECKPOINT}, {CURVE}, {METRICS}"
    parallel = False

    def tasks(self, root: Path) -> list[str]:
        return ["speaker"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        root = Path(root)
        scans = houses_in_splits(root, self.params.train_splits + self.params.eval_splits)
        # The seed paths' views come from the panoramas, their view indices from connectivity.
        files = [root / SOURCE, root / CLIP_CHECKPOINT]
        for s in scans:
            files += [root / "houses" / f"{s}.json", root / "connectivity" / f"{s}_connectivity.json"]
            files += sorted((root / "panos" / s).glob("*.rgb.jpg"))
        return files

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p: SpeakerConfig = self.params
        root = Path(ctx.root)
        clip = load_clip(root / CLIP_CHECKPOINT, ctx.device)
        train = load_episodes(root, houses_in_splits(root, p.train_splits), clip, ctx.device)
        held = load_episodes(root, houses_in_splits(root, p.eval_splits), clip, ctx.device)
        tok = Tokenizer.build([t for ts in train.instructions for t in ts], min_count=p.min_word_count)
        resume = ctx.scratch / "resume.pt"
        model, losses = train_speaker(p, train, tok, ctx.seed, ctx.device, resume, log=ctx.log)
        metrics = evaluate(model, held, train.instructions, p.eval_method, p.beam, ctx.seed)
        metrics.update(train_paths=len(train.steps), steps=len(losses), first_loss=losses[0] if losses else None,
                       last_loss=float(np.mean(losses[-20:])) if losses else None, vocab=len(tok))
        ck.atomic_save(checkpoint_dict(model, len(losses)), ctx.output(CHECKPOINT))
        ck.plot_curve(losses, ctx.output(CURVE), "speaker: teacher-forced cross-entropy")
        ctx.write_text(METRICS, json.dumps(metrics, indent=2, sort_keys=True))
        return {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
