"""Mixed precision: bf16 autocast only where the device multiplies bf16 natively."""
from __future__ import annotations

import pytest
import torch

from stages.lib.precision import autocast, native_bf16

CPU_BF16 = torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()


def test_cpu_follows_its_instruction_set(monkeypatch):
    monkeypatch.delenv("ENVDREAM_PRECISION", raising=False)
    assert native_bf16("cpu") == CPU_BF16
    layer = torch.nn.Linear(8, 4)
    with autocast("cpu"):
        out = layer(torch.randn(3, 8))
    assert out.dtype == (torch.bfloat16 if CPU_BF16 else torch.float32)


def test_fp32_can_be_forced(monkeypatch):
    monkeypatch.setenv("ENVDREAM_PRECISION", "fp32")
    assert not native_bf16("cpu")
    with autocast("cpu"):
        assert not torch.is_autocast_enabled("cpu")
        assert torch.nn.Linear(8, 4)(torch.randn(3, 8)).dtype == torch.float32


@pytest.mark.skipif(not CPU_BF16, reason="this CPU has no native bf16 (AVX512-BF16 or AMX): fp32 is kept")
def test_bf16_training_step_matches_fp32_closely(monkeypatch):
    # The same seeded regression trained 200 steps in each precision: bf16 products must not
    # change where training ends up, only how fast it gets there.
    monkeypatch.delenv("ENVDREAM_PRECISION", raising=False)
    x = torch.randn(512, 64, generator=torch.Generator().manual_seed(0))
    y = torch.sin(x @ torch.randn(64, 1, generator=torch.Generator().manual_seed(1)))
    finals = {}
    for forced in (False, True):
        if forced:
            monkeypatch.setenv("ENVDREAM_PRECISION", "fp32")
        torch.manual_seed(2)
        net = torch.nn.Sequential(torch.nn.Linear(64, 128), torch.nn.Tanh(), torch.nn.Linear(128, 1))
        opt = torch.optim.Adam(net.parameters(), lr=3e-3)
        losses = []
        for _ in range(200):
            with autocast("cpu"):
                loss = torch.nn.functional.mse_loss(net(x).float(), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        assert losses[-1] < 0.2 * losses[0]
        finals[forced] = losses[-1]
    assert finals[False] == pytest.approx(finals[True], rel=0.25, abs=0.01)
