"""Small stand-ins for the dreamer's tests: a synthetic dataset of textured panoramas, frozen
CLIP-like encoder and speaker checkpoints with random weights, and a perspective-view cutter.

Each synthetic house has its own texture (wall, floor and ceiling colours and a wall stripe
frequency); each viewpoint its own structure (where the floor line bends, where door frames
stand). So texture is a property of the house and structure one of the viewpoint, which is
what the dreamer must learn to pull apart.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

WORDS = ["walk", "past", "the", "table", "and", "turn", "left", "right", "stop", "at", "door", "go", "into", "room", "."]


def texture_of(house: int) -> dict:
    rng = np.random.default_rng([7, house])
    return {"wall": rng.integers(40, 230, 3), "floor": rng.integers(20, 200, 3),
            "ceiling": rng.integers(150, 255, 3), "stripes": int(rng.integers(3, 12))}


def render_pano(house: int, vp: int, size: tuple[int, int] = (64, 128)) -> np.ndarray:
    """uint8 RGB [H,W,3]: the house's texture on the viewpoint's structure."""
    h, w = size
    tex = texture_of(house)
    rng = np.random.default_rng([11, house, vp])
    phase, amp = rng.uniform(0, 2 * math.pi), rng.uniform(0.05, 0.15)
    theta = np.linspace(0, 2 * math.pi, w, endpoint=False)
    floor_line = (0.7 + amp * np.cos(2 * (theta - phase))) * h
    ceil_line = (0.3 - amp * np.cos(2 * (theta - phase))) * h
    rows = np.arange(h)[:, None]
    img = np.empty((h, w, 3), np.float32)
    wall = tex["wall"] * (0.85 + 0.15 * np.sign(np.sin(tex["stripes"] * theta)))[:, None]
    img[:] = wall[None]
    img[rows >= floor_line[None]] = tex["floor"]
    img[rows < ceil_line[None]] = tex["ceiling"]
    for centre in rng.uniform(0, w, 2):
        x0 = int(centre) % w
        cols = np.arange(x0, x0 + w // 16) % w
        img[int(0.35 * h) : int(0.72 * h), cols] = 0.3 * tex["wall"]
    return np.clip(img, 0, 255).astype(np.uint8)


def grid_entries(n: int, spacing: float = 2.0) -> list[dict]:
    """A line of n viewpoints, neighbours unobstructed, as a connectivity list."""
    entries = []
    for i in range(n):
        pose = [1.0, 0, 0, i * spacing, 0, 1.0, 0, 0.0, 0, 0, 1.0, 1.5, 0, 0, 0, 1.0]
        entries.append({
            "image_id": f"vp{i:02d}", "pose": pose, "included": True,
            "visible": [abs(i - j) == 1 for j in range(n)], "unobstructed": [abs(i - j) == 1 for j in range(n)],
            "height": 1.5,
        })
    return entries


def house_record(scan: str, split: str, entries: list[dict], mid: int, size: tuple[int, int]) -> dict:
    """A schema-valid houses/<scan>.json: two rooms along the line, no objects."""
    rooms = [{"id": r, "type": t, "bbox": [0.0, 0.0, 1.0, 1.0], "polygon": [[0, 0], [1, 0], [1, 1]]}
             for r, t in ((0, "kitchen"), (1, "bedroom"))]
    viewpoints = [{"id": e["image_id"], "room": int(i > mid), "doorway": -1,
                   "position": [e["pose"][3], e["pose"][7], e["pose"][11]], "views": [[] for _ in range(36)]}
                  for i, e in enumerate(entries)]
    return {"scan": scan, "split": split, "source": "synthetic", "seed": 0, "ceiling_height": 2.5,
            "camera_height": 1.5, "rooms": rooms, "doors": [], "objects": [], "viewpoints": viewpoints,
            "pano": {"width": size[1], "height": size[0]}}


def make_dataset(root: Path, houses: int = 3, vps: int = 7, size: tuple[int, int] = (64, 128),
                 heldout: int = 0) -> Path:
    """houses/, connectivity/, panos/, rooms/ and annotations/R2R_source.json of synthetic houses.

    Rooms: viewpoints 0-2 and 4-6 of the line, viewpoint 3 the key node between them.
    """
    episodes = []
    for h in range(houses + heldout):
        scan = f"house{h}"
        entries = grid_entries(vps)
        ids = [e["image_id"] for e in entries]
        (root / "connectivity").mkdir(parents=True, exist_ok=True)
        (root / "connectivity" / f"{scan}_connectivity.json").write_text(json.dumps(entries))
        split = "train" if h < houses else "heldout"
        mid = vps // 2
        rooms = [ids[:mid], ids[mid + 1 :]]
        (root / "houses").mkdir(exist_ok=True)
        (root / "houses" / f"{scan}.json").write_text(json.dumps(house_record(scan, split, entries, mid, size)))
        (root / "rooms").mkdir(exist_ok=True)
        (root / "rooms" / f"{scan}.json").write_text(json.dumps({
            "scan": scan, "betweenness": {vp: float(i == mid) for i, vp in enumerate(ids)},
            "key_nodes": [ids[mid]], "rooms": rooms, "key_node_fraction": 0.1}))
        out = root / "panos" / scan
        out.mkdir(parents=True, exist_ok=True)
        for i, vp in enumerate(ids):
            cv2.imwrite(str(out / f"{vp}.rgb.jpg"), render_pano(h, i, size)[:, :, ::-1])
            depth = np.full(size, 1000 + 100 * i, np.uint16)
            cv2.imwrite(str(out / f"{vp}.depth.png"), depth)
            cv2.imwrite(str(out / f"{vp}.sem.png"), (np.arange(size[0])[:, None] * np.ones(size[1]) // 16).astype(np.uint16))
        episodes.append({"path_id": h, "scan": scan, "path": ids[:4], "heading": 0.0, "distance": 6.0,
                         "instructions": ["walk past the table and turn left .", "go into the room and stop at the door ."]})
    (root / "annotations").mkdir(exist_ok=True)
    (root / "annotations" / "R2R_source.json").write_text(json.dumps(episodes))
    return root


def pano_to_views(panos: torch.Tensor, size=(24, 32)) -> torch.Tensor:
    """[B,C,H,W] -> [B,36,C,h,w] pinhole views (60 deg vertical FOV), differentiable."""
    h, w = size
    b = panos.shape[0]
    f = (h / 2) / math.tan(math.radians(30))
    ys, xs = torch.meshgrid(torch.arange(h) - (h - 1) / 2, torch.arange(w) - (w - 1) / 2, indexing="ij")
    rays = torch.stack([xs / f, torch.ones_like(xs), -ys / f], -1)  # x right, y forward, z up
    grids = []
    for ix in range(36):
        head, elev = (ix % 12) * math.pi / 6, (ix // 12 - 1) * math.pi / 6
        ce, se, ch, sh = math.cos(elev), math.sin(elev), math.cos(head), math.sin(head)
        x, y, z = rays[..., 0], rays[..., 1] * ce - rays[..., 2] * se, rays[..., 1] * se + rays[..., 2] * ce
        x, y = x * ch + y * sh, -x * sh + y * ch
        lon, lat = torch.atan2(x, y), torch.atan2(z, torch.hypot(x, y))
        grids.append(torch.stack([lon / math.pi, -lat / (math.pi / 2)], -1))
    grid = torch.stack(grids).to(panos)  # [36,h,w,2]
    rep = panos[:, None].expand(b, 36, *panos.shape[1:]).flatten(0, 1)
    views = F.grid_sample(rep, grid.repeat(b, 1, 1, 1), mode="bilinear", padding_mode="border", align_corners=False)
    return views.view(b, 36, panos.shape[1], h, w)


def write_frozen_checkpoints(root: Path, seed: int = 0) -> None:
    """checkpoints/clip.pt and speaker.pt with random weights, in the real formats."""
    from stages.clip.model import ClipLike, ClipModelConfig
    from stages.clip.model import checkpoint_dict as clip_ckpt
    from stages.speaker.model import Speaker, SpeakerModelConfig
    from stages.speaker.model import checkpoint_dict as speaker_ckpt
    from stages.lib.text import Tokenizer

    torch.manual_seed(seed)
    tok = Tokenizer.build([" ".join(WORDS)])
    clip = ClipLike(ClipModelConfig(image_h=24, image_w=32, widths=(16, 32), embed_dim=32,
                                    vocab_size=len(tok), text_width=32, text_layers=1, text_heads=2), tok)
    speaker = Speaker(SpeakerModelConfig(feat_dim=32, vocab_size=len(tok), word_dim=16, hidden=32, dropout=0.0), tok)
    (root / "checkpoints").mkdir(parents=True, exist_ok=True)
    torch.save(clip_ckpt(clip, 0), root / "checkpoints" / "clip.pt")
    torch.save(speaker_ckpt(speaker, 0), root / "checkpoints" / "speaker.pt")
