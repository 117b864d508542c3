"""The 36 discrete perspective views of docs/design.md, sampled from equirectangular panoramas.

View ``ix = 12 * e + h`` looks at heading ``h * 30 deg`` and elevation ``(e - 1) * 30 deg``
(views 0-11 look down), 4:3 aspect, vertical FOV 60 deg. Headings are world headings
(atan2(dx, dy), clockwise from +y seen from above); the panorama convention is the one in
``stages.world.render`` (centre column = heading 0, top row looks up).

``pano_to_views`` is one ``grid_sample`` over a cached sampling grid, so it is batched,
differentiable with respect to the panoramas, and runs on the panoramas' device.
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from schemas.views import N_VIEWS, VIEW_ELEVATION, VIEW_HEADING

VFOV_DEG = 60.0


def view_rays(size: tuple[int, int], vfov_deg: float = VFOV_DEG) -> np.ndarray:
    """World-frame unit ray directions (36, h, w, 3) of the 36 pinhole views of size (h, w).

    Pixel centres; image x runs to the camera's right and image y downwards.
    """
    h, w = size
    f = (h / 2) / math.tan(math.radians(vfov_deg) / 2)
    xs = (np.arange(w) + 0.5 - w / 2) / f
    ys = (np.arange(h) + 0.5 - h / 2) / f
    x, y = np.meshgrid(xs, ys)  # (h, w)
    heading, elev = VIEW_HEADING, VIEW_ELEVATION
    ch, sh, ce, se = np.cos(heading), np.sin(heading), np.cos(elev), np.sin(elev)
    forward = np.stack([sh * ce, ch * ce, se], -1)  # (36, 3)
    right = np.stack([ch, -sh, np.zeros_like(ch)], -1)
    up = np.stack([-sh * se, -ch * se, ce], -1)
    d = forward[:, None, None] + x[None, ..., None] * right[:, None, None] - y[None, ..., None] * up[:, None, None]
    return (d / np.linalg.norm(d, axis=-1, keepdims=True)).astype(np.float32)


def directions_to_pano_grid(d: np.ndarray, pano_width: int) -> np.ndarray:
    """grid_sample coordinates (..., 2) in a panorama padded by one wrap-around column a side."""
    heading = np.arctan2(d[..., 0], d[..., 1])
    elevation = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
    # column (float, pixel units) in the unpadded panorama, then shifted by the padding
    u = (heading / (2 * np.pi) + 0.5) * pano_width + 1.0
    gx = 2.0 * u / (pano_width + 2) - 1.0
    gy = -elevation / (np.pi / 2)
    return np.stack([gx, gy], -1).astype(np.float32)


_GRIDS: dict[tuple, torch.Tensor] = {}


def _grid(pano_w: int, size: tuple[int, int], device, dtype) -> torch.Tensor:
    key = (pano_w, size, str(device), dtype)
    grid = _GRIDS.get(key)
    if grid is None:
        g = directions_to_pano_grid(view_rays(size), pano_w)  # (36, h, w, 2)
        # A grid first made under inference mode (a model's evaluation) would be an inference
        # tensor, which a later training step cannot save for backward: make it a normal one.
        with torch.inference_mode(False):
            grid = torch.from_numpy(g.reshape(1, N_VIEWS * size[0], size[1], 2)).to(device=device, dtype=dtype)
        _GRIDS[key] = grid
    return grid


def pano_to_views(panos: torch.Tensor, size: tuple[int, int] = (48, 64), mode: str = "bilinear",
                  views: list[int] | None = None) -> torch.Tensor:
    """The 36 views (B, 36, C, h, w) of panoramas (B, C, H, W), or only ``views`` (B, len(views), ...).

    ``mode="nearest"`` for label maps (classes, instances), bilinear for images. A view's pixels
    are the same whether it is sampled alone or with the others.
    """
    if panos.ndim != 4:
        raise ValueError(f"panos must be (B, C, H, W), got {tuple(panos.shape)}")
    b, c, _, w = panos.shape
    h_out, w_out = size
    padded = torch.cat([panos[..., -1:], panos, panos[..., :1]], dim=-1)  # heading wraps round
    dtype = panos.dtype if panos.is_floating_point() else torch.float32
    src = padded if panos.is_floating_point() else padded.to(dtype)
    grid = _grid(w, (h_out, w_out), panos.device, dtype)
    k = N_VIEWS
    if views is not None:
        k = len(views)
        grid = grid.view(N_VIEWS, h_out, w_out, 2)[list(views)].reshape(1, k * h_out, w_out, 2)
    out = F.grid_sample(src, grid.expand(b, -1, -1, -1), mode=mode, padding_mode="border", align_corners=False)
    out = out.view(b, c, k, h_out, w_out).permute(0, 2, 1, 3, 4)
    return out if panos.is_floating_point() else out.round().to(panos.dtype)


def visible_instances(inst_pano: np.ndarray, size: tuple[int, int] = (30, 40), min_pixels: int = 2) -> list[list[int]]:
    """Per view, the sorted instance ids (> 0) covering at least ``min_pixels`` of the view."""
    t = torch.from_numpy(inst_pano.astype(np.int32))[None, None]
    views = pano_to_views(t, size, mode="nearest")[0, :, 0].reshape(N_VIEWS, -1).numpy()
    out = []
    for v in views:
        ids, counts = np.unique(v, return_counts=True)
        out.append([int(i) for i, c in zip(ids, counts) if i > 0 and c >= min_pixels])
    return out
