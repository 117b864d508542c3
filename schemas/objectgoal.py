"""Object-goal episodes (docs/validation.md section 4): ``validate/objectgoal/<scan>.json``.

One file per house: the house's split, the settings that made the episodes, and the episodes.
An episode asks the agent to find an object of one mpcat40 class: it starts at ``start``
facing ``heading`` (elevation level) and succeeds when it stops at one of ``goals`` (viewpoints
within ``radius`` of an instance of the class that they see) facing one of that goal's
``views``; ``goals_secondary`` are the same at the secondary radius (R2R's 3 m).
"""
from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from schemas.errors import DataError, from_validation_error, read_json
from schemas.ids import check_plain_id


class GoalViewpoint(BaseModel):
    model_config = ConfigDict(extra="forbid")

    viewpoint: str = Field(description="A viewpoint where stopping succeeds.")
    instances: list[int] = Field(min_length=1, description="Instance ids of the goal class seen from it within the radius.")
    views: list[int] = Field(min_length=1, description="Views (0-35) in which one of those instances is seen.")
    distance: float = Field(ge=0, description="Euclidean distance to the nearest of those instances' centres (m).")

    @field_validator("views")
    @classmethod
    def _views(cls, v: list[int]) -> list[int]:
        if any(not 0 <= k < 36 for k in v) or v != sorted(set(v)):
            raise ValueError("views must be sorted, distinct, in 0..35")
        return v


class ObjectGoalEpisode(BaseModel):
    model_config = ConfigDict(extra="forbid")

    episode_id: str = Field(description="Unique within the dataset: <scan>_og<k>.")
    scan: str
    category: str = Field(description="mpcat40 class name of the goal, e.g. 'toilet'.")
    category_index: int = Field(ge=0, lt=42, description="mpcat40 index of the goal class.")
    start: str = Field(description="Start viewpoint.")
    heading: float = Field(description="Start heading (radians, a multiple of 30 deg); elevation is level.")
    goals: list[GoalViewpoint] = Field(min_length=1, description="Success viewpoints at the primary radius.")
    goals_secondary: list[GoalViewpoint] = Field(description="Success viewpoints at the secondary radius.")
    geodesic_distance: float = Field(gt=0, description="Shortest-path distance from start to the nearest goal (m).")
    reference_path: list[str] = Field(min_length=2, description="A shortest path from start to the nearest goal.")
    optimal_actions: int = Field(ge=1, description="Fewest low-level actions (turn, look, forward; STOP not "
                                 "counted) to stand at a goal facing a goal view.")
    max_actions: int = Field(gt=0, description="Low-level action budget, STOP included.")

    @field_validator("scan", "start")
    @classmethod
    def _plain(cls, v: str) -> str:
        return check_plain_id(v, "id")

    @model_validator(mode="after")
    def _path(self) -> "ObjectGoalEpisode":
        if self.reference_path[0] != self.start:
            raise ValueError("reference_path does not begin at start")
        if self.reference_path[-1] not in {g.viewpoint for g in self.goals}:
            raise ValueError("reference_path does not end at a goal")
        return self


class ObjectGoalFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    scan: str
    split: str = Field(description="The house's split (train, heldout, generated).")
    settings: dict = Field(description="The episode settings that wrote the file (radii, counts, seed).")
    episodes: list[ObjectGoalEpisode]

    @model_validator(mode="after")
    def _same_scan(self) -> "ObjectGoalFile":
        for i, e in enumerate(self.episodes):
            if e.scan != self.scan:
                raise ValueError(f"episode {i} is of scan {e.scan!r}, the file of {self.scan!r}")
        return self

    @classmethod
    def load(cls, path: str | Path) -> "ObjectGoalFile":
        path = Path(path)
        raw = read_json(path)
        if not isinstance(raw, dict):
            raise DataError(path, "-", None, "expected a JSON object")
        try:
            return cls.model_validate(raw)
        except ValidationError as exc:
            loc = exc.errors()[0].get("loc", ())
            record = f"episodes[{loc[1]}]" if len(loc) > 1 and loc[0] == "episodes" else raw.get("scan", "-")
            raise from_validation_error(path, record, exc) from None

    def dumps(self) -> str:
        return json.dumps(self.model_dump(mode="json"), separators=(",", ":"))
