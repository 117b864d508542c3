"""Stage ``train-speaker``: the speaker, trained with teacher forcing on the seed pairs
(``train.py``), then measured on the held-out houses; writes the checkpoint, its loss curve and
its metrics.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.stage import Stage, TaskContext
from schemas.layout import LAYOUT, Dataset
from schemas.r2r import load_r2r
from stages.clip.model import load_clip
from stages.speaker.model import checkpoint_dict
from stages.lib.text import Tokenizer
from stages.lib.training import loss_curve_png, save_checkpoint
from stages.speaker.train import SpeakerConfig, evaluate, load_episodes, train_speaker


class TrainSpeakerStage(Stage):
    name = "train-speaker"
    needs = ("world", "train-clip")
    config_key = "speaker"
    reads = (f"{LAYOUT.source_r2r_path}, {LAYOUT.checkpoint_path('clip')}, panos/, connectivity/ "
             "(train and held-out houses)")
    writes = f"{LAYOUT.checkpoint_path('speaker')}, {LAYOUT.curve_path('speaker')}, {LAYOUT.train_metrics_path('speaker')}"
    parallel = False

    def tasks(self, root: Path) -> list[str]:
        return ["speaker"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        scans = ds.houses(self.params.train_splits + self.params.eval_splits)
        # The seed paths' views come from the panoramas, their view indices from connectivity.
        files = [ds.source_r2r_path, ds.checkpoint_path("clip")] + ([Path(self.params.eval_r2r)] if self.params.eval_r2r else [])
        for s in scans:
            files += [ds.house_path(s), ds.connectivity_path(s)]
            files += [ds.pano_path(s, vp) for vp in ds.included_viewpoints(s)]
        return files

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p: SpeakerConfig = self.params
        root, ds = Path(ctx.root), Dataset(ctx.root)
        clip = load_clip(ds.checkpoint_path("clip"), ctx.device)
        train = load_episodes(root, ds.houses(p.train_splits), clip, ctx.device)
        held = load_episodes(root, ds.houses(p.eval_splits), clip, ctx.device,
                             episodes=load_r2r(p.eval_r2r) if p.eval_r2r else None)
        tok = Tokenizer.build([t for ts in train.instructions for t in ts], min_count=p.min_word_count)
        resume = ctx.scratch / "resume.pt"
        model, losses = train_speaker(p, train, tok, ctx.seed, ctx.device, resume, log=ctx.log)
        metrics = evaluate(model, held, train.instructions, p.eval_decoding, ctx.seed, p.java_metrics)
        metrics.update(train_paths=len(train.trajectories), steps=len(losses), first_loss=float(np.mean(losses[:20])) if losses else None,
                       last_loss=float(np.mean(losses[-20:])) if losses else None, vocab=len(tok))
        save_checkpoint(checkpoint_dict(model, len(losses)), ctx.output(ctx.out.checkpoint_path("speaker")))
        ctx.write_bytes(ctx.out.curve_path("speaker"), loss_curve_png(losses, "speaker: teacher-forced cross-entropy"))
        ctx.write_text(ctx.out.train_metrics_path("speaker"), json.dumps(metrics, indent=2, sort_keys=True))
        stats = {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
        for who in ("speaker", "most_common_instruction"):
            stats.update({f"{who}_{m}": float(metrics[who][m]) for m in ("bleu4", "cider")})
        return stats
