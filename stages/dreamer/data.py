"""What the dreamer reads from the dataset: houses, their panoramas, rooms and seed episodes."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from schemas.connectivity import ConnectivityEntry
from schemas.errors import DataError
from schemas.layout import Dataset


def read_pano(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """[H,W,3] uint8 RGB, resized (area filter) to ``size`` = (H, W) when given."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise DataError(path, "-", None, "unreadable image")
    if size is not None and img.shape[:2] != tuple(size):
        img = cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img[:, :, ::-1])


def read_classes(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """A 16-bit semantic class map [H,W] (``panos/<scan>/<vp>.sem.png``), resized (nearest) to
    ``size`` = (H, W) when given."""
    sem = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if sem is None or sem.ndim != 2:
        raise DataError(path, "-", None, "unreadable or not a one-channel class map")
    if size is not None and sem.shape != tuple(size):
        sem = cv2.resize(sem, (size[1], size[0]), interpolation=cv2.INTER_NEAREST)
    return sem


def to_tensor(images: list[np.ndarray], device="cpu", classes: list[np.ndarray] | None = None) -> torch.Tensor:
    """uint8 [H,W,3] images -> float [B,3,H,W] in [0,1]; with ``classes`` (their class maps)
    [B,4,H,W], the class ids as a fourth channel (what a class-aware dreamer reads)."""
    batch = torch.from_numpy(np.stack(images)).to(device).permute(0, 3, 1, 2).float().div_(255)
    if classes is None:
        return batch
    ids = torch.from_numpy(np.stack(classes).astype(np.float32)).to(device)
    return torch.cat([batch, ids[:, None]], dim=1)


def load_panos(ds: Dataset, scan: str, vps: list[str], size: tuple[int, int] | None, device="cpu",
               classes: bool = False) -> torch.Tensor:
    """The panoramas of ``vps`` as one tensor at ``size`` (each its own size when None), with
    their class maps as a fourth channel when ``classes``."""
    images = [read_pano(ds.pano_path(scan, vp), size) for vp in vps]
    if not classes:
        return to_tensor(images, device)
    maps = [read_classes(ds.pano_path(scan, vp, "sem"), img.shape[:2]) for vp, img in zip(vps, images)]
    return to_tensor(images, device, maps)


def to_uint8(images: torch.Tensor) -> np.ndarray:
    """float [B,3,H,W] in [0,1] -> uint8 [B,H,W,3]."""
    return (images.detach().float().clamp(0, 1) * 255).round().byte().permute(0, 2, 3, 1).cpu().numpy()


@dataclass
class House:
    scan: str
    entries: list[ConnectivityEntry]
    rooms: list[list[str]] = field(default_factory=list)
    key_nodes: list[str] = field(default_factory=list)

    @property
    def viewpoints(self) -> list[str]:
        """The included viewpoints, in connectivity order."""
        return [e.image_id for e in self.entries if e.included]

    @property
    def positions(self) -> dict[str, tuple[float, float, float]]:
        return {e.image_id: e.position for e in self.entries}


def load_house(root: Path, scan: str, with_rooms: bool = True) -> House:
    """A house's connectivity and (``with_rooms``) its partition, both validated on read."""
    ds = Dataset(root)
    entries = ds.connectivity(scan)
    house = House(scan, entries)
    if with_rooms:
        rooms = ds.rooms(scan)
        house.rooms, house.key_nodes = rooms.rooms, rooms.key_nodes
        known = {e.image_id for e in entries}
        for vp in [v for r in house.rooms for v in r] + house.key_nodes:
            if vp not in known:
                raise DataError(ds.rooms_path(scan), scan, "rooms", f"viewpoint {vp!r} is not in the connectivity file")
    return house
