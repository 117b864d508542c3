"""Export throughput: per-view features (viewpoints/s) and MCAP shards (episodes/s).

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


def run() -> list[dict]:
    device = "cuda" if torch.cuda.is_available() else "cpu"
    return _features(device) + _mcap()
