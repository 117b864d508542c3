"""CLIP ViT-B/16 image features (transformers, from a local directory).

HAMT and DUET were released with CLIP ViT-B/16 view features. The model is loaded with
``CLIPVisionModelWithProjection.from_pretrained(dir, local_files_only=True)``; the features are
its projected image embeddings (512-d for ViT-B/16). Views are resized to the model's square input
as CLIP's own preprocessing does (shorter side to the input size, centre crop) and normalised with
the processor's mean and standard deviation (CLIP's defaults when the directory has no processor file).
"""
from __future__ import annotations

import json
from pathlib import Path

import torch
from torch import nn

from stages.lib.precision import autocast

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


class ClipVitEncoder(nn.Module):
    def __init__(self, model, input_size: int, mean, std):
        super().__init__()
        self.model = model.eval()
        self.input_size = input_size
        # Views keep DESIGN.md's 4:3 aspect at the model's height; the centre square is cropped.
        self.image_size = (input_size, round(input_size * 4 / 3))
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1))

    def encode_image(self, views: torch.Tensor) -> torch.Tensor:
        s = self.input_size
        left = (views.shape[-1] - s) // 2
        x = (views[..., :s, left:left + s] - self.mean) / self.std
        # bf16 where the device multiplies it natively (stages.lib.precision), as the ResNet.
        with autocast(x.device):
            return self.model(pixel_values=x.to(self.model.dtype)).image_embeds.float()


def _norm_stats(path: Path) -> tuple[tuple, tuple]:
    proc = path / "preprocessor_config.json"
    if proc.is_file():
        cfg = json.loads(proc.read_text())
        return tuple(cfg.get("image_mean", CLIP_MEAN)), tuple(cfg.get("image_std", CLIP_STD))
    return CLIP_MEAN, CLIP_STD


def load_clip_vit(model_dir: str | Path, device: str) -> ClipVitEncoder:
    from transformers import CLIPVisionModelWithProjection

    from schemas.errors import DataError

    path = Path(model_dir)
    if not path.is_dir():
        raise DataError(path, "-", "features.weights", "no CLIP model directory (openai/clip-vit-base-patch16 saved locally)")
    try:
        model = CLIPVisionModelWithProjection.from_pretrained(str(path), local_files_only=True)
    except (OSError, ValueError) as exc:
        raise DataError(path, "-", "features.weights", f"could not load a CLIP vision model: {exc}") from None
    mean, std = _norm_stats(path)
    return ClipVitEncoder(model, model.config.image_size, mean, std).to(device)
