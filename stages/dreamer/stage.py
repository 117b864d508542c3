"""Stage ``train-dreamer``: the full model (eq. 8), then, when ``ablation_steps`` > 0, the same model
without L_reg for the ablation of the QA report. One task, "dreamer"."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError
from schemas.layout import Dataset
from stages.dreamer.config import (ABLATION_CHECKPOINT, CHECKPOINT, FIGURES, FULL_AT_ABLATION, SCHEDULE_ONLY,
                                   SOURCE_EPISODES, DreamerConfig)
from stages.dreamer.losses import Frozen
from stages.dreamer.sampler import PanoSampler
from stages.dreamer.train import Run, fit
from stages.training import save_checkpoint


def load_frozen(root: Path, params: DreamerConfig, device) -> Frozen:
    """The frozen CLIP-like encoder and speaker, for the regularisers that are switched on."""
    frozen = Frozen()
    for needed, rel, what in ((params.use_sec or params.use_ins, params.clip_checkpoint, "CLIP-like encoder"),
                              (params.use_ins, params.speaker_checkpoint, "speaker")):
        if needed and not (root / rel).is_file():
            raise DataError(root / rel, "-", None, f"the {what} checkpoint is missing (train it first, "
                            "or switch the regularisers that need it off)")
    if params.use_sec or params.use_ins:
        from stages.clip.model import load_clip

        frozen.clip = load_clip(root / params.clip_checkpoint, device)
    if params.use_ins:
        from stages.speaker.model import load_speaker

        frozen.speaker = load_speaker(root / params.speaker_checkpoint, device)
    return frozen


class TrainDreamerStage(Stage):
    name = "train-dreamer"
    needs = ("world", "partition", "train-clip", "train-speaker")
    config_key = "dreamer"
    reads = "houses, connectivity and panoramas of train houses, seed episodes, clip.pt, speaker.pt"
    writes = "checkpoints/dreamer.pt, checkpoints/dreamer_noreg.pt, checkpoints/dreamer/*.png"
    parallel = False
    resume_across = SCHEDULE_ONLY
    params: DreamerConfig

    def tasks(self, root: Path) -> list[str]:
        return ["dreamer"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        files = []
        ds = Dataset(root)
        # Train houses only: generated houses written later must not make this task stale.
        for scan in ds.houses(["train"]):
            files += [ds.house_path(scan), ds.connectivity_path(scan)]
            kinds = ("rgb", "sem") if self.params.class_stats else ("rgb",)
            files += [ds.pano_path(scan, vp, kind) for vp in ds.included_viewpoints(scan) for kind in kinds]
        p = self.params
        if p.use_sec or p.use_ins:
            files.append(root / p.clip_checkpoint)
        if p.use_ins:
            files += [root / p.speaker_checkpoint, root / SOURCE_EPISODES]
        return files

    def runs(self) -> list[Run]:
        p = self.params
        runs = [Run("dreamer", p.steps, p.settings(), CHECKPOINT, "full",
                    snapshot_at=p.ablation_steps if 0 < p.ablation_steps <= p.steps else 0)]
        if p.ablation_steps:
            runs.append(Run("noreg", p.ablation_steps, p.settings(regularise=False), ABLATION_CHECKPOINT, "noreg"))
        return runs

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p = self.params
        frozen = load_frozen(ctx.root, p, ctx.device)
        speaker = frozen.speaker
        sampler = PanoSampler(ctx.root, p.resolution, episodes=p.use_ins,
                              tokenizer=speaker.tokenizer if speaker is not None else None,
                              max_tokens=speaker.cfg.max_len if speaker is not None else None,
                              classes=p.class_stats)
        scratch = ctx.scratch
        stats: dict[str, float] = {}
        for run in self.runs():
            final, figures = fit(p, run, sampler, frozen, ctx.seed, ctx.device, scratch, ctx.log)
            snapshot = final.pop("snapshot")
            save_checkpoint(final, ctx.output(run.checkpoint))
            if snapshot is not None:
                save_checkpoint({**checkpoint_dict_from(final, snapshot), "step": run.snapshot_at}, ctx.output(FULL_AT_ABLATION))
            for rel, data in figures.items():
                ctx.write_bytes(rel, data)
            hist = final["history"]
            stats[f"{run.tag}_steps"] = run.steps
            for k in ("rec", "total", "alpha"):
                tail = hist[k][-max(1, run.steps // 10):]
                stats[f"{run.tag}_{k}_last"] = round(float(np.mean(tail)), 4)
            for k in ("rec", "alpha"):
                stats[f"{run.tag}_{k}_first"] = round(float(np.mean(hist[k][: max(1, run.steps // 10)])), 4)
        ctx.write_json(f"{FIGURES}/history.json", {"note": "per-step losses are inside the checkpoints"} | stats)
        return stats


def checkpoint_dict_from(final: dict, weights: dict) -> dict:
    """A weights-only checkpoint sharing ``final``'s config, for a snapshot of the same model."""
    keep = ("kind", "net", "tag", "config", "settings", "resolution")
    return {**{k: final[k] for k in keep}, "model": weights}
