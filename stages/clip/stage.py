"""Stage ``train-clip``: the CLIP-like encoder, trained contrastively on views of the source houses
(``train.py``), or, with ``external_path``, a checkpoint that points at real CLIP weights; writes
the checkpoint, its loss curve and its retrieval metrics on the held-out houses.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError
from schemas.layout import LAYOUT, Dataset
from stages.clip.model import checkpoint_dict, load_clip
from stages.lib.text import Tokenizer
from stages.lib.training import loss_curve_png, save_checkpoint
from stages.clip.train import ClipConfig, gather_pairs, retrieval_metrics, source_instructions, train_clip


class TrainClipStage(Stage):
    name = "train-clip"
    needs = ("world",)
    config_key = "clip"
    reads = f"{LAYOUT.houses_dir}/*.json, panos/, {LAYOUT.source_r2r_path} (train and held-out houses)"
    writes = f"{LAYOUT.checkpoint_path('clip')}, {LAYOUT.curve_path('clip')}, {LAYOUT.train_metrics_path('clip')}"
    parallel = False

    def tasks(self, root: Path) -> list[str]:
        return ["clip"]

    def _scans(self, root: Path) -> tuple[list[str], list[str]]:
        ds = Dataset(root)
        return ds.houses(self.params.train_splits), ds.houses(self.params.eval_splits)

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        train, held = self._scans(root)
        out = [ds.house_path(s) for s in train + held]
        for scan in train + held:
            out += [ds.pano_path(scan, vp.id) for vp in ds.house(scan).viewpoints]
        src = ds.source_r2r_path
        return out + ([src] if src.exists() else [])

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p: ClipConfig = self.params
        train, held = self._scans(ctx.root)
        if not held:
            raise DataError(Dataset(ctx.root).houses_dir, "-", "split", f"no house in splits {p.eval_splits}")
        size = (p.image_h, p.image_w)
        if p.external_path:
            if not (Path(p.external_path) / "config.json").is_file():
                raise DataError(p.external_path, "-", "clip.external_path",
                                "not a directory of CLIP weights (no config.json; see CLIPModel.save_pretrained)")
            clip_ckpt = {"kind": "external", "external_path": str(Path(p.external_path).resolve()),
                         "config": p.model_dump(mode="json"), "step": 0}
            save_checkpoint(clip_ckpt, ctx.output(ctx.out.checkpoint_path("clip")))
            model, losses = load_clip(ctx.output(ctx.out.checkpoint_path("clip")), ctx.device), []
            size = model.image_size
        else:
            if not train:
                raise DataError(Dataset(ctx.root).houses_dir, "-", "split", f"no house in splits {p.train_splits}")
            images, variants, _ = gather_pairs(ctx.root, train, p.views_per_house, size, ctx.seed)
            texts = [v for vs in variants for v in vs] + source_instructions(ctx.root, train)
            tok = Tokenizer.build(texts)
            resume = ctx.scratch / "resume.pt"
            model, losses = train_clip(p, images, variants, tok, ctx.seed, ctx.device, resume, log=ctx.log)
            save_checkpoint(checkpoint_dict(model, p.steps), ctx.output(ctx.out.checkpoint_path("clip")))
            ctx.write_bytes(ctx.out.curve_path("clip"), loss_curve_png(losses, "CLIP-like encoder: symmetric InfoNCE"))
        eval_images, _, canon = gather_pairs(ctx.root, held, math.ceil(p.eval_views / len(held)), size, ctx.seed + 1)
        metrics = retrieval_metrics(model, eval_images[: p.eval_views], canon[: p.eval_views], ctx.device)
        metrics.update(train_houses=len(train), eval_houses=len(held), steps=len(losses),
                       first_loss=float(np.mean(losses[:20])) if losses else None, last_loss=float(np.mean(losses[-20:])) if losses else None)
        ctx.write_text(ctx.out.train_metrics_path("clip"), json.dumps(metrics, indent=2, sort_keys=True))
        return {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
