"""Stage ``filter``: a data flywheel that keeps the generated instructions a follower can follow.

KED keeps every caption. Here, per round (``filter.rounds``):

1. an EnvDrop follower (``stages.nav.agents``) is trained on the source episodes, plus the
   pairs the previous round kept;
2. it follows every generated instruction in its house (greedy); each pair is scored by the
   follower's nDTW and SPL against the sampled path;
3. pairs with nDTW below ``min_ndtw`` are dropped (or, with ``keep_fraction``, all but the best
   fraction);
4. before the next round the speaker is fine-tuned on the kept pairs and re-captions every path.

Outputs: ``annotations/R2R_generated_filtered.json`` (the last round's kept pairs, R2R format,
readable by any trainer), ``annotations/flywheel_scores.json`` (every pair's scores in every
round, so users can choose their own threshold) and, after a second round, the fine-tuned
speaker ``checkpoints/speaker_flywheel.pt``. ``rounds: 0`` keeps every pair (KED's behaviour).
The validate stage's ``S+Gf`` condition trains on the filtered file.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.layout import LAYOUT, Dataset
from schemas.r2r import R2REpisode



class FilterConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    rounds: int = Field(1, ge=0, description="Filter rounds (0: keep every pair, as KED).")
    min_ndtw: float = Field(0.5, ge=0, le=1, description="Pairs whose follower nDTW is below this are dropped.")
    keep_fraction: float | None = Field(None, gt=0, le=1, description="Instead of min_ndtw: keep this best fraction by nDTW.")
    follower_updates: int = Field(600, ge=1, description="IL + A2C updates of each round's EnvDrop follower.")
    batch_size: int = Field(32, description="Episodes per follower update.")
    speaker_steps: int = Field(300, ge=0, description="Speaker fine-tuning steps on the kept pairs between rounds.")
    speaker_lr: float = Field(2e-4, description="Learning rate of the fine-tuning.")


def train_episodes(ds: Dataset) -> list[R2REpisode]:
    """The seed episodes of the train houses (the world stage's; the export writes R2R_train.json
    later): never the held-out houses, which validation keeps unseen."""
    train = set(ds.houses(["train"]))
    return [e for e in ds.episodes("source") if e.scan in train]


def follow_scores(policy, env, episodes, graphs) -> dict[str, np.ndarray]:
    """The follower's greedy trajectories on ``episodes`` scored against their own paths."""
    from stages.nav.agents.common import predict
    from stages.nav.metrics import MetricOptions, score_paths

    flat, lens = predict(policy, env, episodes, desc="filter: scoring")
    refs = [graphs.nodes(e.scan, e.path) for e in episodes]
    ref_len = np.array([len(r) for r in refs], dtype=np.int64)
    ref_flat = np.concatenate(refs) if refs else np.zeros(0, dtype=np.int64)
    return score_paths(graphs, flat, lens, ref_flat, ref_len, MetricOptions())


def train_follower(data, env, source, pool, p: FilterConfig, seed: int, vocab: int):
    from pipeline.progress import step_range
    from stages.nav.agents import agent_config, make_policy
    from stages.nav.train import Pool, train

    cfg = agent_config("envdrop")
    torch.manual_seed(seed)
    policy = make_policy("envdrop", cfg, vocab, data.features.shape[-1], 4 * env.tile).to(env.device)
    bar = iter(step_range(0, p.follower_updates, "filter: follower", unit="update"))
    train(policy, cfg, env, source, Pool.plain(pool) if pool else None, p.follower_updates, p.batch_size, seed,
          progress=lambda _: next(bar, None))
    return policy


def keep_mask(ndtw: np.ndarray, p: FilterConfig) -> np.ndarray:
    if p.keep_fraction is not None:
        k = max(1, int(round(p.keep_fraction * len(ndtw))))
        order = np.argsort(-ndtw, kind="stable")
        keep = np.zeros(len(ndtw), dtype=bool)
        keep[order[:k]] = True
        return keep
    return ndtw >= p.min_ndtw


