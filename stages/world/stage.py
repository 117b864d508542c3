"""The world stage: the source houses, one per task, from a source, in the dataset layout of DESIGN.md.

``world.source`` picks the reader (``stages/world/sources/``): ``procedural`` (default, no external
data) generates furnished houses; ``mp3d`` reads a Matterport3D download; ``twin`` builds houses
around the real Matterport3D graphs, with REVERIE's objects and R2R's instructions. Each writes, per house,
``connectivity/<scan>_connectivity.json``, ``panos/<scan>/``, ``houses/<scan>.json`` and its seed
episodes ``annotations/source/<scan>.json``; ``finish`` merges the episodes into
``annotations/R2R_source.json``.
"""
from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from pipeline.stage import Stage, TaskContext
from schemas.errors import read_json
from stages.world.sources import make_source
from stages.world.sources.procedural import pose_matrix  # noqa: F401  (its old home: skybox.py and its tests import it here)


class WorldConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    source: Literal["procedural", "mp3d", "twin"] = Field(
        "procedural", description="Where houses come from: procedural (generated), mp3d (a Matterport3D download) or twin "
                                  "(the real Matterport3D graphs and R2R's instructions, with procedural geometry around them).")
    scan_prefix: str = Field("proc", description="Procedural: scan ids are this prefix and a 4-digit number (no '_').")
    num_train_houses: int = Field(61, ge=0, description="Procedural: source houses for training (R2R has 61).")
    num_heldout_houses: int = Field(11, ge=0, description="Procedural: houses no training stage sees, for unseen evaluation.")
    min_rooms: int = Field(4, ge=4, le=12, description="Procedural: fewest rooms in a house.")
    max_rooms: int = Field(12, ge=4, le=12, description="Procedural: most rooms in a house.")
    pano_width: int = Field(512, ge=16, description="Equirectangular panorama width in pixels (2:1).")
    pano_height: int = Field(256, ge=8, description="Equirectangular panorama height in pixels.")
    max_levels: int = Field(1, ge=1, le=3, description="Procedural: most levels (storeys) a house has; 1 makes one-level houses (the "
                                                          "tiny profile's; the default profile has 3). Above 1, each house draws its number of levels from level_shares, "
                                                          "each level a floor plan of its own, joined by stair halls whose flights are "
                                                          "navigable edges with viewpoints on the treads (docs/design.md, stages/world/levels.py).")
    level_shares: list[float] = Field([0.34, 0.45, 0.21], min_length=3, max_length=3,
                                      description="Procedural with max_levels above 1: the shares of houses of 1, 2 and 3 levels (the first "
                                                  "max_levels of them, renormalised; Matterport3D: 30 of its 90 houses span under 2 m of height).")
    outdoor: bool = Field(False, description="Procedural: outdoor and semi-outdoor places (porch, patio or deck, yard with a pool "
                                             "sometimes, garage; balconies upstairs) against the house's far outer walls, with the ground "
                                             "round the house and the sky in the panoramas (stages/world/outdoor.py; on in the default profile).")
    raised_rooms: float = Field(0.0, ge=0.0, le=1.0, description="Procedural: the chance that a level has a raised room, a living, "
                                                                  "dining or family room (or the like) two steps up from the rooms round it "
                                                                  "(stages/world/house.py RAISED_TYPES; 0 in the tiny profile, on in the default).")
    viewpoint_spacing: float = Field(2.0, gt=0.5, description="Procedural: grid spacing of viewpoints in a room (m).")
    max_edge_length: float = Field(4.0, gt=0.5, description="Procedural: longest navigation edge (m).")
    prune_beta: float = Field(0.6, gt=0.0, le=2.0, description="Procedural: edge pruning, drop ab if ac^2+cb^2 < beta*ab^2.")
    episodes_per_house: int = Field(75, ge=0, description="Procedural: seed trajectories per house (R2R: ~77).")
    instructions_per_path: int = Field(3, ge=1, description="Procedural: instructions per trajectory (R2R: 3).")
    jpeg_quality: int = Field(90, ge=10, le=100, description="JPEG quality of the RGB panoramas.")
    write_mesh: bool = Field(True, description="Procedural: also write meshes/<scan>.glb with textures.")
    view_size: list[int] = Field([30, 40], min_length=2, max_length=2, description="Size (h, w) of the views used to list visible objects.")
    mp3d_root: str = Field("", description="mp3d: the folder holding v1/scans/<scan>/ of a Matterport3D download (read only).")
    connectivity: str = Field("", description="mp3d and twin: folder of the simulator's <scan>_connectivity.json files.")
    r2r: str = Field("", description="mp3d and twin: folder of the R2R files (R2R_train.json, R2R_val_unseen.json, ...).")
    reverie: str = Field("", description="twin: folder of REVERIE's boxes, BBox/<scan>_<viewpoint>.json files as the REVERIE "
                                         "repository ships them or one <scan>.json per scan ('' for none: no objects).")
    category_mapping: str = Field("", description="twin: Matterport's category_mapping.tsv (raw names to mpcat40); needed with reverie.")
    mp3d_train_split: str = Field("train", description="mp3d and twin: R2R split whose scans are the train houses and whose instructions seed them.")
    mp3d_heldout_split: str = Field("val_unseen", description="mp3d and twin: R2R split whose scans are the held-out houses ('' for none).")
    scans: list[str] = Field([], description="mp3d and twin: only these scans of the two R2R splits (empty: all of them).")
    mp3d_face_size: int = Field(1024, ge=8, description="mp3d: side of the download's skybox faces in pixels; a face of another size is an error.")
    mp3d_depth: Literal["auto", "skybox", "undistorted"] = Field("auto", description="mp3d: depth from the simulator's _skybox_depth_small.png, the undistorted depth images, or auto (the first when present).")
    on_missing_viewpoint: Literal["stop", "skip"] = Field("stop", description="mp3d: an included viewpoint without skybox or depth images stops the run, or is left out of the house with a warning.")

    @model_validator(mode="after")
    def _rooms(self):
        if self.min_rooms > self.max_rooms:
            raise ValueError("world.min_rooms is larger than world.max_rooms")
        return self


