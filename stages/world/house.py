"""A procedural house: layout, furniture, materials, lights, and its triangle soup.

Everything derives from one numpy Generator, so a seed fixes the house down to the byte.
Geometry is kept as a triangle soup with per-triangle material, mpcat40 class, instance id and
room id; the renderer and the GLB export both read it.
"""
from __future__ import annotations

import io
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from stages.world import outdoor as outdoors
from stages.world import shapes
from stages.world.catalog import CATEGORIES, MPCAT40_INDEX, mpcat40_index
from stages.world.furnish import DOOR_H, NO_FLOOR, RULES, WALL_T, Placed, RoomFurnisher, yaw_facing
from stages.world.layout import EPS, Door, Layout, Room, make_layout
from stages.world.materials import OBJECT_SLOTS, MaterialBank, object_material, surface_material

MAX_LIGHTS = 3
SURFACE_EDGE = 0.5  # metres: longest triangle edge on walls, floors and ceilings
OBJECT_EDGE = 0.8


@dataclass
class Soup:
    """Triangles with their attributes; vertices are not shared (each triangle owns three)."""

    tris: np.ndarray  # (T, 3, 3) float32
    uvs: np.ndarray  # (T, 3, 2) float32, texture tiles (world metres / tile size)
    material: np.ndarray  # (T,) int32
    sem: np.ndarray  # (T,) uint16 mpcat40 index
    inst: np.ndarray  # (T,) uint16 instance id, 0 = walls, floors, ceilings
    room: np.ndarray  # (T,) int16


@dataclass
class House:
    layout: Layout
    height: float
    objects: list[Placed]
    bank: MaterialBank
    room_materials: dict[int, dict[str, int]]
    lights: np.ndarray  # (R, MAX_LIGHTS, 4): x, y, z, intensity (0 = no light)
    soup: Soup
    # houses of several levels (stages.world.levels): each room's level and each level's floor (m)
    room_level: list[int] | None = None
    level_floor: list[float] | None = None

    @property
    def rooms(self) -> list[Room]:
        return self.layout.rooms

    @property
    def doors(self) -> list[Door]:
        return self.layout.doors

    def room_at(self, x: float, y: float) -> int:
        for r in self.rooms:
            if r.contains(x, y):
                return r.id
        return -1


class SoupBuilder:
    def __init__(self, bank: MaterialBank):
        self.bank = bank
        self.chunks: list[tuple] = []

    def add(self, mesh: trimesh.Trimesh, material: int, sem: int, inst: int, room: int, max_edge: float = 0.0) -> None:
        if max_edge > 0:
            # large surfaces are cut finer so per-vertex lighting can follow the light falloff
            v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge)
            mesh = trimesh.Trimesh(v, f, process=False)
        tris = mesh.triangles.astype(np.float32)
        self.chunks.append((tris, box_uvs(tris, mesh.face_normals, self.bank.materials[material].tile_m),
                            material, sem, inst, room))

    def build(self) -> Soup:
        n = [len(c[0]) for c in self.chunks]
        rep = lambda k, dt: np.repeat(np.array([c[k] for c in self.chunks], dtype=dt), n)  # noqa: E731
        return Soup(np.concatenate([c[0] for c in self.chunks]), np.concatenate([c[1] for c in self.chunks]),
                    rep(2, np.int32), rep(3, np.uint16), rep(4, np.uint16), rep(5, np.int16))


