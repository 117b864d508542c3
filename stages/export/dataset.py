"""A PyTorch IterableDataset over the MCAP episode shards, for trainers.

Shards are dealt to DataLoader workers (and, with ``rank``/``world_size``, to processes):
each reader gets whole shards when there are enough to go round, otherwise every reader reads
all shards and keeps every n-th episode. Shuffling is two-level: the shard order is shuffled
per epoch, and each reader interleaves several of its shards into a shuffle buffer.
Everything derives from ``seed`` and the epoch (``set_epoch``), so an epoch replays exactly.
"""
from __future__ import annotations

import json
import random
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from schemas.layout import Dataset
from stages.export.mcap_shards import read_shard


def shard_files(source: str | Path | list) -> list[Path]:
    """The shards of a dataset directory (from shards/index.json), a shards/ directory, or a list."""
    if isinstance(source, (list, tuple)):
        return [Path(p) for p in source]
    source = Path(source)
    ds = Dataset(source)
    shards = ds.shards_dir if ds.shards_dir.is_dir() else source
    index = shards / ds.shard_index_path.name  # index.json, in a dataset's shards/ or the folder given
    if index.is_file():
        return [shards / s["file"] for s in json.loads(index.read_text())["shards"]]
    return sorted(shards.glob("episodes-*.mcap"))


class McapEpisodes(IterableDataset):
    """Episodes as dicts: the /episode fields plus per-step arrays.

    ``poses`` (T, 4, 4) float32, ``headings``/``elevations`` (T,) float32, ``view_index`` (T,)
    int64, ``viewpoints`` (T,) list, and ``images``: (T, h, w, 3) uint8 with ``decode_images``,
    else a list of JPEG bytes. Use a collate function that pads or keeps lists: paths differ in
    length.
    """

    def __init__(self, source, shuffle: bool = True, seed: int = 0, buffer_size: int = 256,
                 interleave: int = 4, decode_images: bool = True, splits: set[str] | None = None,
                 rank: int = 0, world_size: int = 1):
        self.paths = shard_files(source)
        self.shuffle = shuffle
        self.seed = seed
        self.buffer_size = max(1, buffer_size)
        self.interleave = max(1, interleave)
        self.decode_images = decode_images
        self.splits = set(splits) if splits is not None else None
        self.rank, self.world_size = rank, world_size
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def _reader(self) -> tuple[int, int]:
        info = get_worker_info()
        wid, nw = (info.id, info.num_workers) if info is not None else (0, 1)
        return self.rank * nw + wid, self.world_size * nw

    def assignment(self) -> tuple[list[Path], int, int]:
        """(this reader's shards, episode stride, episode offset)."""
        reader, readers = self._reader()
        order = list(self.paths)
        if self.shuffle:
            random.Random(f"{self.seed}/{self.epoch}").shuffle(order)
        if len(order) >= readers:
            return order[reader::readers], 1, 0
        return order, readers, reader

    def __iter__(self) -> Iterator[dict]:
        shards, stride, offset = self.assignment()
        reader, _ = self._reader()
        rng = random.Random(f"{self.seed}/{self.epoch}/{reader}")
        stream = self._interleaved(shards)
        if stride > 1:
            stream = (ep for k, ep in enumerate(stream) if k % stride == offset)
        if not self.shuffle:
            yield from stream
            return
        buffer: list[dict] = []
        for ep in stream:
            if len(buffer) < self.buffer_size:
                buffer.append(ep)
                continue
            k = rng.randrange(len(buffer))
            buffer[k], ep = ep, buffer[k]
            yield ep
        rng.shuffle(buffer)
        yield from buffer

    def _interleaved(self, shards: list[Path]) -> Iterator[dict]:
        """Round-robin over up to ``interleave`` open shards, opening the next as one ends."""
        pending = list(shards)
        open_: list[Iterator[dict]] = []
        while pending or open_:
            while pending and len(open_) < self.interleave:
                open_.append(read_shard(pending.pop(0), decode_images=self.decode_images))
            for it in list(open_):
                ep = next(it, None)
                if ep is None:
                    open_.remove(it)
                elif self.splits is None or ep["split"] in self.splits:
                    yield self._arrays(ep)

    def _arrays(self, ep: dict) -> dict:
        steps = ep.pop("steps")
        out = dict(ep)
        out["viewpoints"] = [s["viewpoint"] for s in steps]
        out["poses"] = np.asarray([s["pose"] for s in steps], dtype=np.float32).reshape(-1, 4, 4)
        out["headings"] = np.asarray([s["heading"] for s in steps], dtype=np.float32)
        out["elevations"] = np.asarray([s["elevation"] for s in steps], dtype=np.float32)
        out["view_index"] = np.asarray([s["view_index"] for s in steps], dtype=np.int64)
        if self.decode_images:
            out["images"] = np.stack(ep["images"])
        return out


def collate_lists(batch: list[dict]) -> dict:
    """Batch of episodes as lists per key (images as tensors per episode)."""
    out: dict = {k: [ep[k] for ep in batch] for k in batch[0]}
    if isinstance(out.get("images", [None])[0], np.ndarray):
        out["images"] = [torch.from_numpy(x) for x in out["images"]]
    return out
