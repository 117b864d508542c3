"""What a generated house records about its making, under ``dream`` in ``houses/<scan>.json``."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class RoomSource(BaseModel):
    model_config = ConfigDict(extra="forbid")

    room: int = Field(description="Index of the room in A's rooms/<scan>.json (and the new house's).")
    source_room: int = Field(description="Index of the room of B it took its texture from.")
    source_viewpoint: str = Field(description="The view of B whose texture code dresses the whole room.")


class KeyNodeSource(BaseModel):
    model_config = ConfigDict(extra="forbid")

    viewpoint: str = Field(description="A key node of A (source id).")
    source_viewpoint: str = Field(description="The key node of B whose texture code dresses it.")


class DreamMetadata(BaseModel):
    model_config = ConfigDict(extra="forbid")

    house_a: str = Field(description="Source of the semantics, graph, depth and semantic maps.")
    house_b: str = Field(description="Source of the textures.")
    checkpoint_step: int = Field(0, description="Training step of the dreamer that dreamt the house.")
    room_mapping: list[RoomSource] = Field(default_factory=list, description="Per room of A, its texture source in B.")
    key_node_mapping: list[KeyNodeSource] = Field(default_factory=list, description="Per key node of A, its source key node of B.")
    vp_mapping: dict[str, str] = Field(default_factory=dict, description="New image id -> A's image id.")