def box_uvs(tris: np.ndarray, normals: np.ndarray, tile_m: float) -> np.ndarray:
    """World-space UVs by projecting each triangle on the plane its normal is closest to.

    Textures keep their real size on every surface and show the same in the renderer and in
    the exported mesh, which gets these UVs with a repeating sampler.
    """
    axis = np.argmax(np.abs(normals), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # x-facing: (y, z); y-facing: (x, z); z: (x, y)
    uv = np.take_along_axis(tris, np.repeat(keep[:, None, :], 3, axis=1), axis=2)
    return (uv / tile_m).astype(np.float32)


FLOOR_KINDS = {
    "bathroom": ("tiles", "tiles", "stone"), "kitchen": ("tiles", "stone", "planks"), "laundry room": ("tiles", "stone"),
    "entryway": ("stone", "tiles", "planks"), "bedroom": ("carpet", "planks", "planks"), "closet": ("carpet", "planks"),
    "office": ("carpet", "planks"), "family room": ("carpet", "planks"),
}
WALL_KINDS = {"bathroom": ("tiles", "paint"), "kitchen": ("paint", "paint", "tiles"), "living room": ("paint", "paint", "paint", "stone")}


def _materials(rng, rooms: list[Room], bank: MaterialBank) -> dict[int, dict[str, int]]:
    main_floor = bank.add(surface_material(rng, "floor-main", str(rng.choice(["planks", "planks", "stone", "tiles"])), "floor"))
    main_wall = bank.add(surface_material(rng, "wall-main", "paint", "wall"))
    main_ceiling = bank.add(surface_material(rng, "ceiling-main", "paint", "ceiling"))
    out = {}
    for r in rooms:
        kinds = FLOOR_KINDS.get(r.type)
        floor = main_floor if kinds is None else bank.add(surface_material(rng, f"floor-{r.id}", str(rng.choice(kinds)), "floor"))
        wkinds = WALL_KINDS.get(r.type, ("paint",))
        wall = main_wall if (r.type in ("hallway", "living room", "dining room") and rng.random() < 0.6) else \
            bank.add(surface_material(rng, f"wall-{r.id}", str(rng.choice(wkinds)), "wall"))
        ceiling = main_ceiling if rng.random() < 0.8 else bank.add(surface_material(rng, f"ceiling-{r.id}", "paint", "ceiling"))
        out[r.id] = {"floor": floor, "wall": wall, "ceiling": ceiling}
    return out


def _wall_pieces(room: Room, doors: list[Door], height: float):
    """Boxes (lo, hi) of the room's wall slabs, with the door openings cut out (in a raised room
    ``DOOR_H`` above its own floor)."""
    t = WALL_T
    sides = [("x", room.x0, room.x0, room.x0 + t, room.y0, room.y1), ("x", room.x1, room.x1 - t, room.x1, room.y0, room.y1),
             ("y", room.y0, room.y0, room.y0 + t, room.x0, room.x1), ("y", room.y1, room.y1 - t, room.y1, room.x0, room.x1)]
    out = []
    for ax, coord, a0, a1, s0, s1 in sides:
        holes = sorted((d.s0, d.s1) for d in doors if room.id in d.rooms and d.axis == ax and abs(d.coord - coord) < EPS)
        spans, cur = [], s0
        for h0, h1 in holes:
            spans.append((cur, h0, 0.0, height))
            spans.append((h0, h1, min(DOOR_H + room.floor, height), height))
            cur = h1
        spans.append((cur, s1, 0.0, height))
        for b0, b1, z0, z1 in spans:
            if b1 - b0 < EPS:
                continue
            lo, hi = ((a0, b0, z0), (a1, b1, z1)) if ax == "x" else ((b0, a0, z0), (b1, a1, z1))
            out.append((np.array(lo), np.array(hi)))
    return out


def _door_frame(d: Door) -> list:
    f, depth = 0.05, 2 * WALL_T + 0.04
    w = d.width
    parts = [(None, shapes.box(-w / 2 + f / 2, 0, DOOR_H / 2, f, depth, DOOR_H), "white"),
             (None, shapes.box(w / 2 - f / 2, 0, DOOR_H / 2, f, depth, DOOR_H), "white"),
             (None, shapes.box(0, 0, DOOR_H - f / 2, w, depth, f), "white")]
    return parts


def _to_world(mesh: trimesh.Trimesh, x, y, z, yaw) -> trimesh.Trimesh:
    m = mesh.copy()
    m.apply_transform(trimesh.transformations.rotation_matrix(yaw, (0, 0, 1)))
    m.apply_translation((x, y, z))
    return m


MOUNTED_FLOOR_Z = 0.9
"""A wall-mounted object whose bottom is below this stands in the way of floor furniture."""


def furnish(rng, layout: Layout, height: float) -> list[Placed]:
    objects: list[Placed] = []
    next_id = [1]

    def new_id():
        next_id[0] += 1
        return next_id[0] - 1

    for d in layout.doors:
        if d.kind == "front":
            continue
        cx, cy = d.center
        yaw = 0.0 if d.axis == "y" else np.pi / 2
        parts = _door_frame(d)
        from stages.world.furnish import world_aabb
        lo, hi = world_aabb(parts, cx, cy, 0.0, yaw)
        objects.append(Placed(new_id(), "door", d.rooms[0], parts, cx, cy, 0.0, yaw, -1, lo, hi))
    for room in layout.rooms:
        f = RoomFurnisher(room, layout.doors, height, layout.width, layout.depth, rng)
        for k in outdoors.covered_sides(room, layout):
            f.exterior[k] = False  # against a garage
        for d in f.doors:
            if d.kind == "front":
                k = f.side_of(d)
                n = f.sides[k][4]
                cx, cy = d.center
                parts = shapes.front_door(rng, d.width)
                f._commit(new_id(), "front_door", parts, cx, cy, 0.0, yaw_facing(n), side=-1, floor=False)
        open_air = room.type in outdoors.OUTDOOR_TYPES
        if open_air or room.type == "garage":
            outdoors.fixtures(rng, f, layout, height, new_id)
        if room.type not in ("closet", "hallway", "garage") and not open_air:
            for k in range(4):
                if not f.exterior[k] or rng.random() < 0.35:
                    continue
                ax, coord, s0, s1, n, _ = f.sides[k]
                w = float(rng.uniform(0.8, 1.6))
                if s1 - s0 < w + 0.8:
                    continue
                s = float(rng.uniform(s0 + w / 2 + 0.35, s1 - w / 2 - 0.35))
                if not f.wall_free(k, s - w / 2 - 0.3, s + w / 2 + 0.3, 0.9, 2.1):
                    continue
                parts = shapes.window(rng, w, 1.2)
                x, y, z, yaw = f._against(k, parts, s, 0.9)
                win = f._commit(new_id(), "window", parts, x, y, z, yaw, side=k, floor=False)
                if win and rng.random() < 0.6:
                    for i in range(2):
                        f.place_related(new_id(), "curtain", shapes.curtain(rng), "flank", win, index=i)
        for cat, lo_n, hi_n, how in (RULES[room.type] if room.type in RULES else outdoors.RULES[room.type]):
            count = int(rng.integers(lo_n, hi_n + 1))
            for i in range(count):
                oid = next_id[0]
                if cat in ("counter", "upper_cabinet"):
                    length = _counter_length(rng, f) if cat == "counter" else getattr(f.parent("counter"), "length", 0.0)
                    if length <= 0:
                        break
                    parts = getattr(shapes, cat)(rng, length)
                elif cat == "rug":
                    parts = shapes.rug(rng, float(rng.uniform(1.4, 2.4)), float(rng.uniform(1.0, 1.8)))
                else:
                    parts = shapes.BUILDERS[cat](rng)
                floor = cat not in NO_FLOOR
                kind, _, arg = how.partition(":")
                if kind == "wall":
                    p = f.place_wall(oid, cat, parts, floor=floor)
                elif kind == "corner":
                    p = f.place_wall(oid, cat, parts, corner=True, floor=floor)
                elif kind == "center":
                    p = f.place_center(oid, cat, parts, floor=floor)
                elif kind == "mounted":
                    # low on the wall (a radiator, a towel rack by the toilet) it takes floor space:
                    # furniture placed later against that wall must not pass through it
                    p = f.place_wall(oid, cat, parts, z=float(arg), floor=float(arg) < MOUNTED_FLOOR_Z)
                else:
                    pcat, _, z = arg.partition(":")
                    parent = f.parent(pcat)
                    p = f.place_related(oid, cat, parts, kind, parent, z=float(z or 0.0), index=i) if parent else None
                if p is not None and cat in shapes.HANGING:  # the rod on up to this room's ceiling
                    p.parts.append((None, shapes.cyl(0, 0, (shapes.HANG_TOP + height) / 2, 0.012, height - shapes.HANG_TOP + 0.01,
                                                     sections=6), "metal"))
                if p is not None:
                    if cat == "counter":
                        p.length = float(shapes.footprint(parts)[1][0] * 2)
                    next_id[0] += 1
        # ceiling lights: one per ~12 m2, spread along the room's long axis (the sky lights the rest)
        if open_air and room.type not in outdoors.LIT_TYPES:
            objects.extend(f.placed)
            continue
        n_lights = int(np.clip(round(room.area / 12.0), 1, MAX_LIGHTS))
        long_x = room.x1 - room.x0 >= room.y1 - room.y0
        for k in range(n_lights):
            fpos = (k + 0.5) / n_lights
            x = room.x0 + (room.x1 - room.x0) * (fpos if long_x else 0.5)
            y = room.y0 + (room.y1 - room.y0) * (0.5 if long_x else fpos)
            f._commit(new_id(), "ceiling_light", shapes.ceiling_light(rng), x, y, height - 0.06, 0.0, floor=False)
        objects.extend(f.placed)
    return objects


def _counter_length(rng, f: RoomFurnisher) -> float:
    longest = max(s[3] - s[2] for s in f.sides)
    return float(np.clip(rng.uniform(0.45, 0.75) * longest, 1.2, 3.2))


def _lights(rooms: list[Room], objects: list[Placed], rng) -> np.ndarray:
    lights = np.zeros((len(rooms), MAX_LIGHTS, 4), dtype=np.float32)
    count = [0] * len(rooms)
    for o in objects:
        if o.category == "ceiling_light" and count[o.room] < MAX_LIGHTS:
            lights[o.room, count[o.room]] = (o.x, o.y, o.z - 0.15, rng.uniform(0.8, 1.1))
            count[o.room] += 1
    return lights


def generate_house(rng: np.random.Generator, min_rooms: int = 4, max_rooms: int = 12, outdoor: bool = False,
                   raised: float = 0.0) -> House:
    """A furnished, textured house of ``min_rooms``..``max_rooms`` rooms drawn from ``rng``; with
    ``outdoor``, outdoor places too, and with chance ``raised`` a raised room (``house_from_layout``)."""
    n_rooms = int(rng.integers(min_rooms, max_rooms + 1))
    return house_from_layout(rng, make_layout(rng, n_rooms), outdoor=outdoor, raised=raised)


# ---------------------------------------------------------------- raised rooms (a few steps up)
RAISED_TYPES = frozenset({"living room", "dining room", "family room", "tv room", "lounge", "library", "rec room", "office"})
"""Room types that may stand a few steps up from the rooms round them (a split-level house)."""
RAISED_STEPS = 2
"""Steps up into a raised room, each ``STEP_RISE`` high: 0.36 m, less than a stair segment
(``lexicon.STAIR_CLIMB_M``), so the instructions say "go up the two steps", not "go upstairs"."""
STEP_RISE = 0.18
"""Metres a step rises: the raised rooms' and the stairs' (``twin`` builds its flights with it)."""
STEP_RUN = 0.3  # depth of the step in front of each doorway of a raised room
RAISED_MIN_HEIGHT = 2.7
"""Ceilings at least this high only: a raised room keeps the level's ceiling, 0.36 m nearer."""


def _pick_raised(rng: np.random.Generator, layout: Layout, objects: list[Placed], height: float) -> int | None:
    """A room of ``RAISED_TYPES`` whose every doorway leads to another indoor room, whose things
    all fit under the ceiling once lifted, drawn evenly; None where there is none."""
    rise = RAISED_STEPS * STEP_RISE
    if height < RAISED_MIN_HEIGHT:
        return None
    ok = []
    for r in layout.rooms:
        doors = [d for d in layout.doors if r.id in d.rooms]
        if r.type not in RAISED_TYPES or not doors:
            continue
        # a door to outside (-1: the front door, a stair hall's) or to an outdoor place
        if any(min(d.rooms) < 0 or _beyond(layout, d, r).type in outdoors.OUTDOOR_TYPES for d in doors):
            continue
        if any(o.room == r.id and not _hung(o, height) and o.hi[2] + rise > height - 0.02 for o in objects):
            continue
        ok.append(r.id)
    return ok[int(rng.integers(len(ok)))] if ok else None


def _beyond(layout: Layout, door: Door, room: Room) -> Room:
    """The room on the other side of an inner ``door`` of ``room``."""
    return layout.rooms[door.rooms[0] + door.rooms[1] - room.id]


def _hung(o: Placed, height: float) -> bool:
    """Hung from the ceiling (a lamp, a fan): it stays where it is when its room's floor is raised."""
    return o.category == "door" or o.hi[2] >= height - 0.05


def _raise(layout: Layout, objects: list[Placed], room_id: int, height: float) -> list[Placed]:
    """The plan with room ``room_id`` ``RAISED_STEPS`` steps up, and the objects with its things lifted."""
    rise = round(RAISED_STEPS * STEP_RISE, 4)
    layout.rooms[room_id] = replace(layout.rooms[room_id], floor=rise)
    lift = np.array([0.0, 0.0, rise])
    return [replace(o, z=o.z + rise, lo=o.lo + lift, hi=o.hi + lift) if o.room == room_id and not _hung(o, height)
            else o for o in objects]


def _raised_steps(builder: "SoupBuilder", layout: Layout, room: Room, floor_mat: int) -> None:
    """A raised room's floor (a block up to its floor height, whose edges are the risers) and one
    intermediate step in front of each doorway, on the lower side; all of the room (its floor's
    material, so a dreamt room's floor texture covers its steps too)."""
    t = WALL_T
    builder.add(shapes.box(*room.center, (room.floor - 0.02) / 2, room.x1 - room.x0, room.y1 - room.y0, room.floor + 0.02),
                floor_mat, MPCAT40_INDEX["floor"], 0, room.id, SURFACE_EDGE)
    for k in range(1, RAISED_STEPS):
        top = room.floor * k / RAISED_STEPS
        for d in layout.doors:
            if room.id not in d.rooms:
                continue
            other = _beyond(layout, d, room)
            sign = 1.0 if other.center[0 if d.axis == "x" else 1] > d.coord else -1.0  # towards the lower room
            depth = t + STEP_RUN * (RAISED_STEPS - k)
            n = d.coord + sign * depth / 2
            x, y, wx, wy = (n, (d.s0 + d.s1) / 2, depth, d.width) if d.axis == "x" else ((d.s0 + d.s1) / 2, n, d.width, depth)
            builder.add(shapes.box(x, y, (top - 0.02) / 2, wx, wy, top + 0.02), floor_mat, MPCAT40_INDEX["stairs"], 0, room.id, SURFACE_EDGE)


def house_from_layout(rng: np.random.Generator, layout: Layout, height: float | None = None,
                      outdoor: bool = False, level: int = 0, raised: float = 0.0) -> House:
    """The furnished, textured house of a floor plan (``generate_house`` less the plan's drawing);
    its ceiling height drawn from ``rng`` unless given. With ``outdoor``, the plan first gets its
    outdoor places (``outdoor.attach``: on an upper ``level`` a balcony at most) and, on level 0,
    the ground plane round the house; without, the house is the plan as drawn (no outdoor place, no
    ground, no sun). With chance ``raised`` one room of ``RAISED_TYPES`` stands ``RAISED_STEPS``
    steps up (``Room.floor``), its things with it; at 0 nothing is drawn for it, so such a house is
    the one it always was."""
    if outdoor:
        outdoors.attach(rng, layout, level)
    if height is None:
        height = float(np.round(rng.uniform(2.5, 2.9), 2))
    bank = MaterialBank()
    room_mats = _materials(rng, layout.rooms, bank)
    hue = float(rng.uniform(0, 1))
    slots = {slot: bank.add(object_material(rng, slot, hue)) for slot in OBJECT_SLOTS}
    if outdoor:
        outdoors.materials(rng, layout, bank, room_mats)
        slots.update(outdoors.extra_slots(rng, bank))
    objects = furnish(rng, layout, height)
    if raised > 0 and rng.random() < raised:
        up = _pick_raised(rng, layout, objects, height)
        if up is not None:
            objects = _raise(layout, objects, up, height)
    builder = SoupBuilder(bank)
    for r in layout.rooms:
        mats = room_mats[r.id]
        if r.floor > 0:
            _raised_steps(builder, layout, r, mats["floor"])
        else:
            builder.add(shapes.box(*r.center, -0.01, r.x1 - r.x0, r.y1 - r.y0, 0.02), mats["floor"], MPCAT40_INDEX["floor"], 0, r.id, SURFACE_EDGE)
        if r.type in outdoors.OPEN_TYPES:
            continue  # no ceiling, no walls: the sky and the ground show
        builder.add(shapes.box(*r.center, height + 0.01, r.x1 - r.x0, r.y1 - r.y0, 0.02), mats["ceiling"], MPCAT40_INDEX["ceiling"], 0, r.id, SURFACE_EDGE)
        if r.type in outdoors.OUTDOOR_TYPES:
            continue  # a porch: its roof on posts (``outdoor.fixtures``)
        for lo, hi in _wall_pieces(r, layout.doors, height):
            builder.add(trimesh.creation.box(hi - lo, trimesh.transformations.translation_matrix((lo + hi) / 2)),
                        mats["wall"], MPCAT40_INDEX["wall"], 0, r.id, SURFACE_EDGE)
    if outdoor and level == 0:
        # not subdivided: lit by the sky alone, it needs no per-vertex falloff
        builder.add(outdoors.ground_mesh(layout), outdoors.ground_material(rng, bank), MPCAT40_INDEX["floor"], 0, -1)
    for o in objects:
        main = mpcat40_index(o.category)
        for sub, mesh, slot in o.parts:
            sem = mpcat40_index(sub) if sub else main
            builder.add(_to_world(mesh, o.x, o.y, o.z, o.yaw), slots[slot], sem, o.id, o.room, OBJECT_EDGE)
    # sub-parts that are objects of their own (pillows) get fresh instance ids
    objects = _split_subparts(objects, builder)
    return House(layout, height, objects, bank, room_mats, _lights(layout.rooms, objects, rng), builder.build())


def _split_subparts(objects: list[Placed], builder: SoupBuilder) -> list[Placed]:
    next_id = max((o.id for o in objects), default=0) + 1
    out = []
    k = 0  # chunk cursor: structure chunks come first
    n_struct = len(builder.chunks) - sum(len(o.parts) for o in objects)
    k = n_struct
    for o in objects:
        out.append(o)
        for sub, mesh, _ in o.parts:
            if sub:
                chunk = builder.chunks[k]
                builder.chunks[k] = chunk[:4] + (next_id,) + chunk[5:]
                lo = chunk[0].reshape(-1, 3).min(0)
                hi = chunk[0].reshape(-1, 3).max(0)
                out.append(Placed(next_id, sub, o.room, [], float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), float(lo[2]), o.yaw, -1, lo, hi))
                next_id += 1
            k += 1
    return out


def export_glb(house: House) -> bytes:
    """The house as a binary glTF: one mesh per material, each with its texture image."""
    from PIL import Image

    soup = house.soup
    scene = trimesh.Scene()
    for m in np.unique(soup.material):
        sel = soup.material == m
        tris = soup.tris[sel].reshape(-1, 3)
        faces = np.arange(len(tris)).reshape(-1, 3)
        mat = house.bank.materials[int(m)]
        visual = trimesh.visual.TextureVisuals(
            uv=soup.uvs[sel].reshape(-1, 2),
            material=trimesh.visual.material.SimpleMaterial(image=Image.fromarray(mat.texture), name=mat.name))
        mesh = trimesh.Trimesh(vertices=tris, faces=faces, visual=visual, process=False)
        scene.add_geometry(mesh, geom_name=mat.name, node_name=mat.name)
    buf = io.BytesIO()
    scene.export(buf, file_type="glb")
    return buf.getvalue()


__all__ = ["House", "Soup", "generate_house", "house_from_layout", "export_glb", "CATEGORIES"]
