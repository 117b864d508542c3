"""Training the CLIP-like encoder contrastively on views of the source houses (stage ``train-clip``, ``stage.py``).

Reads top to bottom: gather (view, descriptions) pairs from the train houses, build the
vocabulary, train with the symmetric InfoNCE loss (resuming from the last saved step after a
kill), measure retrieval on the held-out houses, write the checkpoint, its loss curve and its
metrics. With ``external_path`` set it trains nothing: the checkpoint points at real CLIP
weights and the same retrieval metrics are measured for them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from pydantic import Field

from schemas.errors import DataError
from schemas.layout import Dataset
from stages.clip.data import (
    HouseTruth, canonical_description, description_variants, view_images,
)
from stages.clip.model import ClipLike, ClipModelConfig
from stages.lib.text import Tokenizer, pad_batch
from stages.lib.training import TrainerConfig, fit, step_rng

class ClipConfig(TrainerConfig):
    steps: int = Field(3000, ge=0, description="Training steps (batches).")
    batch_size: int = Field(128, ge=2, description="Pairs per batch; the other pairs are each pair's negatives.")
    weight_decay: float = Field(0.05, ge=0, description="AdamW weight decay.")
    embed_dim: int = Field(128, description="Size of the joint image/text embedding.")
    image_h: int = Field(48, description="Height of the perspective views the image encoder takes.")
    image_w: int = Field(64, description="Width of those views (4:3 with the height, docs/design.md).")
    widths: list[int] = Field([16, 32, 64, 128], description="Channels of the conv stages (each halves the resolution).")
    text_width: int = Field(128, description="Width of the text transformer.")
    text_layers: int = Field(2, description="Layers of the text transformer.")
    views_per_house: int = Field(1000, description="Most (viewpoint, view) pairs drawn from one train house.")
    eval_views: int = Field(500, description="Held-out views used to measure retrieval.")
    external_path: str | None = Field(None, description="Directory of real CLIP weights (transformers format); set: load instead of train.")


# ---------------------------------------------------------------- pairs


def sample_views(root: Path, scan: str, limit: int, rng: np.random.Generator) -> list[tuple[str, int]]:
    """Up to ``limit`` distinct (viewpoint, view index) pairs of one house, drawn at random."""
    house = Dataset(root).house(scan)
    keys = [(vp, ix) for vp in sorted(v.id for v in house.viewpoints) for ix in range(36)]
    if len(keys) > limit:
        keys = [keys[i] for i in sorted(rng.choice(len(keys), limit, replace=False))]
    return keys


def gather_pairs(root: Path, scans: list[str], per_house: int, size: tuple[int, int], seed: int):
    """(images [N,3,h,w] uint8, variant lists, canonical descriptions) of views of ``scans``."""
    images, variants, canon = [], [], []
    for k, scan in enumerate(scans):
        keys = sample_views(root, scan, per_house, step_rng(seed, k))
        truth = HouseTruth(Dataset(root).house(scan), root)
        vps = sorted({vp for vp, _ in keys})
        row = {vp: i for i, vp in enumerate(vps)}
        views = view_images(root, scan, vps, size)
        for vp, ix in keys:
            room, objs = truth.room_of(vp), truth.objects_seen(vp, ix)
            images.append(views[row[vp], ix])
            variants.append(description_variants(room, objs))
            canon.append(canonical_description(room, objs))
    if not images:
        raise DataError(Dataset(root).houses_dir, "-", "split", f"no views in houses {scans}")
    return torch.stack(images), variants, canon


def source_instructions(root: Path, scans: list[str]) -> list[str]:
    """Seed instructions of ``scans``, so that the vocabulary holds the words they use."""
    ds = Dataset(root)
    keep = set(scans)
    return [t for ep in ds.episodes("source") if ep.scan in keep for t in ep.instructions] if ds.r2r_path("source").exists() else []


# ---------------------------------------------------------------- retrieval


def _chance_any_in_top_k(n: int, m: np.ndarray, k: int) -> np.ndarray:
    """P(at least one of ``m`` matching items is in a random top ``k`` of ``n``)."""
    k = min(k, n)
    # 1 - C(n-m, k) / C(n, k), as a product to stay in floating point.
    miss = np.ones(len(m))
    for j in range(k):
        miss *= np.clip((n - m - j) / (n - j), 0, None)
    return 1 - miss


@torch.inference_mode()
def retrieval_metrics(clip, images: torch.Tensor, canon: list[str], device="cpu", batch: int = 256) -> dict:
    """Recall@1/@5 both ways on views whose true text is their canonical description.

    Texts are deduplicated, so image->text has one right answer among the unique texts;
    text->image counts a hit when any view with that description is in the top k. Chance is
    the same measure under a random ranking.
    """
    texts = sorted(set(canon))
    label = torch.tensor([texts.index(c) for c in canon])
    img = torch.cat([clip.encode_image(images[i : i + batch].to(device).float() / 255) for i in range(0, len(images), batch)])
    txt = torch.cat([clip.encode_text(texts[i : i + batch]) for i in range(0, len(texts), batch)])
    sim = (img @ txt.T).float().cpu()
    out = {"views": len(canon), "texts": len(texts)}
    matches = np.bincount(label.numpy(), minlength=len(texts))
    for k in (1, 5):
        top_t = sim.topk(min(k, len(texts)), dim=1).indices
        out[f"image_to_text_r{k}"] = float((top_t == label[:, None]).any(1).float().mean())
        out[f"image_to_text_r{k}_chance"] = min(k, len(texts)) / len(texts)
        top_i = sim.T.topk(min(k, len(canon)), dim=1).indices
        hit = (label[top_i] == torch.arange(len(texts))[:, None]).any(1)
        out[f"text_to_image_r{k}"] = float(hit.float().mean())
        out[f"text_to_image_r{k}_chance"] = float(_chance_any_in_top_k(len(canon), matches, k).mean())
    return out


# ---------------------------------------------------------------- training


def model_config(p: ClipConfig, vocab_size: int) -> ClipModelConfig:
    return ClipModelConfig(image_h=p.image_h, image_w=p.image_w, widths=tuple(p.widths), embed_dim=p.embed_dim,
                           vocab_size=vocab_size, text_width=p.text_width, text_layers=p.text_layers)


def train_clip(p: ClipConfig, images: torch.Tensor, variants: list[list[str]], tok: Tokenizer, seed: int,
               device="cpu", resume_path: Path | None = None, stop_after: int | None = None,
               log=None) -> tuple[ClipLike, list[float]]:
    """Train on ``images`` [N,3,h,w] uint8 and their description ``variants``; returns model, losses."""
    torch.manual_seed(seed)
    model = ClipLike(model_config(p, len(tok)), tok).to(device)
    tokens = [tok.encode(v, model.cfg.max_text_len) for vs in variants for v in vs]
    first = np.cumsum([0] + [len(vs) for vs in variants])
    batch = min(p.batch_size, len(images))

    def step_loss(step: int, rng: np.random.Generator) -> torch.Tensor:
        idx = np.sort(rng.choice(len(images), batch, replace=False))
        pick = first[idx] + rng.integers(0, np.diff(first)[idx])  # one description variant per view
        ids, _ = pad_batch([tokens[i] for i in pick])
        x = images[torch.from_numpy(idx)].to(device).float() / 255
        return model.loss(x, torch.tensor(ids, device=device))

    losses = fit(model, p, step_loss, seed, "train-clip", resume_path, stop_after, log)
    return model, losses

