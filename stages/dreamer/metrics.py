"""Quality of dreamt houses, for the QA report: texture, semantic consistency and realism.

Each model (the full dreamer, and the ablation without L_reg when it was trained) dreams the
same few house pairs afresh with Algorithm 1 and the same seeded choices, so the numbers
compare models rather than samples:

- texture consistency: mean cosine of M(E(I_C)^T) between views of the same generated room,
  against views of different rooms (KED's claim is that the first is high, the gap positive).
  E and M are the final full model's for every model measured: the ablation never trains its M
  (L_tex is off) nor moves its batch-norm statistics, so its own M would score a different
  embedding rather than different images;
- semantic consistency: CLIP-like feature distance between A's views and C's (eq. 5's MAE, and
  1 - cosine);
- realism: Frechet distance between CLIP-like features of generated and source views.
"""
from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np
import scipy.linalg
import torch
import torch.nn.functional as F

from schemas.layout import Dataset
from stages.dreamer.data import load_house, read_pano, to_tensor
from stages.dreamer.dream import dream_panoramas, house_pairs, plan_dream
from stages.dreamer.losses import HORIZON_VIEWS, Frozen
from stages.dreamer.model import load_dreamer
from stages.dreamer.config import ABLATION_CHECKPOINT, CHECKPOINT, FULL_AT_ABLATION

MODELS = {"full": CHECKPOINT, "full_at_ablation": FULL_AT_ABLATION, "noreg": ABLATION_CHECKPOINT}


def frechet_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Frechet distance between Gaussians fitted to the rows of x and of y."""
    mx, my = x.mean(0), y.mean(0)
    cx, cy = np.cov(x, rowvar=False), np.cov(y, rowvar=False)
    covmean = scipy.linalg.sqrtm(cx @ cy)
    if np.iscomplexobj(covmean):
        covmean = covmean.real
    return float(((mx - my) ** 2).sum() + np.trace(cx + cy - 2 * covmean))


def room_labels(house) -> dict[str, str]:
    labels = {vp: f"room{i}" for i, room in enumerate(house.rooms) for vp in room}
    labels.update({vp: f"key{vp}" for vp in house.key_nodes})
    return labels


@torch.no_grad()
def texture_consistency(model, panos: torch.Tensor, labels: list[str]) -> dict[str, float]:
    vec = F.normalize(model.M(model.E.texture(panos)), dim=1)
    sim = (vec @ vec.T).cpu().numpy()
    same, diff = [], []
    for i, j in combinations(range(len(labels)), 2):
        (same if labels[i] == labels[j] else diff).append(sim[i, j])
    s = float(np.mean(same)) if same else float("nan")
    d = float(np.mean(diff)) if diff else float("nan")
    return {"texture_same_room": s, "texture_other_room": d, "texture_gap": s - d}


@torch.no_grad()
def compute_dreamer_metrics(root: Path, houses: int = 4, seed: int = 0, device: str = "cpu") -> dict:
    """Metrics of every dreamer checkpoint found under ``root``; {} when none was trained."""
    root = Path(root)
    if not (root / CHECKPOINT).is_file():
        return {}
    frozen = Frozen()
    clip_path = root / "checkpoints" / "clip.pt"
    if clip_path.is_file():
        from stages.clip.model import load_clip

        frozen.clip = load_clip(clip_path, device)
    scans = Dataset(root).houses(["train"])
    pairs = house_pairs(scans, houses, seed)
    loaded = {scan: load_house(root, scan) for pair in pairs for scan in pair}
    out: dict = {"houses": len(pairs)}
    judge, judge_ckpt = load_dreamer(root / CHECKPOINT, device)  # the one texture embedding, see above
    for name, rel in MODELS.items():
        if not (root / rel).is_file():
            continue
        model, ckpt = (judge, judge_ckpt) if rel == CHECKPOINT else load_dreamer(root / rel, device)
        size = tuple(ckpt["resolution"])
        tex, sem_mae, sem_cos, gen_feats, src_feats = [], [], [], [], []
        for i, (a_scan, b_scan) in enumerate(pairs):
            a, b = loaded[a_scan], loaded[b_scan]
            plan = plan_dream(a, b, np.random.default_rng([seed, i]))
            dreamt = dream_panoramas(model, root, a, b, plan, size, 8, device)
            vps = list(dreamt)
            pano_c = to_tensor([read_pano_array(dreamt[vp], size) for vp in vps], device)
            labels = room_labels(a)
            tex.append(texture_consistency(judge, pano_c, [labels.get(vp, vp) for vp in vps]))
            if frozen.clip is not None:
                pano_a = to_tensor([read_pano(Dataset(root).pano_path(a_scan, vp), size) for vp in vps], device)
                fa = frozen.clip.encode_image(frozen.pano_views(pano_a, HORIZON_VIEWS).flatten(0, 1))
                fc = frozen.clip.encode_image(frozen.pano_views(pano_c, HORIZON_VIEWS).flatten(0, 1))
                sem_mae.append(float((fa - fc).abs().mean()))
                sem_cos.append(float(1 - (fa * fc).sum(1).mean()))
                gen_feats.append(fc.cpu().numpy())
                src_feats.append(fa.cpu().numpy())
        row = {"step": int(ckpt.get("step", 0))}
        for key in tex[0] if tex else []:
            row[key] = float(np.nanmean([t[key] for t in tex]))
        if sem_mae:
            row["semantic_mae"] = float(np.mean(sem_mae))
            row["semantic_cosine_distance"] = float(np.mean(sem_cos))
            row["frechet_clip"] = frechet_distance(np.concatenate(gen_feats), np.concatenate(src_feats))
        out[name] = row
    return out


def read_pano_array(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    import cv2

    if img.shape[:2] == tuple(size):
        return img
    return cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA)
