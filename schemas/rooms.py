"""``rooms/<scan>.json``: a house's graph partitioned into rooms by betweenness centrality.

``betweenness`` covers every node of the navigation graph (the ``included`` viewpoints);
``key_nodes`` are the ``ceil(key_node_fraction * n)`` nodes of highest betweenness (doorways,
corridors), highest first; ``rooms`` are the connected components left when they are removed,
each sorted, the list sorted. Key nodes and rooms together hold every node exactly once.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, model_validator

from schemas.errors import DataError, from_validation_error, read_json
from schemas.ids import check_plain_id, is_plain_id


def key_node_count(fraction: float, n: int) -> int:
    """ceil(fraction * n), without float noise turning 0.1 * 30 into 4."""
    return min(n, math.ceil(round(fraction * n, 9)))


def _normalised(b: float) -> bool:
    """A normalised betweenness: finite, in [0, 1] (up to float noise)."""
    return math.isfinite(b) and 0.0 <= b <= 1.0 + 1e-9


class RoomsFile(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    scan: str = Field(description="Scan id of the house.")
    key_node_fraction: float = Field(ge=0.0, le=1.0, description="Fraction of nodes made key nodes.")
    betweenness: dict[str, float] = Field(description="Normalised betweenness of every node.")
    key_nodes: list[str] = Field(description="Nodes of highest betweenness, highest first.")
    rooms: list[list[str]] = Field(description="Connected blocks between the key nodes.")

    @model_validator(mode="after")
    def _partition(self, info: ValidationInfo) -> "RoomsFile":
        file = (info.context or {}).get("file", f"rooms/{self.scan}.json")
        try:
            check_plain_id(self.scan, "scan id")
        except ValueError as exc:
            raise DataError(file, self.scan, "scan", str(exc)) from None
        # The common case in one pass (C loops); a failure is then found and named record by record.
        if not (all(map(is_plain_id, self.betweenness)) and all(map(_normalised, self.betweenness.values()))):
            for vp, b in self.betweenness.items():
                try:
                    check_plain_id(vp, "viewpoint id")
                except ValueError as exc:
                    raise DataError(file, vp, "betweenness", str(exc)) from None
                if not _normalised(b):
                    raise DataError(file, vp, "betweenness", f"{b} is not in [0, 1]")
        n = len(self.betweenness)
        want = key_node_count(self.key_node_fraction, n)
        if len(self.key_nodes) != want:
            raise DataError(file, self.scan, "key_nodes",
                            f"{len(self.key_nodes)} key nodes, expected ceil({self.key_node_fraction} * {n}) = {want}")
        seen: dict[str, str] = {}
        for i, vp in enumerate(self.key_nodes):
            self._claim(file, seen, vp, f"key node {i}", "key_nodes")
        for r, room in enumerate(self.rooms):
            if not room:
                raise DataError(file, f"room {r}", "rooms", "empty room")
            if room != sorted(room):
                raise DataError(file, f"room {r}", "rooms", "room members are not sorted")
            for vp in room:
                self._claim(file, seen, vp, f"room {r}", "rooms")
        if self.rooms != sorted(self.rooms):
            raise DataError(file, self.scan, "rooms", "rooms are not sorted")
        missing = sorted(set(self.betweenness) - set(seen))
        if missing:
            raise DataError(file, missing[0], "rooms", "node is neither a key node nor in a room")
        if self.key_nodes:
            lowest_key = min(self.betweenness[v] for v in self.key_nodes)
            keys = set(self.key_nodes)
            rest = [v for v in self.betweenness if v not in keys]
            if rest and max(self.betweenness[v] for v in rest) > lowest_key + 1e-12:
                raise DataError(file, self.scan, "key_nodes",
                                "a node outside key_nodes has higher betweenness than a key node")
        return self

    def _claim(self, file, seen: dict[str, str], vp: str, where: str, field: str) -> None:
        if vp not in self.betweenness:
            raise DataError(file, where, field, f"{vp!r} has no betweenness (not a node)")
        if vp in seen:
            raise DataError(file, where, field, f"{vp!r} is also in {seen[vp]}")
        seen[vp] = where


def load_rooms(path: str | Path) -> RoomsFile:
    path = Path(path)
    raw = read_json(path)
    record = raw.get("scan", "-") if isinstance(raw, dict) else "-"
    try:
        return RoomsFile.model_validate(raw, context={"file": str(path)})
    except ValidationError as exc:
        raise from_validation_error(path, record, exc) from None


def dump_rooms(rooms: RoomsFile) -> str:
    """Deterministic JSON (floats as repr, so a load gives back the same values). One line: an
    indent makes ``json`` fall back from its C encoder to Python, which was a tenth of
    ``envdream partition``'s time."""
    return json.dumps(rooms.model_dump(mode="json"))