class WorldStage(Stage):
    name = "world"
    config_key = "world"
    reads = "a source: nothing (procedural) or a Matterport3D download, connectivity and R2R files (mp3d)"
    writes = "connectivity/, panos/, houses/, meshes/ (procedural), annotations/R2R_source.json"

    @cached_property
    def source(self):
        return make_source(self.params)

    @cached_property
    def _splits(self) -> dict[str, str]:
        return dict(self.source.scans())

    def tasks(self, root: Path) -> list[str]:
        self.source.check()
        return list(self._splits)

    def inputs(self, root: Path, task: str) -> list[Path]:
        return self.source.inputs(task)

    def run(self, ctx: TaskContext) -> dict[str, float]:
        return self.source.build(ctx, ctx.task, self._splits[ctx.task])

    def finish(self, ctx: TaskContext) -> dict[str, float]:
        # One file of every source house's seed episodes (train and held-out); each house's
        # split is in houses/<scan>.json, training stages keep the train houses, and the export
        # stage writes the per-split files (R2R_train.json, R2R_heldout.json) and scans.txt.
        scans = sorted(self._splits.items(), key=lambda item: (item[1] != "train", item[0]))
        merged = []
        for scan, _split in scans:
            episodes = read_json(ctx.data.source_episodes_path(scan))
            merged.extend(sorted(episodes, key=lambda e: e["path_id"]))
        for next_id, e in enumerate(merged):
            e["path_id"] = next_id
        ctx.write_text(ctx.out.source_r2r_path, json.dumps(merged))
        return {"source_episodes": len(merged)}
