"""The objects of a ``.house`` file as our records, and class and instance panoramas from them.

Matterport3D annotates objects as oriented boxes (``O`` lines) with a category (``C`` lines: the
raw label and its mpcat40 class, Matterport's ``category_mapping.tsv`` row). Walls, floors and
ceilings are objects there too; here, as in procedural houses, they only colour the class map
(instance 0) and are not listed among the objects.

The download has no per-pixel labels, so a pixel takes the class and instance of the smallest
box that holds the 3-D point its depth puts it at (within ``MARGIN``); pixels without depth or
outside every box are 0. It is an approximation -- boxes are not shapes -- and the fixture test
measures it against the renderer's exact labels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.errors import DataError
from schemas.house import ObjectRecord
from schemas.mp3d_house import HouseSegmentation
from schemas.views import wrap
from stages.world.catalog import MPCAT40, MPCAT40_INDEX
from stages.world.render import equirect_directions

MARGIN = 0.03  # metres: depth noise and box fitting; a point this far outside its box still counts
STRUCTURE = frozenset({"wall", "floor", "ceiling"})
UNLABELED = frozenset({"void", "unlabeled"})
MAX_INSTANCE = 65535


def _norm_name(name: str) -> str:
    return name.strip().lower().replace(" ", "_").replace("#", "_")


@dataclass(frozen=True)
class Box:
    """One annotated object as the labeller needs it."""

    centre: np.ndarray  # (3,)
    axes: np.ndarray  # (3, 3), rows: unit axes
    radii: np.ndarray  # (3,)
    sem: int  # mpcat40 index
    inst: int  # 0 for structure and for objects not listed

    @property
    def volume(self) -> float:
        return float(np.prod(2 * self.radii))

    def corners(self) -> np.ndarray:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
        return self.centre + (signs * self.radii) @ self.axes


def _axes(a0, a1, path: Path, index: int) -> np.ndarray:
    a0, a1 = np.asarray(a0, dtype=np.float64), np.asarray(a1, dtype=np.float64)
    n0 = np.linalg.norm(a0)
    a1 = a1 - (a1 @ a0) / max(n0 * n0, 1e-12) * a0  # Gram-Schmidt: the file's axes are orthogonal to ~1e-6
    n1 = np.linalg.norm(a1)
    if n0 < 1e-6 or n1 < 1e-6:
        raise DataError(path, f"objects[{index}]", "axis0", "the box axes are zero or parallel")
    a0, a1 = a0 / n0, a1 / n1
    return np.stack([a0, a1, np.cross(a0, a1)])


def object_records(house: HouseSegmentation, rooms: set[int], path: Path) -> tuple[list[ObjectRecord], list[Box], dict]:
    """(objects for houses/<scan>.json, boxes for the labeller, counts).

    An object's instance id is its ``O`` index + 1. Objects of no category or an unlabeled class
    are left out; objects in no region get a class but no record (a record needs a room).
    """
    objects, boxes = [], []
    counts = {"objects_without_region": 0, "objects_unlabeled": 0}
    for o in house.objects:
        if o.category < 0:
            counts["objects_unlabeled"] += 1
            continue
        cat = house.categories[o.category]
        if not 0 <= cat.mpcat40_id < len(MPCAT40):
            raise DataError(path, f"categories[{cat.index}]", "mpcat40_id", f"{cat.mpcat40_id} is not an mpcat40 index (0-{len(MPCAT40) - 1})")
        mpcat40 = MPCAT40[cat.mpcat40_id][0]
        if _norm_name(cat.mpcat40_name) != mpcat40:
            raise DataError(path, f"categories[{cat.index}]", "mpcat40_name",
                            f"{cat.mpcat40_name!r}, but mpcat40 index {cat.mpcat40_id} is {mpcat40!r}")
        if mpcat40 in UNLABELED:
            counts["objects_unlabeled"] += 1
            continue
        axes = _axes(o.axis0, o.axis1, path, o.index)
        radii = np.abs(np.asarray(o.radii, dtype=np.float64))
        listed = mpcat40 not in STRUCTURE and o.region in rooms
        inst = o.index + 1 if listed else 0
        if inst > MAX_INSTANCE:
            raise DataError(path, f"objects[{o.index}]", "index", f"more than {MAX_INSTANCE} objects do not fit the 16-bit instance maps")
        box = Box(np.asarray(o.centre, dtype=np.float64), axes, radii, MPCAT40_INDEX[mpcat40], inst)
        boxes.append(box)
        if mpcat40 in STRUCTURE:
            continue
        if not listed:
            counts["objects_without_region"] += 1
            continue
        corners = box.corners()
        name = cat.label_name if cat.label_name not in ("", "-") else mpcat40
        objects.append(ObjectRecord(
            id=inst, category=name, mpcat40=mpcat40, mpcat40_index=MPCAT40_INDEX[mpcat40], room=o.region,
            center=[round(float(v), 4) for v in box.centre],
            size=[round(float(v), 4) for v in corners.max(0) - corners.min(0)],
            yaw=round(math.atan2(axes[0, 1], axes[0, 0]), 6)))
    return objects, boxes, counts


def _columns(box: Box, centre: np.ndarray, width: int) -> list[slice]:
    """Panorama columns the box can cover seen from ``centre`` (all, when it stands over it)."""
    rel = box.corners() - centre
    reach = np.hypot(*(np.abs(box.radii[:, None] * box.axes[:, :2]).sum(0))) + MARGIN
    if np.hypot(*(box.centre[:2] - centre[:2])) <= reach:
        return [slice(0, width)]
    # seen from outside its footprint, a box's heading extremes are at its corners
    h0 = math.atan2(box.centre[0] - centre[0], box.centre[1] - centre[1])
    rel_h = wrap(np.arctan2(rel[:, 0], rel[:, 1]) - h0)
    lo = int(math.floor(((h0 + rel_h.min()) / (2 * math.pi) + 0.5) * width)) - 1
    hi = int(math.ceil(((h0 + rel_h.max()) / (2 * math.pi) + 0.5) * width)) + 1
    if hi - lo >= width:
        return [slice(0, width)]
    lo_w, hi_w = lo % width, hi % width
    return [slice(lo_w, hi_w)] if lo_w < hi_w else [slice(lo_w, width), slice(0, hi_w)]


def label_panorama(depth_mm: np.ndarray, centre, boxes: list[Box]) -> tuple[np.ndarray, np.ndarray]:
    """(class, instance) maps (H, W) uint16 of a depth panorama seen from ``centre``."""
    height, width = depth_mm.shape
    centre = np.asarray(centre, dtype=np.float64)
    points = centre + equirect_directions(width, height).astype(np.float64) * (depth_mm[..., None] / 1000.0)
    valid = depth_mm > 0
    sem = np.zeros((height, width), np.uint16)
    inst = np.zeros((height, width), np.uint16)
    # largest first, so that a smaller box inside a larger one (a pillow on a bed) wins its pixels
    for box in sorted(boxes, key=lambda b: -b.volume):
        for cols in _columns(box, centre, width):
            local = (points[:, cols] - box.centre) @ box.axes.T
            inside = valid[:, cols] & np.all(np.abs(local) <= box.radii + MARGIN, axis=-1)
            sem[:, cols][inside] = box.sem
            inst[:, cols][inside] = box.inst
    return sem, inst
