"""The trainers' image encoders at their users' size (224 x 224 views): viewpoints per second for
ResNet-152 and CLIP ViT-B/16, set against this device's matrix-product rate.

Run with ``python -m bench.run encoders``. Random weights of the real architectures (the speed
does not depend on the values); each viewpoint is 36 views. The rate a fully used device would
reach is ``FLOPs per viewpoint / matmul rate``; the row's note gives the fraction reached (the
issue's goal: at least 0.3).
"""
from __future__ import annotations

import time

import torch

from stages.lib.precision import native_bf16

SIZE = 224
VIEWS = 36


def _matmul_rate(device: str, dtype: torch.dtype, n: int = 2048, repeats: int = 5) -> float:
    """Best FLOP/s of an n x n x n matrix product."""
    a = torch.randn(n, n, device=device).to(dtype)
    b = torch.randn(n, n, device=device).to(dtype)
    a @ b  # warm-up
    best = float("inf")
    for _ in range(repeats):
        if device == "cuda":
            torch.cuda.synchronize()
        t = time.perf_counter()
        a @ b
        if device == "cuda":
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t)
    return 2 * n ** 3 / best


def _conv_linear_flops(model: torch.nn.Module, x: torch.Tensor) -> float:
    """FLOPs (2 x multiply-adds) of the convolutions and linear layers of one forward pass."""
    total = [0]

    def hook(mod, inp, out):
        if isinstance(mod, torch.nn.Conv2d):
            total[0] += 2 * out.numel() * (mod.in_channels // mod.groups) * mod.kernel_size[0] * mod.kernel_size[1]
        elif isinstance(mod, torch.nn.Linear):
            total[0] += 2 * out.numel() * mod.in_features

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, (torch.nn.Conv2d, torch.nn.Linear))]
    with torch.inference_mode():
        model.encode_image(x)
    for h in handles:
        h.remove()
    return float(total[0])


def _resnet(device: str):
    from stages.encoders.resnet import ResNet, ResNetEncoder

    return ResNetEncoder(ResNet(), (SIZE, SIZE)).to(device)


def _clip_vit(device: str):
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    from stages.encoders.clip_vit import CLIP_MEAN, CLIP_STD, ClipVitEncoder

    # ViT-B/16's own sizes (openai/clip-vit-base-patch16).
    cfg = CLIPVisionConfig(hidden_size=768, intermediate_size=3072, num_hidden_layers=12, num_attention_heads=12,
                           image_size=SIZE, patch_size=16, projection_dim=512)
    return ClipVitEncoder(CLIPVisionModelWithProjection(cfg), SIZE, CLIP_MEAN, CLIP_STD).to(device)


def _vit_attention_flops(layers: int = 12, tokens: int = (SIZE // 16) ** 2 + 1, width: int = 768) -> float:
    """The attention products (QK^T and AV) of one image, which no linear layer counts."""
    return layers * 2 * 2 * tokens * tokens * width


def _encoder_row(name: str, encoder, device: str, peak: float, extra_flops: float = 0.0) -> dict:
    from stages.features.stage import VIEW_CHUNK

    torch.manual_seed(0)
    views = torch.rand(VIEWS, 3, *encoder.image_size, device=device)
    flops = (_conv_linear_flops(encoder, views[:1]) + extra_flops) * VIEWS
    with torch.inference_mode():
        encoder.encode_image(views[:VIEW_CHUNK])  # warm-up (and oneDNN's kernel choice)
        best = float("inf")
        for _ in range(2):
            t = time.perf_counter()
            torch.cat([encoder.encode_image(c) for c in views.split(VIEW_CHUNK)])
            if device == "cuda":
                torch.cuda.synchronize()
            best = min(best, time.perf_counter() - t)
    rate = flops / best
    return {"name": f"features: {name} {SIZE}x{SIZE} ({device})", "value": 1.0 / best, "unit": "viewpoints/s",
            "target": None, "note": f"{flops / 1e9:.0f} GFLOP a viewpoint (36 views), {rate / 1e9:.0f} GFLOP/s, "
                                    f"{rate / peak:.2f} of the best matmul rate"}


def run() -> list[dict]:
    device = "cuda" if torch.cuda.is_available() else "cpu"
    rates = {"fp32": _matmul_rate(device, torch.float32)}
    if native_bf16(device):
        rates["bf16"] = _matmul_rate(device, torch.bfloat16)
    rows = [{"name": f"matmul 2048^3 {k} ({device})", "value": v / 1e9, "unit": "GFLOP/s", "target": None,
             "note": "the device's rate the encoders are set against"} for k, v in rates.items()]
    peak = max(rates.values())
    rows.append(_encoder_row("ResNet-152", _resnet(device), device, peak))
    rows.append(_encoder_row("CLIP ViT-B/16", _clip_vit(device), device, peak, _vit_attention_flops()))
    return rows
