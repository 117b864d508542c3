"""R2R episodes: ``annotations/R2R_<split>.json``, a list of paths with instructions."""
from __future__ import annotations

import json
import math
from pathlib import Path

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

from schemas.errors import DataError, from_validation_error, read_json
from schemas.ids import check_plain_id


class R2REpisode(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)  # trainers' variants add fields (e.g. chunk_view)

    path_id: int
    scan: str
    path: list[str]
    heading: float
    distance: float | None = None  # the R2R test split has none
    instructions: list[str]

    @field_validator("scan")
    @classmethod
    def _scan(cls, v: str) -> str:
        return check_plain_id(v, "scan")

    @field_validator("path")
    @classmethod
    def _path(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("path is empty")
        for vp in v:
            check_plain_id(vp, "viewpoint")
        return v

    @field_validator("heading")
    @classmethod
    def _heading(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("heading is NaN or infinite")
        return v

    @field_validator("instructions")
    @classmethod
    def _instructions(cls, v: list[str]) -> list[str]:
        for k, text in enumerate(v):
            if not text.strip():
                raise ValueError(f"instruction {k} is empty")
        return v


def validate_episodes(raw: object, path: str | Path) -> list[R2REpisode]:
    if not isinstance(raw, list):
        raise DataError(path, "-", None, "expected a JSON list of episodes")
    episodes = []
    for i, rec in enumerate(raw):
        try:
            episodes.append(R2REpisode.model_validate(rec))
        except ValidationError as exc:
            raise from_validation_error(path, i, exc) from None
    return episodes


def load_r2r(path: str | Path) -> list[R2REpisode]:
    path = Path(path)
    return validate_episodes(read_json(path), path)


def dump_r2r(episodes: list[R2REpisode]) -> str:
    return json.dumps([e.model_dump(mode="json", exclude_none=True) for e in episodes])


DISTANCE_TOL = 0.01  # metres; R2R's own distances match their paths to 0.005 m


def path_problem(ep: R2REpisode, graph) -> tuple[str, str] | None:
    """(field, message) of the first way ``ep`` is not a valid trainer path on ``graph`` (a
    stages.lib.graphlib Graph of its house), or None. The contract of the file, so here: the
    world's sources and the export both check it."""
    for k, vp in enumerate(ep.path):
        if vp not in graph.index:
            return f"path[{k}]", f"viewpoint {vp!r} is not an included viewpoint of {ep.scan}"
    try:
        length = graph.path_length(ep.path)
    except KeyError:
        for k, (a, b) in enumerate(zip(ep.path[:-1], ep.path[1:])):
            if b not in graph.neighbors(a):
                return f"path[{k + 1}]", f"{a!r} -> {b!r} is not an edge"
        raise
    if ep.distance is not None and abs(ep.distance - length) > DISTANCE_TOL:
        return "distance", f"distance {ep.distance:.3f} but the path is {length:.3f} m long"
    shortest = graph.distances()[graph.index[ep.path[0]], graph.index[ep.path[-1]]]
    if length > shortest + 1e-3:
        return "path", f"the path is {length:.3f} m, the shortest is {shortest:.3f} m"
    return None
