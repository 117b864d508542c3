"""``world.source: procedural``: furnished houses generated from the task seed, no external data.

Per house: the layout and furniture (``stages.world.house``), the navigation graph, panoramas
rendered at every viewpoint, the ground truth, a textured mesh and seed episodes with
instructions written from the ground truth. The same seed gives the same bytes.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.stage import TaskContext
from schemas.house import EQUIRECT_CONVENTION, DoorRecord, HouseFile, ObjectRecord, PanoInfo, RoomRecord, ViewpointRecord
from stages.world.catalog import CATEGORIES, mpcat40_index
from stages.world.house import House, export_glb
from stages.world.instructions import make_episodes
from stages.world.levels import procedural_house, visibility
from stages.world.navgraph import CAMERA_HEIGHT, NavGraph, line_of_sight
from stages.world.render import Renderer
from stages.world.views import visible_instances

VISIBLE_RANGE = 12.0  # metres: "visible" in connectivity = clear line of sight at eye height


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
    if house.room_level is not None:  # several levels: each room's level and floor, as the twins have them
        for rec, lv, r in zip(rooms, house.room_level, house.rooms):
            rec.level, rec.floor = int(lv), round(float(house.level_floor[lv] + r.floor), 4)
    elif any(r.floor > 0 for r in house.rooms):  # one level with a raised room: every room's floor
        for rec, r in zip(rooms, house.rooms):
            rec.floor = round(float(r.floor), 4)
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


def render_panoramas(ctx: TaskContext, renderer: Renderer, scan: str, ids, positions, p) -> list:
    """Render and write every viewpoint's panoramas (``panos/<scan>/``); returns each one's visible
    instances per view, for its house record."""
    views = []
    for i, vp in enumerate(ids):
        frame = renderer.pano(positions[i], p.pano_width, p.pano_height)
        for suffix, data in renderer.encode(frame, p.jpeg_quality).items():
            ctx.write_bytes(ctx.out.panos_dir(scan) / f"{vp}.{suffix}", data)
        views.append(visible_instances(frame.inst, tuple(p.view_size)))
    return views


class ProceduralSource:
    """Houses ``<scan_prefix>0000``..: the first ``num_train_houses`` train, the rest held out."""

    reads = "nothing (procedural source)"
    writes = "connectivity/, panos/, meshes/, houses/, annotations/source/"

    def __init__(self, params):
        self.p = params

    def scans(self) -> list[tuple[str, str]]:
        p = self.p
        n_train, n_held = p.num_train_houses, p.num_heldout_houses
        return [(f"{p.scan_prefix}{i:04d}", "train" if i < n_train else "heldout") for i in range(n_train + n_held)]

    def check(self) -> None:
        """Nothing to check: procedural houses need no external data."""

    def inputs(self, scan: str) -> list[Path]:
        return []

    def build(self, ctx: TaskContext, scan: str, split: str) -> dict[str, float]:
        p = self.p
        rng = np.random.default_rng(ctx.seed)
        # one core per worker when workers = cores
        house, renderer, graph = procedural_house(rng, p, threads=ctx.threads)
        if house.level_floor is None:
            visible = line_of_sight(renderer, graph.positions, VISIBLE_RANGE, heights=(CAMERA_HEIGHT,)) | graph.adjacency
        else:  # several levels: the line between the two cameras, wherever they stand
            visible = visibility(renderer, graph.positions, VISIBLE_RANGE) | graph.adjacency
        ctx.write_json(ctx.out.connectivity_path(scan), connectivity(graph, visible))
        views = render_panoramas(ctx, renderer, scan, graph.ids, graph.positions, p)
        record = house_record(house, graph, scan, split, ctx.seed, views, p.pano_width, p.pano_height)
        ctx.write_text(ctx.out.house_path(scan), record.dumps())
        if p.write_mesh:
            ctx.write_bytes(ctx.out.mesh_path(scan), export_glb(house))
        episodes = make_episodes(house, graph, scan, rng, p.episodes_per_house, p.instructions_per_path)
        ctx.write_json(ctx.out.source_episodes_path(scan), episodes)
        n_edges = int(graph.adjacency.sum() // 2)
        extra = {}
        if house.level_floor is not None:
            e = graph.edges()
            floor = graph.positions[:, 2] - CAMERA_HEIGHT
            extra = {"levels": len(house.level_floor), "multi_level_houses": 1,
                     "stair_edges": int((np.abs(floor[e[:, 0]] - floor[e[:, 1]]) > 0.5).sum())}
        return {**extra, "houses": 1, "rooms": len(house.rooms), "objects": len(house.objects), "viewpoints": len(graph.ids),
                "edges": n_edges, "edge_length_sum": float(graph.lengths().sum()), "episodes": len(episodes),
                "instructions": sum(len(e["instructions"]) for e in episodes)}
