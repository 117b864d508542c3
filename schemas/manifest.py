"""``manifest.json``: the resolved config, package versions, the seed and per-stage status."""
from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from schemas.errors import from_validation_error, read_json


class TaskHashes(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    key: str = Field(description="Hash of the stage fingerprint and the task's input files.")
    outputs: dict[str, str] = Field(description="sha256 of every file the task wrote.")


class StageCost(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    wall_s: float = Field(description="Wall time of the run that last did work in the stage.")
    task_wall_s: float = Field(description="Wall time of every task, summed over the markers (across resumed runs).")
    task_cpu_s: float = Field(description="CPU time of every task, summed over the markers.")
    peak_rss_mb: float = Field(description="Peak resident memory (MiB) of the driver and its workers together.")


class StageStatus(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    state: str
    tasks: int
    ran: int
    stats: dict[str, float]
    cost: StageCost
    fingerprint: str
    tasks_hashes: dict[str, TaskHashes]


class Manifest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    config: dict
    versions: dict[str, str]
    seed: int
    stages: dict[str, StageStatus] = Field(default_factory=dict)


def load_manifest(path: str | Path) -> Manifest:
    path = Path(path)
    try:
        return Manifest.model_validate(read_json(path))
    except ValidationError as exc:
        raise from_validation_error(path, "manifest", exc) from None


def dump_manifest(manifest: Manifest) -> str:
    return json.dumps(manifest.model_dump(mode="json"), indent=1, sort_keys=True)
