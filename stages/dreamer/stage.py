"""The dreamer's two stages.

``train-dreamer``: the full model (eq. 8), then, when ``ablation_steps`` > 0, the same model
without L_reg for the ablation of the QA report. One task, "dreamer".

``dream``: new houses, room by room, as KED's Algorithm 1 (``dream.py`` says how); one task
per generated house.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline.stage import Stage, TaskContext
from schemas.connectivity import dump_connectivity
from schemas.errors import DataError
from schemas.house import DreamMetadata, HouseFile
from schemas.layout import LAYOUT, Dataset
from schemas.rooms import RoomsFile, dump_rooms
from stages.dreamer.data import load_house
from stages.dreamer.config import (ABLATION_CHECKPOINT, CHECKPOINT, FULL_AT_ABLATION, SCHEDULE_ONLY,
                                   DreamerConfig)
from stages.dreamer.dream import (
    COPIED, DreamConfig, dream_panoramas, generated_house_record, generated_rooms_record, house_pairs, new_image_ids,
    plan_dream, transfer_panoramas,
)
from stages.dreamer.losses import Frozen
from stages.dreamer.model import load_dreamer
from stages.dreamer.sampler import PanoSampler
from stages.dreamer.train import Run, fit
from stages.lib.training import save_checkpoint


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
            files += [root / p.speaker_checkpoint, ds.source_r2r_path]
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
        ctx.write_json(ctx.out.dreamer_history_path, {"note": "per-step losses are inside the checkpoints"} | stats)
        return stats


def checkpoint_dict_from(final: dict, weights: dict) -> dict:
    """A weights-only checkpoint sharing ``final``'s config, for a snapshot of the same model."""
    keep = ("kind", "net", "tag", "config", "settings", "resolution")
    return {**{k: final[k] for k in keep}, "model": weights}


class DreamStage(Stage):
    name = "dream"
    needs = ("world", "partition", "train-dreamer")
    config_key = "dream"
    uses_gpu = True
    reads = "train houses (graph, panoramas, semantic maps, rooms), checkpoints/dreamer.pt (method ked)"
    writes = "generated houses: connectivity, panoramas (dreamt RGB, copied depth/semantics), houses/, rooms/"
    params: DreamConfig

    def tasks(self, root: Path) -> list[str]:
        return [f"{self.params.prefix}{i:04d}" for i in range(self.params.num_houses)]

    def pair(self, root: Path, task: str) -> tuple[str, str]:
        index = int(task[len(self.params.prefix):])
        scans = Dataset(root).houses(["train"])
        pairs = house_pairs(scans, self.params.num_houses, self.config.seed)
        if not pairs:
            raise DataError(Dataset(root).houses_dir, "-", "split",
                            f"dreaming needs 2 or more train houses, found {len(scans)}")
        return pairs[index]

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        if not ds.houses_dir.is_dir():
            return []
        a, b = self.pair(root, task)
        ked = self.params.method == "ked"
        files = [ds.root / self.params.checkpoint] if ked else []
        for scan in (a, b):
            files += [ds.house_path(scan), ds.rooms_path(scan), ds.connectivity_path(scan)]
        vps_a, vps_b = ds.included_viewpoints(a), ds.included_viewpoints(b)
        files += [ds.pano_path(a, vp, kind) for vp in vps_a for kind in ("rgb", *COPIED)]
        # B's class maps: the transfer's statistics are per class, and so are a class-aware dreamer's.
        files += [ds.pano_path(b, vp, kind) for vp in vps_b for kind in ("rgb", "sem")]
        return files

    def run(self, ctx: TaskContext) -> dict[str, float]:
        root, scan, ds, out = ctx.root, ctx.task, ctx.data, ctx.out
        a_scan, b_scan = self.pair(root, scan)
        a, b = load_house(root, a_scan), load_house(root, b_scan)
        plan = plan_dream(a, b, np.random.default_rng(ctx.seed))
        step = 0
        if self.params.method == "ked":
            model, ckpt = load_dreamer(root / self.params.checkpoint, ctx.device)
            step = int(ckpt.get("step", 0))
            images = dream_panoramas(model, root, a, b, plan, tuple(ckpt["resolution"]), self.params.batch, ctx.device)
        else:
            images = transfer_panoramas(root, a, b, plan, self.params.method)

        new_of = new_image_ids(scan, [e.image_id for e in a.entries])
        for old, img in images.items():
            ok, jpg = cv2.imencode(".jpg", img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.params.jpeg_quality])
            ctx.write_bytes(out.pano_path(scan, new_of[old]), jpg.tobytes())
            for kind in COPIED:
                src = ds.pano_path(a_scan, old, kind)
                if src.is_file():
                    ctx.write_bytes(out.pano_path(scan, new_of[old], kind), src.read_bytes())

        entries = [e.model_copy(update={"image_id": new_of[e.image_id]}) for e in a.entries]
        ctx.write_text(out.connectivity_path(scan), dump_connectivity(entries))
        meta = DreamMetadata(
            house_a=a_scan, house_b=b_scan, method=self.params.method, checkpoint_step=step,
            room_mapping=plan.rooms, key_node_mapping=plan.key_nodes,
            vp_mapping={new_of[e.image_id]: e.image_id for e in a.entries},
        )
        # Through the schemas both ways: A's files are checked on read, C's before they are written.
        house_a = ds.house(a_scan).model_dump(mode="json")
        house_c = generated_house_record(house_a, scan, meta.vp_mapping, meta)
        ctx.write_text(out.house_path(scan), HouseFile.model_validate(house_c).check(LAYOUT.house_path(scan)).dumps())
        rooms_a = ds.rooms(a_scan).model_dump(mode="json")
        rooms_c = RoomsFile.model_validate(generated_rooms_record(rooms_a, scan, new_of),
                                           context={"file": str(LAYOUT.rooms_path(scan))})
        ctx.write_text(out.rooms_path(scan), dump_rooms(rooms_c))
        return {"houses": 1, "panoramas": len(images), "rooms": len(plan.rooms),
                "key_nodes": len(a.key_nodes), "uncovered": len(plan.uncovered)}
