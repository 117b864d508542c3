"""Layers for the models the pipeline trains."""
from __future__ import annotations

import torch
from torch import nn


class Dropout(nn.Module):
    """``nn.Dropout`` with the mask drawn by ``rand_like``: the same distribution, the same
    scaling by 1 / (1 - p), and the global generator (so seeded runs repeat).

    Why not ``nn.Dropout``: on the CPU its ``bernoulli_`` draws the mask two to three times
    slower (2 cores: 21.8 ms against 8.7 ms for the speaker's [64, 7, 36, 132] panorama
    features); 400 speaker steps took 99 s instead of 104 s. The validation agents
    keep ``nn.Dropout``: theirs acts on small hidden states, and their measured figures were
    drawn with its random stream.
    """

    def __init__(self, p: float = 0.5):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = p

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        # In place on the fresh uniform draw: one new tensor for the mask, not three.
        return x * torch.rand_like(x).ge_(self.p).mul_(1.0 / (1.0 - self.p))

    def extra_repr(self) -> str:
        return f"p={self.p}"