def finetune_speaker(ds: Dataset, kept: list[R2REpisode], p: FilterConfig, seed: int, device: str,
                     resume_path: Path | None = None):
    """The dataset's speaker, fine-tuned on ``kept`` by teacher forcing through the trainers'
    loop (``stages.lib.training.fit``: AdamW, cosine decay, resumable from ``resume_path``)."""
    from stages.lib.text import pad_batch
    from stages.lib.training import TrainerConfig, fit
    from stages.speaker.data import TrajectoryFeatures, house_trajectory_features
    from stages.speaker.model import load_speaker

    speaker = load_speaker(ds.checkpoint_path("speaker"), device)
    by_scan: dict[str, list[R2REpisode]] = {}
    for e in kept:
        by_scan.setdefault(e.scan, []).append(e)
    parts, texts = [], []
    for scan, eps in by_scan.items():
        parts.append(house_trajectory_features(None, ds.root, scan, [(e.path, e.heading) for e in eps]))
        texts += [list(e.instructions) for e in eps]
    traj = TrajectoryFeatures.concat(parts)
    tok = speaker.tokenizer
    pairs = [(i, tok.encode(t, 80)) for i, ts in enumerate(texts) for t in ts]
    speaker.requires_grad_(True)  # loaded frozen, for decoding
    # Features computed under inference mode cannot enter a graph that is differentiated.
    traj = TrajectoryFeatures(*(x.clone() for x in (traj.views, traj.vp, traj.view_ix, traj.angles, traj.steps)))
    trainer = TrainerConfig(steps=p.speaker_steps, batch_size=32, lr=p.speaker_lr, weight_decay=0.01, warmup=0,
                            grad_clip=5.0, save_every=100)

    def step_loss(step: int, rng: np.random.Generator) -> torch.Tensor:
        pick = np.sort(rng.choice(len(pairs), min(trainer.batch_size, len(pairs)), replace=False))
        rows = torch.tensor([pairs[k][0] for k in pick])
        ids, lengths = pad_batch([pairs[k][1] for k in pick])
        pano, view_ix, angles, steps = traj.batch(rows)
        return speaker.nll(pano, view_ix, angles, torch.tensor(ids), lengths, steps).mean()

    with torch.enable_grad():
        fit(speaker, trainer, step_loss, seed, "filter: speaker", resume_path)
    return speaker


