"""A small dataset on disk, as the earlier stages would leave it, for the export and QA tests.

Three houses: ``srcA`` (train, with a textured mesh), ``srcB`` (held out) and ``gen-0000``
(generated from srcA's layout). Each is one 6 m x 4 m box room seen from a 3 x 2 grid of
viewpoints 2 m apart, plus one viewpoint that is not included; panoramas are noise with a
depth map of the box (so that back-projection lands on the walls), in the world stage's
equirectangular convention.
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import cv2
import numpy as np

GRID = [(x, y) for y in (1.0, 3.0) for x in (1.0, 3.0, 5.0)]
ROOM = (0.0, 0.0, 0.0, 6.0, 4.0, 2.6)  # x0, y0, z0, x1, y1, z1
CAMERA_Z = 1.5
PANO_W, PANO_H = 128, 64
SCANS = {"srcA": "train", "srcB": "heldout", "gen-0000": "generated"}


def vp_id(scan: str, k: int) -> str:
    return f"{scan.replace('-', '')}v{k:02d}"


def connectivity(scan: str) -> list[dict]:
    pts = [(x, y, CAMERA_Z) for x, y in GRID] + [(5.5, 3.5, CAMERA_Z)]
    n = len(pts)
    unob = [[False] * n for _ in range(n)]
    for i in range(len(GRID)):
        for j in range(len(GRID)):
            d = math.dist(pts[i], pts[j])
            if i != j and d < 2.01:
                unob[i][j] = True
    unob[5][6] = unob[6][5] = True  # the excluded viewpoint is unobstructed but not included
    out = []
    for k, p in enumerate(pts):
        pose = [1.0, 0, 0, p[0], 0, 1.0, 0, p[1], 0, 0, 1.0, p[2], 0, 0, 0, 1.0]
        out.append({"image_id": vp_id(scan, k), "pose": pose, "included": k < len(GRID),
                    "visible": unob[k], "unobstructed": unob[k], "height": CAMERA_Z})
    return out


def box_depth(p: tuple[float, float, float], w: int, h: int) -> np.ndarray:
    """Distance along each equirectangular ray from p to the room's box, metres."""
    from stages.world.render import equirect_directions

    d = equirect_directions(w, h).astype(np.float64)
    lo, hi = np.array(ROOM[:3]), np.array(ROOM[3:])
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (hi - p) / d, np.where(d < 0, (lo - p) / d, np.inf))
    return t.min(axis=-1)


def pano_images(rng: np.random.Generator, p) -> tuple[bytes, bytes]:
    # Smooth colours (not white noise) so that JPEG views keep some structure.
    small = rng.integers(0, 256, size=(8, 16, 3), dtype=np.uint8)
    rgb = cv2.resize(small, (PANO_W, PANO_H), interpolation=cv2.INTER_LINEAR)
    depth = np.round(box_depth(p, PANO_W, PANO_H) * 1000).astype(np.uint16)
    ok1, jpg = cv2.imencode(".jpg", rgb[:, :, ::-1])
    ok2, png = cv2.imencode(".png", depth)
    assert ok1 and ok2
    return jpg.tobytes(), png.tobytes()


def shortest_episodes(scan: str, start_id: int, instructions: int, rng) -> list[dict]:
    from stages.lib.graphlib import Graph

    g = Graph.from_connectivity(connectivity(scan))
    pairs = [(0, 5), (2, 3), (0, 2), (3, 1)]
    out = []
    for k, (a, b) in enumerate(pairs):
        path = g.shortest_path(g.ids[a], g.ids[b])
        words = ["walk", "past", "the", "sofa", "and", "stop", "by", "the", "table", "near", "the", "door"]
        texts = [" ".join(rng.choice(words, size=rng.integers(6, 12))) + "." for _ in range(instructions)]
        out.append({"path_id": start_id + k, "scan": scan, "path": path, "heading": round(float(rng.uniform(0, 6.28)), 6),
                    "distance": round(g.path_length(path), 6), "instructions": texts})
    return out


def house_record(scan: str, split: str) -> dict:
    vps = [{"id": vp_id(scan, k), "room": 0 if x < 3.5 else 1, "doorway": -1, "position": [x, y, CAMERA_Z],
            "views": [[] for _ in range(36)]} for k, (x, y) in enumerate(GRID + [(5.5, 3.5)])]
    x0, y0, z0, x1, y1, z1 = ROOM
    rooms = [{"id": k, "type": kind, "bbox": [a, y0, b, y1], "polygon": [[a, y0], [b, y0], [b, y1], [a, y1]]}
             for k, (kind, a, b) in enumerate([("kitchen", x0, 3.5), ("bedroom", 3.5, x1)])]
    rec = {"scan": scan, "split": split, "source": "fixture", "seed": 0, "ceiling_height": z1 - z0,
           "camera_height": CAMERA_Z - z0, "rooms": rooms, "doors": [], "objects": [], "viewpoints": vps,
           "pano": {"width": PANO_W, "height": PANO_H}}
    if split == "generated":
        rec["dream"] = {"house_a": "srcA", "house_b": "srcB", "checkpoint_step": 1,
                        "room_mapping": [{"room": 0, "source_room": 1, "source_viewpoint": vp_id("srcB", 4)}],
                        "key_node_mapping": [], "vp_mapping": {vp_id(scan, k): vp_id("srcA", k) for k in range(7)}}
    return rec


