"""Export throughput: per-view features (viewpoints/s), MCAP shards (episodes/s) and a dreamt
house's lifted surface (viewpoints/s).

Run with ``python -m bench.run export``. Inputs are synthetic (random panoramas and views), so
the numbers measure the code, not a dataset.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

PANO = (512, 1024)  # height, width of the equirectangular panoramas
STEPS = 6  # R2R paths have 5-7 viewpoints


def _features(device: str) -> list[dict]:
    import cv2

    from stages.clip.model import ClipLike, ClipModelConfig
    from stages.features.stage import encode_viewpoints
    from stages.lib.text import Tokenizer

    torch.manual_seed(0)
    tok = Tokenizer.build(["a room"])
    model = ClipLike(ClipModelConfig(vocab_size=len(tok)), tok).to(device).eval()
    rng = np.random.default_rng(0)
    n = 64
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for k in range(n):
            small = rng.integers(0, 256, (32, 64, 3), dtype=np.uint8)
            img = cv2.resize(small, PANO[::-1], interpolation=cv2.INTER_LINEAR)
            path = Path(tmp) / f"v{k}.rgb.jpg"
            cv2.imwrite(str(path), img)
            paths.append(path)
        encode_viewpoints(model, paths[:8], 8, device)  # warm-up
        start = time.perf_counter()
        feats = encode_viewpoints(model, paths, 32, device)
        seconds = time.perf_counter() - start
    assert feats.shape == (n, 36, model.cfg.embed_dim)
    return [{"name": f"features: 36 views through the CLIP-like encoder ({device})", "value": n / seconds,
             "unit": "viewpoints/s", "target": None,
             "note": f"{n} JPEG panoramas {PANO[1]}x{PANO[0]} decoded, 36 views of 64x48, batches of 32 viewpoints"}]


def _mcap() -> list[dict]:
    from stages.export.dataset import McapEpisodes
    from stages.export.mcap_shards import Episode, Step, encode_jpeg, write_shard

    rng = np.random.default_rng(0)
    jpegs = [encode_jpeg(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8), 85) for _ in range(64)]
    pose = [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 1.5, 0, 0, 0, 1.0]
    n = 2000
    episodes = [Episode(e, "generated", "gen-0001", e, 0, "walk past the sofa and stop at the door. " * 3,
                        [f"v{s}" for s in range(STEPS)], 0.5, 10.0,
                        [Step(f"v{s}", pose, 0.1 * s, 0.0, 12 + s, jpegs[(e + s) % 64]) for s in range(STEPS)])
                for e in range(n)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "episodes-00000.mcap"
        start = time.perf_counter()
        write_shard(path, episodes)
        write_s = time.perf_counter() - start
        size = path.stat().st_size
        start = time.perf_counter()
        read = sum(1 for _ in McapEpisodes([path], shuffle=True, decode_images=True))
        read_s = time.perf_counter() - start
    assert read == n
    return [
        {"name": "MCAP write (zstd chunks, indexed)", "value": n / write_s, "unit": "episodes/s", "target": None,
         "note": f"{n} episodes of {STEPS} steps with 160x120 JPEG views; {size / n / 1024:.1f} KiB per episode"},
        {"name": "MCAP read through McapEpisodes (JPEG decoded)", "value": n / read_s, "unit": "episodes/s",
         "target": None, "note": "one worker, shuffle buffer 256"},
    ]


def _synthetic_house() -> list:
    """Depth panoramas (512 x 256) of viewpoints on a grid in a 12 x 8 m box with an inner wall, a
    doorway and furniture blocks: occlusion edges and flat runs like a house's."""
    import open3d as o3d
    import trimesh

    from stages.export.lift import View
    from stages.world.render import equirect_directions

    room = trimesh.creation.box((12.2, 8.2, 2.8), trimesh.transformations.translation_matrix((0, 0, 1.4)))
    room.invert()  # seen from inside; the floor at z = 0
    parts = [room]
    for size, centre in [((0.1, 3.0, 2.8), (1.0, -2.5, 1.4)), ((0.1, 3.0, 2.8), (1.0, 2.5, 1.4)),  # wall, doorway
                         ((2.0, 0.9, 0.45), (-3.5, 2.0, 0.22)), ((0.8, 0.8, 0.75), (3.5, -1.0, 0.38)),
                         ((0.5, 0.5, 1.8), (-5.2, -3.0, 0.9)), ((1.6, 2.0, 0.6), (4.0, 2.5, 0.3))]:
        parts.append(trimesh.creation.box(size, trimesh.transformations.translation_matrix(centre)))
    mesh = trimesh.util.concatenate(parts)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    dirs = equirect_directions(512, 256).reshape(-1, 3)
    views = []
    for x in (-5.0, -3.0, -1.0, 2.0, 3.5, 5.0):
        for y in (-3.0, -1.2, 0.4, 2.6):
            centre = np.array([x, y, 1.5])
            rays = np.concatenate([np.broadcast_to(centre, dirs.shape), dirs], 1).astype(np.float32)
            t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
            if np.isfinite(t).all() and t.min() > 0.3:  # not inside or against a block
                views.append(View(f"v{len(views)}", centre, t.reshape(256, 512).astype(np.float64)))
    return views


def _lift() -> list[dict]:
    from stages.export.lift import lift, lift_stride

    views = _synthetic_house()
    lift(views[:2])  # the kernels compile
    rows = []
    for width in (256, 0):
        stride = lift_stride(views[0].depth.shape, width)
        start = time.perf_counter()
        pieces = lift(views, stride)
        seconds = time.perf_counter() - start
        rows.append({"name": f"lift: a house's depth panoramas as one surface, lift_width {width}",
                     "value": len(views) / seconds, "unit": "viewpoints/s", "target": None,
                     "note": f"{len(views)} synthetic 512x256 depth panoramas in a furnished box house, every "
                             f"{stride} pixel(s); {sum(len(p.faces) for p in pieces):,} triangles"})
    return rows


def run() -> list[dict]:
    device = "cuda" if torch.cuda.is_available() else "cpu"
    return _features(device) + _mcap() + _lift()
