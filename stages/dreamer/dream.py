"""Dreaming new houses, room by room, as KED's Algorithm 1 (section 3.4; stage ``dream`` in ``stage.py``).

For a pair (A, B) of different train houses, each room of A takes the texture code of one
random view of one random room of B and decodes every view of that room with it; each key
node of A takes the texture code of a random key node of B. The new house keeps A's graph
(poses, edges), depth and semantics under new image ids; only the RGB panoramas are dreamt.

``method: transfer`` dreams the same plan without the networks: each view of A is re-coloured
class by class with the colour statistics of its source view of B (``transfer.py``), the
classical baseline the learned dreamer (``method: ked``) is measured against. ``method: shading``
is the other classical one: A's relative luma times B's class mean colour (``transfer.py``).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from schemas.house import DreamMetadata, KeyNodeSource, RoomSource
from schemas.layout import Dataset
from stages.dreamer.data import House, load_panos, read_classes, read_pano, to_tensor, to_uint8
from stages.dreamer.config import CHECKPOINT as DREAMER_CHECKPOINT
from stages.dreamer.model import Dreamer
from stages.dreamer.transfer import colour_transfer, shading_transfer
from stages.lib.precision import autocast

COPIED = ("depth", "sem", "inst")
"""A's structure, copied byte for byte under the new ids."""


class DreamConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    num_houses: int = Field(270, ge=0, description="Generated houses (KED: 270).")
    prefix: str = Field("dream", pattern=r"^[A-Za-z][A-Za-z0-9-]*$", description="Scan ids are <prefix><4 digits>.")
    method: Literal["ked", "transfer", "shading"] = Field("ked", description="ked: the learned dreamer; transfer: per-class colour transfer in Lab; shading: per class, A's luma relative to its class mean times B's class mean colour (the baselines, no checkpoint).")
    checkpoint: str = Field(DREAMER_CHECKPOINT, description="The trained dreamer, relative to the dataset.")
    batch: int = Field(8, ge=1, description="Panoramas per forward pass.")
    jpeg_quality: int = Field(95, ge=1, le=100, description="JPEG quality of the dreamt panoramas.")


@dataclass
class DreamPlan:
    """Which view of B dresses each viewpoint of A: Algorithm 1 without the networks."""

    texture_source: dict[str, str] = field(default_factory=dict)
    rooms: list[RoomSource] = field(default_factory=list)
    key_nodes: list[KeyNodeSource] = field(default_factory=list)
    uncovered: list[str] = field(default_factory=list)
    """Viewpoints of A in no room and not a key node; they are dressed as key nodes."""


def plan_dream(a: House, b: House, rng: np.random.Generator) -> DreamPlan:
    """Algorithm 1, lines 5-21, choosing texture sources for every viewpoint of A."""
    plan = DreamPlan()
    rooms_b = [r for r in b.rooms if r] or [b.key_nodes or b.viewpoints]
    keys_b = b.key_nodes or [vp for r in rooms_b for vp in r]
    for i, room in enumerate(a.rooms):
        j = int(rng.integers(len(rooms_b)))
        v_b = rooms_b[j][int(rng.integers(len(rooms_b[j])))]
        plan.rooms.append(RoomSource(room=i, source_room=j, source_viewpoint=v_b))
        for v_a in room:
            plan.texture_source[v_a] = v_b
    covered = set(plan.texture_source) | set(a.key_nodes)
    plan.uncovered = [vp for vp in a.viewpoints if vp not in covered]
    for v_a in [*a.key_nodes, *plan.uncovered]:
        v_b = keys_b[int(rng.integers(len(keys_b)))]
        plan.key_nodes.append(KeyNodeSource(viewpoint=v_a, source_viewpoint=v_b))
        plan.texture_source[v_a] = v_b
    return plan


def house_pairs(scans: list[str], n: int, seed: int) -> list[tuple[str, str]]:
    """n ordered pairs (A, B), A != B: a seeded shuffle of all pairs, repeated when n exceeds them."""
    pairs = [(a, b) for a in scans for b in scans if a != b]
    if not pairs:
        return []
    rng = np.random.default_rng([seed, 0xD2EA])
    order = [pairs[i] for i in rng.permutation(len(pairs))]
    return [order[i % len(order)] for i in range(n)]