def rooms_record(scan: str) -> dict:
    """A valid partition (schemas/rooms.py) that puts one viewpoint, (5, 1), with the wrong room."""
    ids = [vp_id(scan, k) for k in range(len(GRID))]
    return {"scan": scan, "betweenness": {vp: 0.1 * k for k, vp in enumerate(ids)}, "key_nodes": [ids[5]],
            "rooms": [[ids[0], ids[1], ids[2], ids[3]], [ids[4]]], "key_node_fraction": 0.1}


def box_glb() -> bytes:
    import trimesh
    from PIL import Image

    lo, hi = np.array(ROOM[:3]), np.array(ROOM[3:])
    box = trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))
    tex = Image.fromarray(np.random.default_rng(0).integers(0, 255, (16, 16, 3), dtype=np.uint8))
    uv = (box.vertices[:, :2] - lo[:2]) / (hi - lo)[:2]
    box.visual = trimesh.visual.TextureVisuals(uv=uv, material=trimesh.visual.material.SimpleMaterial(image=tex, name="walls"))
    scene = trimesh.Scene()
    scene.add_geometry(box, geom_name="walls", node_name="walls")
    buf = io.BytesIO()
    scene.export(buf, file_type="glb")
    return buf.getvalue()


def clip_checkpoint(path: Path) -> None:
    import torch

    from stages.clip.model import ClipLike, ClipModelConfig, checkpoint_dict
    from stages.lib.text import Tokenizer

    tok = Tokenizer.build(["a kitchen with a table", "walk past the sofa"])
    torch.manual_seed(0)
    cfg = ClipModelConfig(image_h=24, image_w=32, widths=(8, 16), embed_dim=16, vocab_size=len(tok),
                          text_width=16, text_layers=1, text_heads=2, max_text_len=16)
    torch.save(checkpoint_dict(ClipLike(cfg, tok), step=1), path)


def make_dataset(root: Path, instructions: int = 2) -> Path:
    root = Path(root)
    rng = np.random.default_rng(0)
    for d in ("connectivity", "houses", "rooms", "annotations/generated", "meshes", "checkpoints"):
        (root / d).mkdir(parents=True, exist_ok=True)
    source = []
    for h, (scan, split) in enumerate(SCANS.items()):
        conn = connectivity(scan)
        (root / "connectivity" / f"{scan}_connectivity.json").write_text(json.dumps(conn))
        (root / "houses" / f"{scan}.json").write_text(json.dumps(house_record(scan, split)))
        (root / "rooms" / f"{scan}.json").write_text(json.dumps(rooms_record(scan)))
        pano_dir = root / "panos" / scan
        pano_dir.mkdir(parents=True, exist_ok=True)
        for e in conn:
            jpg, png = pano_images(rng, tuple(e["pose"][i] for i in (3, 7, 11)))
            (pano_dir / f"{e['image_id']}.rgb.jpg").write_bytes(jpg)
            (pano_dir / f"{e['image_id']}.depth.png").write_bytes(png)
        eps = shortest_episodes(scan, 100_000 * h, instructions, rng)
        if split == "generated":
            (root / "annotations/generated" / f"{scan}.json").write_text(json.dumps(eps))
            (root / "annotations/R2R_generated.json").write_text(json.dumps(eps))
        else:
            source += eps
    (root / "annotations/R2R_source.json").write_text(json.dumps(source))
    (root / "meshes/srcA.glb").write_bytes(box_glb())
    clip_checkpoint(root / "checkpoints/clip.pt")
    return root


def config(**sections):
    """The pipeline config with overrides per section, e.g. config(export={"shard_episodes": 3})."""
    from pipeline.config import config_from_dict

    return config_from_dict({"profile": "test", "seed": 0, "device": "cpu", **sections})


def run_stages(root: Path, stages: list[str], **sections) -> None:
    from pipeline.config import RunOptions
    from pipeline.runner import run_pipeline

    sections.setdefault("export", {"shard_episodes": 3})
    run_pipeline(config(**sections), root, stages, RunOptions(workers=1, progress=False), echo=lambda line: None)


def exported_dataset(root: Path) -> Path:
    """The fixture dataset after the features, export and qa stages."""
    make_dataset(root)
    run_stages(root, ["features", "export", "qa"])
    return root


def dreamt_dataset(root: Path) -> Path:
    """Two procedural houses (rendered at 128 x 64, with their meshes) and one house dreamt from
    them, exported. The dreamer is untrained, so the dreamt RGB is noise, but the generated house
    is what the pipeline makes of it: A's graph, rooms and depth, and no mesh."""
    import torch

    from stages.dreamer.model import Dreamer, DreamerNetConfig, checkpoint_dict

    root = Path(root)
    run_stages(root, ["world", "partition"], world={
        "num_train_houses": 2, "num_heldout_houses": 0, "min_rooms": 4, "max_rooms": 5,
        "pano_width": 128, "pano_height": 64, "episodes_per_house": 4})
    torch.manual_seed(0)
    net = DreamerNetConfig(channels=(8, 16, 16), tex_branch=(8, 8, 16), tex_channels=16, tex_dim=8,
                           disc_channels=(8, 8, 16))
    (root / "checkpoints").mkdir(exist_ok=True)
    torch.save(checkpoint_dict(Dreamer(net), step=0, resolution=[32, 64]), root / "checkpoints" / "dreamer.pt")
    run_stages(root, ["dream", "export"], dream={"num_houses": 1}, export={"shard_episodes": 1000})
    return root
