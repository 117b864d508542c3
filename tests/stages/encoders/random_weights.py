"""Random weights of the real trainer encoders, saved in the form users point features.weights at."""
from __future__ import annotations

from pathlib import Path

import torch


def resnet152_file(folder: Path) -> Path:
    """A torchvision-format ResNet-152 state_dict file (random values)."""
    from stages.encoders.resnet import ResNet

    torch.manual_seed(0)
    path = Path(folder) / "resnet152-random.pth"
    torch.save(ResNet().state_dict(), path)
    return path


def clip_vit_dir(folder: Path) -> Path:
    """A local transformers CLIP vision model directory: ViT-B/16's layout, shrunk (projection 24)."""
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    torch.manual_seed(0)
    cfg = CLIPVisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
                           image_size=32, patch_size=16, projection_dim=24)
    path = Path(folder) / "clip-vit"
    CLIPVisionModelWithProjection(cfg).save_pretrained(path)
    return path