def new_image_ids(scan: str, old_ids: list[str]) -> dict[str, str]:
    """Old id -> new id: 32 hex digits like Matterport's, the same on every run for the same new
    scan and the same set of A's ids.

    The hashes of (new scan, old id) are handed out in the old ids' sort order, so the new ids
    sort as the old ones do and every sorted list of A (room members, the rooms themselves) stays
    sorted under the mapping, room indices staying A's. So a new id depends on all of A's ids,
    not only on its own viewpoint: a house with one viewpoint more maps the others differently.
    """
    fresh = sorted(hashlib.sha256(f"{scan}/{vp}".encode()).hexdigest()[:32] for vp in old_ids)
    return dict(zip(sorted(old_ids), fresh))


@torch.no_grad()
def dream_panoramas(model: Dreamer, root: Path, a: House, b: House, plan: DreamPlan,
                    size: tuple[int, int], batch: int, device) -> dict[str, np.ndarray]:
    """{viewpoint of A: dreamt uint8 RGB panorama at A's own size}, per ``plan``."""
    dev = torch.device(device)
    ds = Dataset(root)
    classes = model.cfg.class_stats
    sources = sorted(set(plan.texture_source.values()))
    codes = {}
    for i in range(0, len(sources), batch):
        chunk = sources[i : i + batch]
        with autocast(dev):
            f_tex = model.E.texture(load_panos(ds, b.scan, chunk, size, dev, classes))
        codes.update(zip(chunk, f_tex.float()))
    vps = [vp for vp in a.viewpoints if vp in plan.texture_source]
    out = {}
    for i in range(0, len(vps), batch):
        chunk = vps[i : i + batch]
        native = [read_pano(ds.pano_path(a.scan, vp)) for vp in chunk]
        resized = [cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA)
                   if img.shape[:2] != tuple(size) else img for img in native]
        x = to_tensor(resized, dev, [read_classes(ds.pano_path(a.scan, vp, "sem"), size) for vp in chunk] if classes else None)
        f_tex = torch.stack([codes[plan.texture_source[vp]] for vp in chunk])
        with autocast(dev):
            images = to_uint8(model.G(f_tex, model.E.semantic(x)))
        for vp, img, src in zip(chunk, images, native):
            if img.shape[:2] != src.shape[:2]:
                img = cv2.resize(img, (src.shape[1], src.shape[0]), interpolation=cv2.INTER_LINEAR)
            out[vp] = img
    return out


BASELINES = {"transfer": colour_transfer, "shading": shading_transfer}
"""The classical dreamers, by ``method``: (A's panorama, its classes, B's view, its classes) -> RGB."""


def transfer_panoramas(root: Path, a: House, b: House, plan: DreamPlan, method: str = "transfer") -> dict[str, np.ndarray]:
    """{viewpoint of A: A's panorama re-coloured per class from its source view of B}, at A's size,
    by the classical ``method`` (``BASELINES``)."""
    recolour = BASELINES[method]
    ds = Dataset(root)
    sources: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    out = {}
    for vp in [vp for vp in a.viewpoints if vp in plan.texture_source]:
        src = plan.texture_source[vp]
        if src not in sources:
            sources[src] = (read_pano(ds.pano_path(b.scan, src)), read_classes(ds.pano_path(b.scan, src, "sem")))
        out[vp] = recolour(read_pano(ds.pano_path(a.scan, vp)), read_classes(ds.pano_path(a.scan, vp, "sem")),
                                  *sources[src])
    return out


def generated_house_record(house_a: dict, scan: str, vp_map: dict[str, str], meta: DreamMetadata) -> dict:
    """A's ``houses/<scan>.json`` (schemas.house.HouseFile) for the generated house: same rooms,
    doors and objects, viewpoint ids mapped, split "generated", source "dream", and ``dream``."""
    new_of = {old: new for new, old in vp_map.items()}
    record = json.loads(json.dumps(house_a))
    record.update(scan=scan, split="generated", source="dream", dream=meta.model_dump(mode="json"))
    for vp in record.get("viewpoints", []):
        if isinstance(vp, dict) and vp.get("id") in new_of:
            vp["id"] = new_of[vp["id"]]
    return record


def generated_rooms_record(rooms_a: dict, scan: str, new_of: dict[str, str]) -> dict:
    return {
        "scan": scan,
        "betweenness": {new_of[vp]: bc for vp, bc in rooms_a["betweenness"].items()},
        "key_nodes": [new_of[vp] for vp in rooms_a["key_nodes"]],
        "rooms": [[new_of[vp] for vp in room] for room in rooms_a["rooms"]],
        "key_node_fraction": rooms_a.get("key_node_fraction"),
    }

