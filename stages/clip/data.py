"""Views of the source houses and what they show: the CLIP-like encoder's training pairs.

A view is one of the 36 perspective crops of a viewpoint's panorama (``pano_to_views``). Its
description comes from the house's ground truth: the room the viewpoint is in and the objects
seen in that view, phrased as a caption or as an instruction fragment, so that the text tower
learns the words the speaker and the instructions use.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from schemas.errors import DataError
from schemas.house import HouseFile
from schemas.layout import Dataset

MAX_OBJECTS = 3
"""Objects named in one description; views see many, a caption names the most visible few."""


# ---------------------------------------------------------------- houses


class HouseTruth:
    """The ground truth a description is made of: rooms, and the objects seen in each view.

    Objects are ranked by how much of the view they cover, measured on the instance panorama
    (``panos/<scan>/<vp>.inst.png``) when the house has one; the house file's per-view lists
    count a sliver of two pixels as seen, which would make captions name what no one can see.
    """

    def __init__(self, house: HouseFile, root: Path | None = None):
        self.root = root
        self.path = Dataset(root if root is not None else "").house_path(house.scan)  # relative without a root
        self.scan = house.scan
        self.room_type = {r.id: r.type for r in house.rooms}
        self.category = {o.id: o.category for o in house.objects}
        self.viewpoints = {v.id: v for v in house.viewpoints}
        self._ranked: dict[str, list[list[str]]] = {}

    def room_of(self, vp: str) -> str:
        room = self.viewpoints[vp].room
        if room not in self.room_type:
            raise DataError(self.path, vp, "room", f"room {room!r} is not in rooms")
        return self.room_type[room]

    def objects_seen(self, vp: str, ix: int) -> list[str]:
        """Spoken names of the objects in view ``ix``, the most visible first, without repeats."""
        if vp not in self._ranked:
            self._ranked[vp] = self._rank(vp)
        return self._ranked[vp][ix]

    def _rank(self, vp: str) -> list[list[str]]:
        from stages.world.catalog import spoken_name

        views = self.viewpoints[vp].views  # 36 of them: the house schema checked
        inst = None if self.root is None else Dataset(self.root).pano_path(self.scan, vp, "inst")
        areas = view_instance_areas(inst) if inst is not None and inst.exists() else None
        out = []
        for ix, ids in enumerate(views):
            for i in ids:
                if i not in self.category:
                    raise DataError(self.path, vp, f"views[{ix}]", f"object {i!r} is not in objects")
            if areas is not None:
                ranked = [i for i, frac in areas[ix] if frac >= MIN_AREA and i in self.category]
            else:
                ranked = list(ids)
            names: list[str] = []
            for i in ranked:
                name = spoken_name(self.category[i])
                if name not in names:
                    names.append(name)
            out.append(names)
        return out


MIN_AREA = 0.02
"""Share of a view an object must cover to be named in its description."""


def view_instance_areas(path: Path, size: tuple[int, int] = (24, 32)) -> list[list[tuple[int, float]]]:
    """Per view, (instance id, share of the view) of every object in it, largest first."""
    from stages.world.views import pano_to_views

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(path, "-", None, "unreadable image")
    t = torch.from_numpy(img.astype(np.int32))[None, None]
    views = pano_to_views(t, size, mode="nearest")[0, :, 0].reshape(36, -1).numpy()
    out = []
    for v in views:
        ids, counts = np.unique(v[v > 0], return_counts=True)
        order = np.lexsort((ids, -counts))
        out.append([(int(ids[k]), float(counts[k]) / v.size) for k in order])
    return out


def _article(word: str) -> str:
    if word.endswith("s") and not word.endswith("ss"):  # plurals: cabinets, curtains, shelves
        return word
    return ("an " if word[0] in "aeiou" else "a ") + word


def _list(names: Sequence[str]) -> str:
    items = [_article(n) for n in names]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def canonical_description(room: str, objects: Sequence[str]) -> str:
    """The one description of a view used for retrieval: room and its most visible objects, sorted."""
    objs = sorted(objects[:MAX_OBJECTS])
    return f"{_article(room)} with {_list(objs)}" if objs else _article(room)


def description_variants(room: str, objects: Sequence[str]) -> list[str]:
    """Captions and instruction fragments that all fit the view; training draws one at random.

    Each names the room and every object the canonical description names (in other orders and
    phrasings), so that no draw is less informative than the caption used for retrieval.
    """
    objs = list(objects[:MAX_OBJECTS])
    if not objs:
        return [canonical_description(room, objs), f"the {room}", f"walk into the {room}"]
    return [
        canonical_description(room, objs),
        f"{_list(objs)} in the {room}",
        f"a view of the {room} with {_list(objs)}",
        f"walk towards the {objs[0]} in the {room}" + (f", past {_list(objs[1:])}" if len(objs) > 1 else ""),
        f"stop in the {room} next to {_list(objs)}",
    ]


# ---------------------------------------------------------------- panoramas and views


def load_pano(root: Path, scan: str, vp: str) -> np.ndarray:
    """[H, W, 3] uint8 RGB equirectangular panorama."""
    path = Dataset(root).pano_path(scan, vp)
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise DataError(path, vp, None, "unreadable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def render_views(panos: np.ndarray | torch.Tensor, size: tuple[int, int], device="cpu") -> torch.Tensor:
    """[N,H,W,3] uint8 panoramas -> [N,36,3,h,w] float views in [0,1]."""
    from stages.world.views import pano_to_views

    x = torch.as_tensor(np.ascontiguousarray(panos), device=device).permute(0, 3, 1, 2).float() / 255.0
    return pano_to_views(x, size=size)


def view_images(root: Path, scan: str, vps: Sequence[str], size: tuple[int, int], chunk: int = 16) -> torch.Tensor:
    """[len(vps), 36, 3, h, w] uint8 views of ``vps``: kept as bytes, a quarter of float memory."""
    out = []
    for i in range(0, len(vps), chunk):
        panos = np.stack([load_pano(root, scan, vp) for vp in vps[i : i + chunk]])
        out.append((render_views(panos, size) * 255).round().clamp(0, 255).to(torch.uint8))
    return torch.cat(out) if out else torch.zeros((0, 36, 3, *size), dtype=torch.uint8)


@torch.inference_mode()
def encode_views(clip, root: Path, scan: str, wanted: dict[str, set[int]], device="cpu",
                 batch: int = 256) -> dict[tuple[str, int], np.ndarray]:
    """Frozen CLIP features of the views ``wanted`` ({vp: view indices}) of one house."""
    keys: list[tuple[str, int]] = []
    images: list[torch.Tensor] = []
    vps = sorted(wanted)
    for i in range(0, len(vps), 16):
        chunk = vps[i : i + 16]
        panos = np.stack([load_pano(root, scan, vp) for vp in chunk])
        views = render_views(panos, clip.image_size, device)
        for j, vp in enumerate(chunk):
            ix = sorted(wanted[vp])
            keys += [(vp, k) for k in ix]
            images.append(views[j, ix])
    if not keys:
        return {}
    flat = torch.cat(images)
    feats = torch.cat([clip.encode_image(flat[i : i + batch]) for i in range(0, len(flat), batch)])
    feats = feats.float().cpu().numpy()
    return {k: feats[i] for i, k in enumerate(keys)}
