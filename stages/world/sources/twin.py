"""``world.source: twin``: the real Matterport3D graphs with procedural houses built around them.

A twin keeps a scan's navigation graph exactly (the simulator's connectivity file, less the
viewpoints not ``included``), so R2R's own paths and instructions apply to it: the train split's
scans are the source houses with ``R2R_<mp3d_train_split>`` as their seed episodes, the held-out
split's (val_unseen) the held-out houses with theirs; R2R's val_seen episodes, which lie in train
scans, are in neither file and so in no training (the R2R protocol). Around the graph
(``stages.world.twin``): levels, rooms, walls with doorways, stairs, floors and ceilings; REVERIE's
objects placed in 3-D from their boxes (``stages.world.twin_objects``), which also type the rooms;
the procedural houses' materials and lights, seeded per scan. The panoramas are rendered as the
procedural houses' are.

Reads ``world.connectivity``, ``world.r2r``, and where set ``world.reverie`` (the boxes, either
layout of ``schemas.reverie``) with ``world.category_mapping``; nothing else, nothing downloaded.
A REVERIE name missing from the mapping, or an object that cannot be placed or blocks an edge, is
skipped and counted in the stage's statistics (``objects_unmapped``, ``objects_unplaced``,
``objects_blocking``).
"""
from __future__ import annotations

from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d

from pipeline.config import ConfigError
from pipeline.stage import TaskContext
from schemas.connectivity import ConnectivityEntry, dump_connectivity
from schemas.errors import DataError
from schemas.house import EQUIRECT_CONVENTION, DoorRecord, HouseFile, ObjectRecord, PanoInfo, RoomRecord, ViewpointRecord
from schemas.layout import LAYOUT
from schemas.reverie import load_category_mapping, load_scan_boxes
from stages.world import shapes, twin
from stages.world.catalog import MPCAT40_INDEX
from stages.world.house import House, Soup, export_glb
from stages.world.layout import Layout
from stages.world.materials import OBJECT_SLOTS, MaterialBank, object_material
from stages.world.render import Renderer
from stages.world.sources.mp3d import Mp3dSource, kept_entries
from stages.world.sources.procedural import render_panoramas
from stages.world.twin_objects import NOT_PLACED, SHAPE_OF_CLASS, PlacedObject, place, room_type

SNAP = 0.15  # metres: an object whose bottom is this near its floor stands on it (the boxes put it there within their noise)
CAMERA_CLEAR = 0.3  # no object within this of a camera's column down to its floor


def twin_graph(entries: list[ConnectivityEntry]) -> twin.TwinGraph:
    """The included viewpoints of a connectivity file and the edges between them."""
    keep = [k for k, e in enumerate(entries) if e.included]
    pos = {k: i for i, k in enumerate(keep)}
    edges = sorted({(min(pos[k], pos[j]), max(pos[k], pos[j])) for k in keep
                    for j, u in enumerate(entries[k].unobstructed) if u and j in pos and j != k})
    return twin.TwinGraph([entries[k].image_id for k in keep], np.array([entries[k].position for k in keep], float),
                          np.array([entries[k].height for k in keep], float), np.array(edges, int).reshape(-1, 2))


def object_parts(obj: PlacedObject, rng: np.random.Generator) -> list:
    """The catalogue shape of the object's class, scaled into its box (world coordinates)."""
    parts = shapes.BUILDERS[SHAPE_OF_CLASS.get(obj.mpcat40, "box")](rng)
    lo, hi = shapes.footprint(parts)
    scale = obj.size / np.maximum(hi - lo, 1e-3)
    out = []
    for sub, mesh, slot in parts:
        m = mesh.copy()
        m.apply_translation(-(lo + hi) / 2)
        m.apply_scale(1.0) if np.allclose(scale, 1) else m.apply_transform(np.diag([*scale, 1.0]))
        m.apply_translation(obj.center)
        out.append((sub, m, slot))
    return out


def blocked(scene: o3d.t.geometry.RaycastingScene, graph: twin.TwinGraph) -> tuple[np.ndarray, np.ndarray]:
    """(E,) first triangle each edge's two walking lines hit before the far end (-1: clear), for the
    camera line and the line 1 m above the floors: what a person walking the edge passes through."""
    cams, floors = graph.cameras, graph.floors
    i, j = graph.edges[:, 0], graph.edges[:, 1]
    hits = []
    for a, b in ((cams[i], cams[j]), (np.c_[cams[i, :2], floors[i] + 1.0], np.c_[cams[j, :2], floors[j] + 1.0])):
        d = b - a
        length = np.linalg.norm(d, axis=1)
        rays = np.c_[a, d / np.maximum(length, 1e-9)[:, None]].astype(np.float32)
        out = scene.cast_rays(o3d.core.Tensor(rays))
        t, prim = out["t_hit"].numpy(), out["primitive_ids"].numpy().astype(np.int64)
        hits.append(np.where(t < length - 1e-3, prim, -1))
    return hits[0], hits[1]


