"""Seed 002 (SSR, object-goal navigation) parts: the location-aware detection vectors and the
GCN over the prior knowledge graph (VALIDATION.md 3.5). The SSR policy that puts them together
(actor-critic over the six low-level actions) is not built yet.

* ``location_vectors``: per node of the knowledge graph, [t, x, y, b, CS] from the current view's
  detections (SSR s3.3): t = 1 when an object of the node's class is detected, x, y the centre
  and b the area of the largest such detection (0 when none), CS the cosine similarity of the
  node's label embedding and the target's. Room nodes are never detected (t = 0).
* ``GCN``: eq. 2, H' = ReLU(A-bar H W) for the hidden layers, the last layer one value per node,
  A-bar = D^-1/2 (A + I) D^-1/2 (``stages.validate.knowledge``).
"""
from __future__ import annotations

import torch
from torch import nn


def location_vectors(obj_class: torch.Tensor, obj_geom: torch.Tensor, node_class: torch.Tensor,
                     cs: torch.Tensor) -> torch.Tensor:
    """(A, V, 5) vectors of one view's detections: ``obj_class`` (A, 8) mpcat40 index or -1,
    largest first (``stages.validate.views``), ``obj_geom`` (A, 8, 6) area, cx, cy, w, h,
    distance; ``node_class`` (V,) the nodes' class, -1 for rooms; ``cs`` (A, V)."""
    match = (obj_class[:, None, :] == node_class[None, :, None]) & (node_class >= 0)[None, :, None]  # (A, V, 8)
    seen = match.any(dim=2)
    first = match.float().argmax(dim=2)                                                       # the largest
    g = obj_geom.gather(1, first[..., None].expand(-1, -1, obj_geom.shape[-1]))              # (A, V, 6)
    t = seen.float()
    return torch.stack([t, g[..., 1] * t, g[..., 2] * t, g[..., 0] * t, cs], dim=-1)


class GCN(nn.Module):
    """Graph convolutions over a fixed normalised adjacency ``a_norm`` (V, V): ``dims`` =
    (input, hidden..., 1) as SSR's 192-64-64-1; the output is one value per node, (B, V)."""

    def __init__(self, a_norm: torch.Tensor, dims: tuple[int, ...] = (192, 64, 64, 1)):
        super().__init__()
        self.register_buffer("a_norm", a_norm.float(), persistent=False)
        self.layers = nn.ModuleList(nn.Linear(i, o, bias=False) for i, o in zip(dims[:-1], dims[1:]))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        for k, layer in enumerate(self.layers):
            h = self.a_norm @ layer(h)
            if k < len(self.layers) - 1:
                h = torch.relu(h)
        return h.squeeze(-1)