class FilterStage(Stage):
    name = "filter"
    needs = ("caption", "features", "train-speaker")
    config_key = "filter"
    reads = "annotations/R2R_generated.json, annotations/R2R_source.json, features/clip.hdf5, checkpoints/speaker.pt"
    writes = (f"{LAYOUT.r2r_path('generated_filtered')}, {LAYOUT.flywheel_scores_path}, "
              f"{LAYOUT.checkpoint_path('speaker_flywheel')} (rounds > 1)")
    parallel = False  # trains a follower with all cores
    uses_gpu = True
    reads_config = ("caption.instructions_per_path",)

    def tasks(self, root: Path) -> list[str]:
        return ["flywheel"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        return [ds.r2r_path("generated"), ds.r2r_path("source"), ds.features_path("clip"),
                ds.checkpoint_path("speaker"),
                *[ds.connectivity_path(s) for s in ds.scans()]]  # not the export's probe graph

    def run(self, ctx: TaskContext) -> dict[str, float]:
        from stages.caption.stage import caption_records
        from stages.nav.env import r2r_episodes
        from stages.nav.spaces import make_env
        from stages.nav.envdata import EnvData, speaker_tokenizer

        p = self.params
        ds = ctx.data
        generated = ds.episodes("generated")
        if p.rounds == 0:
            ctx.write_json(ctx.out.r2r_path("generated_filtered"),
                           [e.model_dump(mode="json", exclude_none=True) for e in generated])
            ctx.write_json(ctx.out.flywheel_scores_path, {"rounds": []})
            return {"rounds": 0, "kept": sum(len(e.instructions) for e in generated)}
        source = r2r_episodes(train_episodes(ds))
        scans = sorted({e.scan for e in source} | {e.scan for e in generated})
        data = EnvData.from_dataset(ds, scans)
        tok = speaker_tokenizer(ds)
        env = make_env(data, "panoramic", tokenizer=tok, device=ctx.device)
        rounds, kept_pool, seconds = [], [], {}
        current = generated
        speaker = None
        for r in range(p.rounds):
            t0 = time.perf_counter()
            policy = train_follower(data, env, source, kept_pool, p, ctx.seed + r, len(tok))
            eps = r2r_episodes(current)
            scores = follow_scores(policy, env, eps, data.graphs)
            keep = keep_mask(scores["nDTW"], p)
            kept_ids = {e.instr_id for e, k in zip(eps, keep) if k}
            kept_records = []
            for rec in current:
                texts = [t for k, t in enumerate(rec.instructions) if f"{rec.path_id}_{k}" in kept_ids]
                if texts:
                    kept_records.append(rec.model_copy(update={"instructions": texts}))
            kept_pool = [e for e in eps if e.instr_id in kept_ids]
            rounds.append({"round": r + 1, "pairs": len(eps), "kept": int(keep.sum()),
                           "kept_fraction": float(keep.mean()) if len(keep) else 0.0,
                           "mean_ndtw": float(scores["nDTW"].mean()), "mean_spl": float(scores["SPL"].mean()),
                           "kept_mean_ndtw": float(scores["nDTW"][keep].mean()) if keep.any() else 0.0,
                           "instr_ids": [e.instr_id for e in eps],
                           "instructions": [e.instruction for e in eps],
                           "ndtw": np.round(scores["nDTW"], 4).tolist(), "spl": np.round(scores["SPL"], 4).tolist()})
            ctx.log.info("flywheel round %d: kept %d of %d pairs", r + 1, int(keep.sum()), len(eps))
            if r + 1 < p.rounds and kept_records:
                # The next round's captions: the speaker fine-tuned on what this round kept.
                resume = ctx.scratch / f"speaker_round{r + 1}.pt" if ctx.scratch is not None else None
                speaker = finetune_speaker(ds, kept_records, p, ctx.seed + r, ctx.device, resume)
                n = self.setting("caption.instructions_per_path")
                from stages.caption.stage import CaptionConfig
                cap = CaptionConfig(instructions_per_path=n)
                blank = [{**e.model_dump(mode="json", exclude_none=True), "instructions": []} for e in generated]
                by_scan: dict[str, list[dict]] = {}
                for rec in blank:
                    by_scan.setdefault(rec["scan"], []).append(rec)
                recaptioned = []
                for scan, recs in by_scan.items():
                    recaptioned += caption_records(speaker, ds.root, scan, recs, cap, ctx.seed + r, ctx.device)
                current = [R2REpisode.model_validate(x) for x in sorted(recaptioned, key=lambda x: x["path_id"])]
            # Seconds go to the stats (the marker and manifest), not the scores file: outputs
            # must not depend on how fast the machine was.
            seconds[f"round{r + 1}_s"] = round(time.perf_counter() - t0, 2)
        ctx.write_json(ctx.out.r2r_path("generated_filtered"),
                       [e.model_dump(mode="json", exclude_none=True) for e in kept_records])
        ctx.write_json(ctx.out.flywheel_scores_path, {"min_ndtw": p.min_ndtw, "keep_fraction": p.keep_fraction,
                                                      "rounds": rounds})
        if speaker is not None:
            from stages.speaker.model import checkpoint_dict
            from stages.lib.training import save_checkpoint
            save_checkpoint(checkpoint_dict(speaker, p.speaker_steps), ctx.output(ctx.out.checkpoint_path("speaker_flywheel")))
        return {"rounds": p.rounds, "pairs": rounds[-1]["pairs"], "kept": rounds[-1]["kept"], **seconds}
