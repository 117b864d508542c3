"""Stage ``caption``: the speaker describes every sampled trajectory.

Per house: the CLIP-like features of all 36 views of every viewpoint the trajectories visit
(the features stage's, read from its shard of the house), then batched decoding with the
frozen speaker. The first instruction of a path is decoded with ``first``, further ones with
``more``; both sample from the nucleus (top-p) and block repeated n-grams. ``first`` samples at
temperature 0.5, close to greedy but not one answer per path: greedy gave the same instruction
to similar paths (15-23% duplicates on the tiny profile, 10.8% of the default run's 166,772
first instructions), while on the default profile's 825 held-out paths sampling at 0.5 scored
as well as greedy (CIDEr 0.796 against 0.776, BLEU-4 0.346 against 0.358) with no duplicates.
``more`` samples at temperature 1, for variety among a path's instructions. ``finish`` gathers
the houses into one R2R file.
"""
from __future__ import annotations

from pathlib import Path
import torch
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError
from schemas.layout import LAYOUT, Dataset
from schemas.r2r import load_r2r
from stages.speaker.data import house_trajectory_features
from stages.speaker.decoding import Decoding
from stages.speaker.model import load_speaker

MERGED = LAYOUT.generated_r2r_path
SPEAKER_CHECKPOINT = LAYOUT.checkpoint_path("speaker")


class CaptionConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    instructions_per_path: int = Field(3, description="Instructions written for each sampled path (R2R has 3).")
    first: Decoding = Field(default_factory=lambda: Decoding(method="sample", temperature=0.5, top_p=0.9),
                            description="Decoding of each path's first instruction (sampled cool: greedy repeats itself on similar paths).")
    more: Decoding = Field(default_factory=lambda: Decoding(method="sample", temperature=1.0, top_p=0.9),
                           description="Decoding of its further instructions (sampled: greedy and beam have one answer).")
    batch_size: int = Field(1024, description="Trajectories decoded together.")


@torch.inference_mode()
def caption_records(speaker, root: Path, scan: str, records: list[dict], p: CaptionConfig,
                    seed: int, device="cpu") -> list[dict]:
    """``records`` (R2R, no instructions) of one house with ``instructions_per_path`` each."""
    if not records:
        return []
    traj = house_trajectory_features(None, root, scan, [(r["path"], r["heading"]) for r in records]).to(device)
    gen = torch.Generator(device=device).manual_seed(seed)
    texts: list[list[str]] = [[] for _ in records]
    for k in range(p.instructions_per_path):
        decoding = p.first if k == 0 else p.more
        for i in range(0, len(records), p.batch_size):
            for j, text in enumerate(caption_batch(speaker, traj, slice(i, i + p.batch_size), gen, decoding.kwargs())):
                texts[i + j].append(text)
    return [{**r, "instructions": t} for r, t in zip(records, texts)]


def caption_batch(speaker, traj, rows: slice, gen: torch.Generator, decoding: dict,
                  mask: torch.Tensor | None = None) -> list[str]:
    """The speaker's instructions for trajectories ``rows`` of ``traj``; ``mask`` (1, D) is an
    environmental-dropout mask on the view features (back-translation, ``stages.nav.data``)."""
    pano, view_ix, angles, steps = traj.batch(rows)
    if mask is not None:
        pano = pano * mask.to(pano.device)
    return speaker.decode_texts(speaker.generate(pano, view_ix, angles, steps, generator=gen, **decoding))


class CaptionStage(Stage):
    name = "caption"
    needs = ("sample", "features", "train-speaker")
    config_key = "caption"
    uses_gpu = True
    reads = f"trajectories/<scan>.json, {SPEAKER_CHECKPOINT}, features/clip/<scan>.npy|.json"
    writes = f"{LAYOUT.generated_dir}/<scan>.json, {MERGED}"
    reads_config = ("sample.splits",)

    def tasks(self, root: Path) -> list[str]:
        return Dataset(root).houses(self.setting("sample.splits"))

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        # Connectivity decides each step's view towards the next viewpoint.
        return [ds.trajectories_path(task), ds.checkpoint_path("speaker"), ds.connectivity_path(task),
                *ds.feature_shard_paths("clip", task)]

    def run(self, ctx: TaskContext) -> dict[str, float]:
        root, ds = Path(ctx.root), ctx.data
        path = ds.trajectories_path(ctx.task)
        records = [e.model_dump(mode="json", exclude_none=True) for e in load_r2r(path)]
        for i, r in enumerate(records):
            if r["scan"] != ctx.task:
                raise DataError(path, i, "scan", f"{r['scan']!r} in the trajectories of {ctx.task!r}")
        speaker = load_speaker(ds.checkpoint_path("speaker"), ctx.device)
        out = caption_records(speaker, root, ctx.task, records, self.params, ctx.seed, ctx.device)
        ctx.write_json(ctx.out.generated_episodes_path(ctx.task), out)
        return {"paths": len(out), "instructions": sum(len(r["instructions"]) for r in out)}

    def finish(self, ctx: TaskContext) -> dict[str, float]:
        root, ds = Path(ctx.root), ctx.data
        episodes = []
        for scan in self.tasks(root):
            episodes += [e.model_dump(mode="json", exclude_none=True) for e in load_r2r(ds.generated_episodes_path(scan))]
        episodes.sort(key=lambda r: r["path_id"])
        ctx.write_json(ctx.out.generated_r2r_path, episodes)
        # Named apart from the per-house counts: the runner adds finish's stats to the tasks'.
        return {"merged_paths": len(episodes), "merged_instructions": sum(len(r["instructions"]) for r in episodes)}
