"""House ground truth: ``houses/<scan>.json``, written by the world stage for QA and later stages.

Rooms, doors, objects (instance ids as in ``panos/<scan>/<vp>.inst.png``), and per viewpoint its
room and the object instances seen in each of the 36 views (docs/design.md view order).

Panorama convention (``pano.convention`` repeats it in every file): equirectangular W x H;
column u has heading ``((u + 0.5) / W - 0.5) * 2 pi`` -- the centre column looks along world +y
(heading 0) and heading grows to the right (clockwise seen from above, heading = atan2(dx, dy));
row v has elevation ``(0.5 - (v + 0.5) / H) * pi`` (the top row looks up). Panoramas are
world-aligned: the rotation in a viewpoint's connectivity pose is the camera looking at heading 0.
Depth PNGs hold the distance along each ray in millimetres (0 = no hit); sem PNGs the mpcat40
index; inst PNGs the object instance id (0 = walls, floors, ceilings).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from schemas.errors import DataError, from_validation_error, read_json
from schemas.ids import check_plain_id
from schemas.views import N_VIEWS

EQUIRECT_CONVENTION = (
    "equirectangular; column u: heading ((u+0.5)/W-0.5)*2pi, centre column = heading 0 = world +y, "
    "heading clockwise from above (atan2(dx,dy)), increasing to the right; row v: elevation "
    "(0.5-(v+0.5)/H)*pi, top row looks up; world-aligned (pose rotation = heading-0 camera); "
    "depth = ray distance in mm, 0 = no hit"
)
N_MPCAT40 = 42


def _finite(values: list[float], what: str) -> list[float]:
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what} has a NaN or infinite value")
    return values


class RoomRecord(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    id: int = Field(ge=0)
    type: str
    bbox: list[float] = Field(min_length=4, max_length=4, description="xmin, ymin, xmax, ymax (m)")
    polygon: list[list[float]] = Field(min_length=3, description="floor outline, counter-clockwise (m)")
    level: int | None = Field(None, description="twin houses: the level (storey or landing) the room is on")
    floor: float | None = Field(None, description="twin houses: the room's median floor height; procedural houses of several "
                                "levels or with a raised room: its floor's height (m, world z)")

    @field_validator("bbox")
    @classmethod
    def _bbox(cls, v):
        _finite(v, "bbox")
        if v[0] >= v[2] or v[1] >= v[3]:
            raise ValueError("bbox is empty")
        return v


class DoorRecord(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    id: int = Field(ge=0)
    rooms: list[int] = Field(min_length=2, max_length=2, description="-1 = outside")
    center: list[float] = Field(min_length=2, max_length=2)
    width: float = Field(gt=0)
    kind: Literal["door", "opening", "front"]


class ObjectRecord(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    id: int = Field(ge=1, le=65535, description="instance id in the inst maps")
    category: str
    mpcat40: str
    mpcat40_index: int = Field(ge=0, lt=N_MPCAT40)
    room: int
    center: list[float] = Field(min_length=3, max_length=3)
    size: list[float] = Field(min_length=3, max_length=3)
    yaw: float
    source_id: str | None = Field(None, description="twin houses: the REVERIE objId the object was placed from")

    @field_validator("center", "size")
    @classmethod
    def _vec(cls, v):
        return _finite(v, "vector")


class ViewpointRecord(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    id: str
    room: int
    doorway: int = Field(ge=-1, description="door id when the viewpoint stands in a doorway")
    position: list[float] = Field(min_length=3, max_length=3)
    views: list[list[int]] = Field(description="instance ids seen in each of the 36 views")

    @field_validator("id")
    @classmethod
    def _id(cls, v):
        return check_plain_id(v, "viewpoint id")

    @field_validator("position")
    @classmethod
    def _pos(cls, v):
        return _finite(v, "position")

    @field_validator("views")
    @classmethod
    def _views(cls, v):
        if len(v) != N_VIEWS:
            raise ValueError(f"{len(v)} views, expected {N_VIEWS}")
        return v


class PanoInfo(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    width: int = Field(gt=0)
    height: int = Field(gt=0)
    convention: str = EQUIRECT_CONVENTION


# What a generated house records about its making (the dream stage writes it).
class RoomSource(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    room: int = Field(description="Index of the room in A's rooms/<scan>.json (and the new house's).")
    source_room: int = Field(description="Index of the room of B it took its texture from.")
    source_viewpoint: str = Field(description="The view of B whose texture code dresses the whole room.")


class KeyNodeSource(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    viewpoint: str = Field(description="A key node of A (source id).")
    source_viewpoint: str = Field(description="The key node of B whose texture code dresses it.")


class DreamMetadata(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    house_a: str = Field(description="Source of the semantics, graph, depth and semantic maps.")
    house_b: str = Field(description="Source of the textures.")
    method: Literal["ked", "transfer", "shading"] = Field("ked", description="What dreamt the panoramas: the learned dreamer, per-class colour transfer, or A's shading times B's class colour.")
    checkpoint_step: int = Field(0, description="Training step of the dreamer that dreamt the house (0 for transfer).")
    room_mapping: list[RoomSource] = Field(default_factory=list, description="Per room of A, its texture source in B.")
    key_node_mapping: list[KeyNodeSource] = Field(default_factory=list, description="Per key node of A, its source key node of B.")
    vp_mapping: dict[str, str] = Field(default_factory=dict, description="New image id -> A's image id.")


class HouseFile(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    scan: str
    split: Literal["train", "heldout", "generated"]
    source: str
    seed: int
    ceiling_height: float = Field(gt=0)
    camera_height: float = Field(gt=0)
    rooms: list[RoomRecord]
    doors: list[DoorRecord]
    objects: list[ObjectRecord]
    viewpoints: list[ViewpointRecord]
    pano: PanoInfo
    dream: DreamMetadata | None = Field(None, description="Provenance of a generated house (split generated).")

    @field_validator("scan")
    @classmethod
    def _scan(cls, v):
        return check_plain_id(v, "scan")

    def check(self, path: str | Path) -> HouseFile:
        """Cross-record rules; raises DataError naming the record and field."""
        room_ids = {r.id for r in self.rooms}
        if len(room_ids) != len(self.rooms):
            raise DataError(path, "rooms", "id", "duplicate room id")
        obj_ids: set[int] = set()
        for i, o in enumerate(self.objects):
            if o.id in obj_ids:
                raise DataError(path, f"objects[{i}]", "id", f"duplicate object id {o.id}")
            obj_ids.add(o.id)
            if o.room not in room_ids:
                raise DataError(path, f"objects[{i}]", "room", f"unknown room {o.room}")
        for i, d in enumerate(self.doors):
            for r in d.rooms:
                if r != -1 and r not in room_ids:
                    raise DataError(path, f"doors[{i}]", "rooms", f"unknown room {r}")
        vp_ids: set[str] = set()
        for i, vp in enumerate(self.viewpoints):
            if vp.id in vp_ids:
                raise DataError(path, f"viewpoints[{i}]", "id", f"duplicate viewpoint {vp.id!r}")
            vp_ids.add(vp.id)
            if vp.room not in room_ids:
                raise DataError(path, f"viewpoints[{i}]", "room", f"unknown room {vp.room}")
            for k, ids in enumerate(vp.views):
                bad = [x for x in ids if x not in obj_ids]
                if bad:
                    raise DataError(path, f"viewpoints[{i}]", f"views[{k}]", f"unknown object ids {bad[:3]}")
        return self

    @classmethod
    def load(cls, path: str | Path) -> HouseFile:
        path = Path(path)
        raw = read_json(path)
        if not isinstance(raw, dict):
            raise DataError(path, "-", None, "expected a JSON object")
        try:
            house = cls.model_validate(raw)
        except ValidationError as exc:
            raise from_validation_error(path, raw.get("scan", "-"), exc) from None
        return house.check(path)

    def dumps(self) -> str:
        # The twins' optional fields (a room's level and floor, an object's source_id) are left
        # out where unset, so procedural and mp3d house files stay as they were.
        data = self.model_dump(mode="json")
        for record in data["rooms"] + data["objects"]:
            for key in ("level", "floor", "source_id"):
                if record.get(key, 0) is None:
                    del record[key]
        return json.dumps(data, separators=(",", ":"))

