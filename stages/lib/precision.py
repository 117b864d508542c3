"""Mixed precision for the heavy training and inference loops: bf16 autocast where the hardware
multiplies bf16 natively, full fp32 elsewhere.

Under autocast the matrix products and convolutions run in bf16 while the weights, the optimiser
state, the losses and reductions stay fp32. A CUDA GPU with bf16 does this natively, and so does a
CPU with AVX512-BF16 or AMX: on this project's 2-core AMD EPYC (AVX512-BF16) a bf16 matrix
product is 5x faster than fp32, a dreamer training step 1.4x and a speaker step 1.5x, with the
same losses (the measurements are in the README's Timings). A CPU without those instructions
would emulate bf16, slower than fp32, so it keeps fp32.

``ENVDREAM_PRECISION=fp32`` forces fp32 everywhere (to compare, or to reproduce a run made on a
machine without bf16).
"""
from __future__ import annotations

import contextlib
import os

import torch


def native_bf16(device: torch.device | str) -> bool:
    """Whether ``device`` multiplies bf16 natively (and fp32 is not forced)."""
    if os.environ.get("ENVDREAM_PRECISION", "").lower() == "fp32":
        return False
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        # torch has no public query for these; its own CPU tests use the same functions.
        return torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()
    return False


def autocast(device: torch.device | str):
    """A bf16 autocast context on ``device`` where ``native_bf16``, else one that does nothing."""
    device = torch.device(device)
    if native_bf16(device):
        return torch.autocast(device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()