def column_hits(scene: o3d.t.geometry.RaycastingScene, graph: twin.TwinGraph) -> np.ndarray:
    """(N,) first triangle between each camera and its floor below (-1: none): the camera must
    stand on its own floor, ``height`` below it."""
    cams = graph.cameras
    rays = np.c_[cams, np.zeros((len(cams), 2)), -np.ones(len(cams))].astype(np.float32)
    out = scene.cast_rays(o3d.core.Tensor(rays))
    t, prim = out["t_hit"].numpy(), out["primitive_ids"].numpy().astype(np.int64)
    return np.where(t < graph.heights - 0.02, prim, -1)


class TwinSource(Mp3dSource):
    """R2R's scans rebuilt as twins (see the module docstring)."""

    reads = "world.connectivity, world.r2r, world.reverie, world.category_mapping"
    writes = "connectivity/, panos/, meshes/, houses/, annotations/source/"

    @cached_property
    def mapping(self) -> dict[str, tuple[str, int]]:
        return load_category_mapping(self.p.category_mapping) if self.p.reverie else {}

    def check(self) -> None:
        """The folders and files a run needs, before its first house."""
        self._folder("connectivity")
        if self.p.reverie:
            self._folder("reverie")
            if not self.p.category_mapping:
                raise ConfigError("world.category_mapping is not set (world.reverie's names are mapped to mpcat40 with it)")
            self.mapping  # noqa: B018 (read now: a bad TSV stops before any house)
        for scan, _ in self.scans():
            if not self.connectivity_path(scan).is_file():
                raise DataError(self.connectivity_path(scan), scan, None,
                                f"R2R scan {scan} has no connectivity file in world.connectivity")

    def inputs(self, scan: str) -> list[Path]:
        files = [self.connectivity_path(scan), self.r2r_file(self.p.mp3d_train_split)]
        if self.p.mp3d_heldout_split:
            files.append(self.r2r_file(self.p.mp3d_heldout_split))
        if self.p.reverie:
            files += load_scan_boxes(self.p.reverie, scan)[1] + [Path(self.p.category_mapping)]
        return files

    # ------------------------------------------------------------ objects

    def _objects(self, scan: str, graph: twin.TwinGraph) -> tuple[list[PlacedObject], dict[str, int]]:
        counts = {"objects_reverie": 0, "objects_unmapped": 0, "objects_structure": 0, "objects_unplaced": 0,
                  "objects_triangulated": 0, "objects_single_view": 0, "objects_cut_boxes": 0}
        if not self.p.reverie:
            return [], counts
        found, _ = load_scan_boxes(self.p.reverie, scan)
        cameras = {vp: graph.cameras[k] for k, vp in enumerate(graph.ids)}
        placed = []
        for obj_id in sorted(found, key=lambda s: (len(s), s)):
            obj = found[obj_id]
            counts["objects_reverie"] += 1
            cls = self.mapping.get(obj.name.lower())
            if cls is None:
                counts["objects_unmapped"] += 1
                continue
            if cls[0] in NOT_PLACED:
                counts["objects_structure"] += 1
                continue
            p, _why = place(obj, cls[0], cameras)
            if p is None:
                counts["objects_unplaced"] += 1
                continue
            counts[f"objects_{p.method.replace(' ', '_').replace('-', '_')}"] += 1
            placed.append(p)
        return placed, counts

    # ------------------------------------------------------------ the house

    def build(self, ctx: TaskContext, scan: str, split: str) -> dict[str, float]:
        p = self.p
        rng = np.random.default_rng(ctx.seed)
        entries = self.connectivity(scan)
        out_entries = kept_entries(entries, {e.image_id for e in entries if e.included})
        if not out_entries:
            raise DataError(self.connectivity_path(scan), scan, "included", "no included viewpoint")
        graph = twin_graph(entries)
        objects, counts = self._objects(scan, graph)
        # Each object belongs to its nearest viewpoint's room, found before the rooms are typed.
        near = [int(np.argmin(np.linalg.norm(graph.cameras - o.center, axis=1))) for o in objects]

        def types(members, landings, corridors):
            out = []
            for vps, is_landing, is_corridor in zip(members, landings, corridors):
                mine = set(vps.tolist())
                found = [(o.name, o.mpcat40) for o, v in zip(objects, near) if v in mine]
                out.append(room_type(found, stairs=is_landing, hallway=is_corridor)[0])
            return out

        bank = MaterialBank()
        geo, kinds, mats, stairs = twin.build(graph, rng, bank, types)
        hue = float(rng.uniform(0, 1))
        slots = {slot: bank.add(object_material(rng, slot, hue)) for slot in OBJECT_SLOTS}
        objects, near, dropped = self._fit_to_house(objects, near, graph)
        counts["objects_blocking"] = dropped

        # Objects, steps and railings: each a piece the edge check can drop where it cuts an edge
        # (a step or railing only where it cuts another edge than its own staircase's).
        structure = list(geo.chunks)
        movable = []  # (kind, index, chunks, the edge it belongs to or -1)
        for k, (o, v) in enumerate(zip(objects, near)):
            r = int(geo.room[v])
            parts = twin.SoupParts()
            for sub, mesh, slot in object_parts(o, rng):
                parts.add_mesh(mesh, slots[slot], MPCAT40_INDEX.get(o.mpcat40, MPCAT40_INDEX["objects"]), k + 1, r)
            movable.append(("object", k, parts.chunks, -1))
        for k, (e, kind, mesh, mat, sem, r) in enumerate(stairs):
            parts = twin.SoupParts()
            parts.add_mesh(mesh, mat, sem, 0, r)
            movable.append((kind, k, parts.chunks, e))
        removed = {"object": 0, "step": 0, "railing": 0}
        for _ in range(8):
            chunks = structure + [c for m in movable for c in m[2]]
            owner = np.concatenate([np.full(len(c[0]), -1) for c in structure] +
                                   [np.full(len(c[0]), k) for k, m in enumerate(movable) for c in m[2]])
            scene = o3d.t.geometry.RaycastingScene()
            tris = np.concatenate([c[0] for c in chunks]).reshape(-1, 3)
            scene.add_triangles(o3d.core.Tensor(tris), o3d.core.Tensor(np.arange(len(tris), dtype=np.uint32).reshape(-1, 3)))
            h0, h1 = blocked(scene, graph)
            down = column_hits(scene, graph)
            culprits, stuck = {int(owner[t]) for t in down if t >= 0 and owner[t] >= 0}, set()
            cameras_blocked = int(((down >= 0) & (owner[np.maximum(down, 0)] < 0)).sum())
            for hits in (h0, h1):
                for e in np.flatnonzero(hits >= 0):
                    k = int(owner[hits[e]])
                    if k >= 0 and movable[k][3] != e:
                        culprits.add(k)
                    else:  # a wall or slab, or a staircase's own piece: the geometry is wrong there
                        stuck.add(int(e))
            if not culprits:
                break
            for k in culprits:
                removed[movable[k][0]] += 1
            movable = [m for k, m in enumerate(movable) if k not in culprits]
        edges_blocked = len(stuck)
        counts["objects_blocking"] += removed["object"]
        kept = [m for m in movable if m[0] == "object"]
        kept_objects = [(objects[m[1]], near[m[1]]) for m in kept]
        # Instance ids: 1.. in the order kept (the chunks carry the old index + 1).
        renumber = {m[1] + 1: n + 1 for n, m in enumerate(kept)}
        final = structure + [(c[0], c[1], c[2], np.full(len(c[3]), renumber[int(c[3][0])], np.uint16) if m[0] == "object" else c[3], c[4])
                             for m in movable for c in m[2]]
        soup = Soup(*twin.soup_arrays(final, bank))
        house = House(Layout(0.0, 0.0, [], []), geo.ceiling_height, [], bank, mats, twin.lights(geo, graph, rng), soup)

        ctx.write_text(ctx.out.connectivity_path(scan), dump_connectivity(out_entries))
        renderer = Renderer(house, nthreads=ctx.threads)
        views = render_panoramas(ctx, renderer, scan, graph.ids, graph.cameras, p)
        record = self._record(scan, split, ctx.seed, graph, geo, kinds, kept_objects, views)
        ctx.write_text(ctx.out.house_path(scan), record.check(LAYOUT.house_path(scan)).dumps())
        if p.write_mesh:
            ctx.write_bytes(ctx.out.mesh_path(scan), export_glb(house))
        episodes, dropped_eps = self.seed_episodes(scan, out_entries)
        ctx.write_json(ctx.out.source_episodes_path(scan), episodes)
        n_storeys = int((~geo.landing).sum())
        return {"houses": 1, "rooms": len(kinds), "objects": len(kept_objects), "viewpoints": len(graph.ids),
                "edges": len(graph.edges),
                "edge_length_sum": float(np.linalg.norm(graph.cameras[graph.edges[:, 0]] - graph.cameras[graph.edges[:, 1]], axis=1).sum()),
                "episodes": len(episodes), "instructions": sum(len(e["instructions"]) for e in episodes),
                "levels": n_storeys, "multi_level_houses": int(n_storeys > 1), "landings": int(geo.landing.sum()),
                "stair_edges": len(geo.stair_edges), "steps_dropped": removed["step"], "railings_dropped": removed["railing"],
                "edges_blocked": edges_blocked, "cameras_blocked": cameras_blocked, "triangles": len(soup.tris), **dropped_eps, **counts}

    def _fit_to_house(self, objects: list[PlacedObject], near: list[int], graph: twin.TwinGraph):
        """Objects stood on their floor, shrunk (twice at most) or dropped where they hold a camera
        or its column down to the floor; returns (objects, their viewpoints, how many dropped)."""
        cams, floors = graph.cameras, graph.floors
        kept, kept_near, dropped = [], [], 0
        for o, v in zip(objects, near):
            bottom = o.center[2] - o.size[2] / 2
            if abs(bottom - floors[v]) < SNAP:
                o.center[2] = floors[v] + o.size[2] / 2
            for _ in range(3):
                lo, hi = o.center - o.size / 2, o.center + o.size / 2
                dx = np.maximum(0, np.maximum(lo[0] - cams[:, 0], cams[:, 0] - hi[0]))
                dy = np.maximum(0, np.maximum(lo[1] - cams[:, 1], cams[:, 1] - hi[1]))
                column = (np.hypot(dx, dy) < CAMERA_CLEAR) & (lo[2] < cams[:, 2] + 0.2) & (hi[2] > floors)
                if not column.any():
                    kept.append(o)
                    kept_near.append(v)
                    break
                o.size[:2] *= 0.7
            else:
                dropped += 1
        return kept, kept_near, dropped

    def _record(self, scan, split, seed, graph, geo, kinds, objects, views) -> HouseFile:
        rooms = []
        for r, kind in enumerate(kinds):
            cells = geo.room_cells[r]
            if not len(cells):
                cells = graph.cameras[geo.room == r][:, :2]
            x0, y0 = cells.min(0) - twin.CELL / 2
            x1, y1 = cells.max(0) + twin.CELL / 2
            rooms.append(RoomRecord(id=r, type=kind, bbox=[round(float(x0), 4), round(float(y0), 4), round(float(x1), 4), round(float(y1), 4)],
                                    polygon=outline(cells, (x0, y0, x1, y1)), level=int(geo.room_level[r]),
                                    floor=round(float(np.median(graph.floors[geo.room == r])), 4)))
        doors = []
        for i, j in graph.edges:
            if geo.room[i] != geo.room[j]:
                mid = (graph.cameras[i, :2] + graph.cameras[j, :2]) / 2
                doors.append(DoorRecord(id=len(doors), rooms=[int(geo.room[i]), int(geo.room[j])],
                                        center=[round(float(mid[0]), 4), round(float(mid[1]), 4)],
                                        width=2 * twin.DOOR_HALF, kind="opening"))
        objs = [ObjectRecord(id=n + 1, category=o.name.lower().replace(" ", "_"), mpcat40=o.mpcat40,
                             mpcat40_index=MPCAT40_INDEX.get(o.mpcat40, MPCAT40_INDEX["objects"]), room=int(geo.room[v]),
                             center=[round(float(c), 4) for c in o.center], size=[round(float(s), 4) for s in o.size],
                             yaw=0.0, source_id=o.obj_id) for n, (o, v) in enumerate(objects)]
        vps = [ViewpointRecord(id=vp, room=int(geo.room[k]), doorway=-1, position=[round(float(c), 4) for c in graph.cameras[k]],
                               views=views[k]) for k, vp in enumerate(graph.ids)]
        return HouseFile(scan=scan, split=split, source="twin", seed=seed, ceiling_height=geo.ceiling_height,
                         camera_height=float(np.median(graph.heights)), rooms=rooms, doors=doors, objects=objs,
                         viewpoints=vps, pano=PanoInfo(width=self.p.pano_width, height=self.p.pano_height,
                                                       convention=EQUIRECT_CONVENTION))


def outline(cells: np.ndarray, bbox) -> list[list[float]]:
    """A room's floor outline (counter-clockwise): the largest contour of its cells."""
    x0, y0, x1, y1 = bbox
    nx = max(1, int(round((x1 - x0) / twin.CELL)))
    ny = max(1, int(round((y1 - y0) / twin.CELL)))
    mask = np.zeros((ny + 2, nx + 2), np.uint8)
    ix = np.clip(((cells[:, 0] - x0) / twin.CELL).astype(int), 0, nx - 1) + 1
    iy = np.clip(((cells[:, 1] - y0) / twin.CELL).astype(int), 0, ny - 1) + 1
    mask[iy, ix] = 1
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    poly = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(float) if contours else np.zeros((0, 2))
    if len(poly) < 3:
        return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    pts = [[round(float(x0 + (px - 1 + 0.5) * twin.CELL), 4), round(float(y0 + (py - 1 + 0.5) * twin.CELL), 4)] for px, py in poly]
    area = sum(ax * by - bx * ay for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1]))
    return pts if area > 0 else pts[::-1]
