"""The world stage: one procedural house per task, written in the dataset layout of DESIGN.md."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.errors import read_json
from schemas.house import EQUIRECT_CONVENTION, DoorRecord, HouseFile, ObjectRecord, PanoInfo, RoomRecord, ViewpointRecord
from stages.world.catalog import CATEGORIES, mpcat40_index
from stages.world.house import House, export_glb, generate_house
from stages.world.instructions import make_episodes
from stages.world.navgraph import CAMERA_HEIGHT, NavGraph, build_graph, line_of_sight
from stages.world.render import Renderer
from stages.world.views import visible_instances

VISIBLE_RANGE = 12.0  # metres: "visible" in connectivity = clear line of sight at eye height


class WorldConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    source: str = Field("procedural", description="Where houses come from; only 'procedural' is built.")
    scan_prefix: str = Field("proc", description="Scan ids are this prefix and a 4-digit number (no '_').")
    num_train_houses: int = Field(61, ge=0, description="Source houses for training (R2R has 61).")
    num_heldout_houses: int = Field(11, ge=0, description="Houses no training stage sees, for unseen evaluation.")
    min_rooms: int = Field(4, ge=4, le=12, description="Fewest rooms in a house.")
    max_rooms: int = Field(12, ge=4, le=12, description="Most rooms in a house.")
    pano_width: int = Field(512, ge=16, description="Equirectangular panorama width in pixels (2:1).")
    pano_height: int = Field(256, ge=8, description="Equirectangular panorama height in pixels.")
    viewpoint_spacing: float = Field(2.0, gt=0.5, description="Grid spacing of viewpoints in a room (m).")
    max_edge_length: float = Field(4.0, gt=0.5, description="Longest navigation edge (m).")
    prune_beta: float = Field(0.6, gt=0.0, le=2.0, description="Edge pruning: drop ab if ac^2+cb^2 < beta*ab^2.")
    episodes_per_house: int = Field(75, ge=0, description="Seed trajectories per house (R2R: ~77).")
    instructions_per_path: int = Field(3, ge=1, description="Instructions per trajectory (R2R: 3).")
    jpeg_quality: int = Field(90, ge=10, le=100, description="JPEG quality of the RGB panoramas.")
    write_mesh: bool = Field(True, description="Also write meshes/<scan>.glb with textures.")
    view_size: list[int] = Field([30, 40], min_length=2, max_length=2, description="Size (h, w) of the views used to list visible objects.")


def pose_matrix(position) -> list[float]:
    """Row-major camera-to-world pose of the heading-0 camera (x right, y down, z forward)."""
    x, y, z = (round(float(v), 4) for v in position)
    return [1.0, 0.0, 0.0, x, 0.0, 0.0, 1.0, y, 0.0, -1.0, 0.0, z, 0.0, 0.0, 0.0, 1.0]


def connectivity(graph: NavGraph, visible: np.ndarray) -> list[dict]:
    adj = graph.adjacency
    return [{"image_id": vp, "pose": pose_matrix(graph.positions[i]), "included": True,
             "visible": [bool(v) for v in visible[i]], "unobstructed": [bool(v) for v in adj[i]],
             "height": CAMERA_HEIGHT} for i, vp in enumerate(graph.ids)]


def house_record(house: House, graph: NavGraph, scan: str, split: str, seed: int, views: list, width: int, height: int) -> HouseFile:
    rooms = [RoomRecord(id=r.id, type=r.type, bbox=[r.x0, r.y0, r.x1, r.y1],
                        polygon=[[r.x0, r.y0], [r.x1, r.y0], [r.x1, r.y1], [r.x0, r.y1]]) for r in house.rooms]
    doors = [DoorRecord(id=d.id, rooms=list(d.rooms), center=[round(c, 4) for c in d.center], width=round(d.width, 4), kind=d.kind)
             for d in house.doors]
    objects = [ObjectRecord(id=o.id, category=o.category, mpcat40=CATEGORIES[o.category][0], mpcat40_index=mpcat40_index(o.category),
                            room=o.room, center=[round(float(v), 4) for v in (o.lo + o.hi) / 2],
                            size=[round(float(v), 4) for v in o.hi - o.lo], yaw=round(float(o.yaw), 6)) for o in house.objects]
    vps = [ViewpointRecord(id=vp, room=graph.rooms[i], doorway=graph.doorways[i],
                           position=[round(float(v), 4) for v in graph.positions[i]], views=views[i])
           for i, vp in enumerate(graph.ids)]
    return HouseFile(scan=scan, split=split, source="procedural", seed=seed, ceiling_height=house.height,
                     camera_height=CAMERA_HEIGHT, rooms=rooms, doors=doors, objects=objects, viewpoints=vps,
                     pano=PanoInfo(width=width, height=height, convention=EQUIRECT_CONVENTION))


class WorldStage(Stage):
    name = "world"
    config_key = "world"
    reads = "nothing (procedural source)"
    writes = "connectivity/, panos/, meshes/, houses/, annotations/R2R_source.json"

    def scans(self) -> list[tuple[str, str]]:
        p = self.params
        n_train, n_held = p.num_train_houses, p.num_heldout_houses
        return [(f"{p.scan_prefix}{i:04d}", "train" if i < n_train else "heldout") for i in range(n_train + n_held)]

    def tasks(self, root: Path) -> list[str]:
        return [scan for scan, _ in self.scans()]

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p = self.params
        if p.source != "procedural":
            raise ValueError(f"world source {p.source!r} is not built; only 'procedural' is")
        if p.min_rooms > p.max_rooms:
            raise ValueError("world.min_rooms is larger than world.max_rooms")
        scan = ctx.task
        split = dict(self.scans())[scan]
        rng = np.random.default_rng(ctx.seed)
        house = generate_house(rng, p.min_rooms, p.max_rooms)
        renderer = Renderer(house, nthreads=ctx.threads)  # one core per worker when workers = cores
        graph = build_graph(house, renderer, rng, p.viewpoint_spacing, p.max_edge_length, p.prune_beta)
        visible = line_of_sight(renderer, graph.positions, VISIBLE_RANGE, heights=(CAMERA_HEIGHT,)) | graph.adjacency
        ctx.write_json(f"connectivity/{scan}_connectivity.json", connectivity(graph, visible))
        views = []
        for i, vp in enumerate(graph.ids):
            frame = renderer.pano(graph.positions[i], p.pano_width, p.pano_height)
            for suffix, data in renderer.encode(frame, p.jpeg_quality).items():
                ctx.write_bytes(f"panos/{scan}/{vp}.{suffix}", data)
            views.append(visible_instances(frame.inst, tuple(p.view_size)))
        record = house_record(house, graph, scan, split, ctx.seed, views, p.pano_width, p.pano_height)
        ctx.write_text(f"houses/{scan}.json", record.dumps())
        if p.write_mesh:
            ctx.write_bytes(f"meshes/{scan}.glb", export_glb(house))
        episodes = make_episodes(house, graph, scan, rng, p.episodes_per_house, p.instructions_per_path)
        ctx.write_json(f"annotations/source/{scan}.json", episodes)
        n_edges = int(graph.adjacency.sum() // 2)
        return {"houses": 1, "rooms": len(house.rooms), "objects": len(house.objects), "viewpoints": len(graph.ids),
                "edges": n_edges, "edge_length_sum": float(graph.lengths().sum()), "episodes": len(episodes),
                "instructions": sum(len(e["instructions"]) for e in episodes)}

    def finish(self, ctx: TaskContext) -> dict[str, float]:
        # One file of every source house's seed episodes (train and held-out); each house's
        # split is in houses/<scan>.json, training stages keep the train houses, and the export
        # stage writes the per-split files (R2R_train.json, R2R_heldout.json) and scans.txt.
        scans = sorted(self.scans(), key=lambda item: (item[1] != "train", item[0]))
        merged = []
        for scan, _split in scans:
            episodes = read_json(ctx.root / "annotations" / "source" / f"{scan}.json")
            merged.extend(sorted(episodes, key=lambda e: e["path_id"]))
        for next_id, e in enumerate(merged):
            e["path_id"] = next_id
        ctx.write_text("annotations/R2R_source.json", json.dumps(merged))
        return {"source_episodes": len(merged)}
