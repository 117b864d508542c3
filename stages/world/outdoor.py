"""Outdoor and semi-outdoor places of procedural houses: porch, patio or deck, yard (a pool now
and then), garage and, on upper levels, balcony.

``attach`` adds them to a floor plan before it is furnished: each is a ``Room`` of its type lying
outside the footprint [0, width] x [0, depth], against the x = width or y = depth outer wall only
(the stair halls of ``stages.world.levels`` take the x = 0 and y = 0 walls), within that wall's
extent (so places on the two walls never meet) and joined to a room of the house by a ``Door`` in
the outer wall. Shares are about Matterport3D homes': most houses have some outdoor place.

The open places (``OPEN_TYPES``: patio, yard, balcony) have no ceiling and no walls, so a
panorama there shows the sky (``render``'s colour for rays that hit nothing) and the ground
(``ground_mesh``, a plane a little below the floor slabs, built on level 0 of every outdoor
house, so a balcony above a closed ground floor sees it too); a porch has a roof (a ceiling) on
posts, a garage is a closed room with a garage door and a car. Fences, railings, posts, the pool,
the car and the garage door are objects (``fixtures``), so they have instance ids and block
navigation like furniture (the pool's raised coping keeps edges off the water); the rest comes
from ``RULES`` as any room's furniture. The renderer lights outdoor surfaces by the sun as well
(``render.outdoor_triangles``).
"""
from __future__ import annotations

import numpy as np
import trimesh

from stages.world import shapes
from stages.world.layout import DOOR_MARGIN, EPS, GRID, Door, Layout, Room
from stages.world.materials import MaterialBank, outdoor_material

OUTDOOR_TYPES = frozenset({"porch", "patio", "yard", "balcony"})
"""Places without full walls: the sky and the ground show; the renderer lights them by the sun."""
OPEN_TYPES = frozenset({"patio", "yard", "balcony"})
"""... and without a ceiling."""

SHARES = {"porch": 0.3, "garage": 0.2, "patio": 0.35, "yard": 0.4, "balcony": 0.4}
POOL_SHARE = 1 / 3  # of yards: about 10% of houses
HOSTS = {
    "porch": ("entryway", "living room", "hallway", "kitchen"),
    "garage": ("kitchen", "laundry room", "hallway", "entryway"),
    "patio": ("living room", "kitchen", "dining room", "family room"),
    "yard": ("kitchen", "living room", "family room", "dining room", "hallway", "entryway"),
    "balcony": ("bedroom", "living room", "family room", "office", "hallway"),
}
# (along the wall lo, hi; out from it lo, hi) in metres
SIZES = {"porch": (2.4, 4.0, 1.6, 2.2), "garage": (3.8, 4.4, 6.2, 6.8), "patio": (3.0, 5.0, 2.6, 4.0),
         "yard": (6.0, 12.0, 5.0, 8.0), "balcony": (2.4, 4.0, 1.3, 1.8)}
GROUND_Z = -0.06  # top of the ground plane: below the floor slabs (-0.02), so never seen indoors
GROUND_MARGIN = 60.0  # the plane reaches this far past the footprint (the horizon's gap is ~1.5 deg)
FENCE_H = 1.1
RAIL_H = 1.0


def _snap(v: float) -> float:
    return round(round(v / GRID) * GRID, 3)


def _wall_rooms(layout: Layout, axis: str) -> list[tuple[Room, float, float]]:
    """The house's rooms on the outer wall x = width (axis "x") or y = depth, with their span on it."""
    coord = layout.width if axis == "x" else layout.depth
    out = []
    for r in layout.rooms:
        if r.type in OUTDOOR_TYPES or r.type == "garage":
            continue
        if axis == "x" and abs(r.x1 - coord) < EPS:
            out.append((r, r.y0, r.y1))
        elif axis == "y" and abs(r.y1 - coord) < EPS:
            out.append((r, r.x0, r.x1))
    return out


class _Sides:
    """What is taken along the two far walls: places already attached and doors in the wall."""

    def __init__(self, layout: Layout):
        self.layout = layout
        self.extent = {"x": layout.depth, "y": layout.width}
        self.taken = {"x": [], "y": []}
        for d in layout.doors:
            for ax in ("x", "y"):
                if d.axis == ax and abs(d.coord - (layout.width if ax == "x" else layout.depth)) < EPS:
                    self.taken[ax].append((d.s0 - 0.2, d.s1 + 0.2))

    def free(self, ax: str, s0: float, s1: float, ignore=None) -> bool:
        return 0.0 - EPS <= s0 and s1 <= self.extent[ax] + EPS and \
            all(not (s0 < b and a < s1) for a, b in self.taken[ax] if (a, b) != ignore)


def _room(layout: Layout, kind: str, ax: str, s0: float, s1: float, out: float) -> Room:
    c = layout.width if ax == "x" else layout.depth
    if ax == "x":
        return Room(len(layout.rooms), kind, c, s0, _snap(c + out), s1)
    return Room(len(layout.rooms), kind, s0, c, s1, _snap(c + out))


def _try_place(rng, layout: Layout, sides: _Sides, kind: str, door_w: float, door_kind: str) -> bool:
    """A place of ``kind`` against a host room on a far wall, with its door; False where none fits."""
    a_lo, a_hi, o_lo, o_hi = SIZES[kind]
    cands = [(ax, r, s0, s1) for ax in ("x", "y") for r, s0, s1 in _wall_rooms(layout, ax)
             if r.type in HOSTS[kind] and s1 - s0 >= door_w + 2 * DOOR_MARGIN]
    cands.sort(key=lambda c: HOSTS[kind].index(c[1].type) + rng.uniform(0, 2))
    for ax, host, h0, h1 in cands:
        extent = sides.extent[ax]
        along = min(_snap(rng.uniform(a_lo, a_hi)), _snap(extent))
        if along < a_lo - 0.6:
            continue
        # the door in the host's stretch of wall, the place around it
        d0 = _snap(rng.uniform(h0 + DOOR_MARGIN, max(h0 + DOOR_MARGIN, h1 - DOOR_MARGIN - door_w)))
        for _ in range(8):
            s0 = _snap(min(max(0.0, d0 + door_w / 2 - along * rng.uniform(0.2, 0.8)), extent - along))
            s1 = _snap(s0 + along)
            lo, hi = max(s0, h0) + DOOR_MARGIN, min(s1, h1) - DOOR_MARGIN - door_w
            if hi < lo - EPS or not sides.free(ax, s0, s1):
                continue
            d0 = _snap(min(max(d0, lo), hi))
            room = _room(layout, kind, ax, s0, s1, rng.uniform(o_lo, o_hi))
            layout.rooms.append(room)
            coord = layout.width if ax == "x" else layout.depth
            layout.doors.append(Door(len(layout.doors), (host.id, room.id), ax, coord, d0, _snap(d0 + door_w), door_kind))
            sides.taken[ax].append((s0, s1))
            return True
    return False


def _porch(rng, layout: Layout, sides: _Sides) -> bool:
    """A porch in front of the front door, which opens onto it (a doorway, no longer closed); a
    front door on a near wall moves to a far wall of a room that may have one."""
    fronts = [i for i, d in enumerate(layout.doors) if d.kind == "front"]
    if not fronts:
        return False
    i = fronts[0]
    d = layout.doors[i]
    host = layout.rooms[d.rooms[0]]
    on_far = {"x": layout.width, "y": layout.depth}.get(d.axis)
    own = (d.s0 - 0.2, d.s1 + 0.2)
    if on_far is None or abs(d.coord - on_far) > EPS:
        spots = [(ax, r, s0, s1) for ax in ("x", "y") for r, s0, s1 in _wall_rooms(layout, ax)
                 if r.type in HOSTS["porch"] and s1 - s0 >= d.width + 2 * DOOR_MARGIN]
        spots.sort(key=lambda c: HOSTS["porch"].index(c[1].type) + rng.uniform(0, 2))
        for ax, r, s0, s1 in spots:
            a = _snap(rng.uniform(s0 + DOOR_MARGIN, max(s0 + DOOR_MARGIN, s1 - DOOR_MARGIN - d.width)))
            if sides.free(ax, a - 0.2, a + d.width + 0.2):
                host, d = r, Door(d.id, (r.id, -1), ax, layout.width if ax == "x" else layout.depth, a, _snap(a + d.width), "front")
                own = None
                break
        else:
            return False
    a_lo, a_hi, o_lo, o_hi = SIZES["porch"]
    along = min(_snap(rng.uniform(a_lo, a_hi)), _snap(sides.extent[d.axis]))
    for _ in range(8):
        s0 = _snap(min(max(0.0, (d.s0 + d.s1) / 2 - along * rng.uniform(0.3, 0.7)), sides.extent[d.axis] - along))
        s1 = _snap(s0 + along)
        if s0 > d.s0 - DOOR_MARGIN or s1 < d.s1 + DOOR_MARGIN or not sides.free(d.axis, s0, s1, ignore=own):
            continue
        room = _room(layout, "porch", d.axis, s0, s1, rng.uniform(o_lo, o_hi))
        layout.rooms.append(room)
        # the door keeps its id: stair flights hold door ids of the plan
        layout.doors[i] = Door(d.id, (host.id, room.id), d.axis, d.coord, d.s0, d.s1, "door")
        if own is not None:
            sides.taken[d.axis].remove(own)
        sides.taken[d.axis].append((s0, s1))
        return True
    return False


def attach(rng: np.random.Generator, layout: Layout, level: int = 0) -> list[Room]:
    """Adds the outdoor places of one level's plan (upper levels: a balcony at most); returns them."""
    before = len(layout.rooms)
    sides = _Sides(layout)
    if level > 0:
        if rng.random() < SHARES["balcony"]:
            _try_place(rng, layout, sides, "balcony", 0.9, "door")
        return layout.rooms[before:]
    draws = {k: rng.random() < SHARES[k] for k in ("porch", "garage", "patio", "yard")}
    if draws["porch"]:
        _porch(rng, layout, sides)
    if draws["garage"]:
        _try_place(rng, layout, sides, "garage", 0.9, "door")
    if draws["patio"]:
        _try_place(rng, layout, sides, "patio", _snap(rng.uniform(1.4, 2.4)), "opening")
    if draws["yard"]:
        _try_place(rng, layout, sides, "yard", 0.9, "door")
    return layout.rooms[before:]


def covered_sides(room: Room, layout: Layout) -> set[int]:
    """RoomFurnisher side indices (x0, x1, y0, y1) of ``room`` that a garage stands against: not
    outer walls any more (no window into the garage)."""
    out = set()
    for g in layout.rooms:
        if g.type != "garage":
            continue
        if abs(room.x1 - g.x0) < EPS and room.y0 < g.y1 and g.y0 < room.y1:
            out.add(1)
        if abs(room.y1 - g.y0) < EPS and room.x0 < g.x1 and g.x0 < room.x1:
            out.add(3)
    return out


# ---------------------------------------------------------------- materials and the ground

FLOORS = {"yard": ("grass",), "patio": ("paving", "paving", "decking"), "porch": ("decking", "paving"),
          "balcony": ("decking", "paving"), "garage": ("concrete",)}


def materials(rng, layout: Layout, bank: MaterialBank, room_mats: dict[int, dict[str, int]]) -> None:
    """Outdoor floors (grass, paving, decking, concrete) in place of the indoor kinds."""
    for r in layout.rooms:
        if r.type in FLOORS:
            kind = str(rng.choice(FLOORS[r.type]))
            room_mats[r.id] = {**room_mats[r.id], "floor": bank.add(outdoor_material(rng, f"floor-{r.id}", kind))}


def extra_slots(rng, bank: MaterialBank) -> dict[str, int]:
    """Object material slots of outdoor things (water, a car's paint, hedge green): every house of
    an outdoor run has them, since the dreamer's truth looks object materials up by name."""
    hue = float(rng.choice([0.0, 0.6, 0.1, 0.33])) + float(rng.uniform(-0.03, 0.03))
    return {"water": bank.add(outdoor_material(rng, "obj-water", "water")),
            "car": bank.add(outdoor_material(rng, "obj-car", "car", hue=hue)),
            "hedge": bank.add(outdoor_material(rng, "obj-hedge", "grass"))}


def ground_material(rng, bank: MaterialBank) -> int:
    return bank.add(outdoor_material(rng, "ground", "grass"))


def ground_mesh(layout: Layout) -> trimesh.Trimesh:
    """One thin box under the whole plan and far around it."""
    m = GROUND_MARGIN
    w, d = layout.width + 2 * m, layout.depth + 2 * m
    return shapes.box(layout.width / 2, layout.depth / 2, GROUND_Z - 0.01, w, d, 0.02)


# ---------------------------------------------------------------- fixtures


def _house_side(room: Room, layout: Layout) -> int:
    """The RoomFurnisher side index (x0, x1, y0, y1) of ``room`` against the house: x0 for a place
    on the x = width wall, y0 for one on the y = depth wall."""
    return 0 if room.x0 >= layout.width - EPS else 2


def _open_sides(room: Room, layout: Layout) -> list[int]:
    """RoomFurnisher side indices of ``room`` not against the house."""
    return [k for k in range(4) if k != _house_side(room, layout)]


POST_INSET = 0.16
"""Metres from a porch's edges to its posts' centres: a 14 cm post stands inside the room's
walkable floor (``RoomFurnisher.floor_free`` keeps ``WALL_T`` free at every edge)."""


def _far_side(room: Room, layout: Layout) -> int:
    """The side of ``room`` opposite the house wall it stands against."""
    return _house_side(room, layout) + 1


def _side_line(room: Room, k: int) -> tuple[float, float, float, float, float]:
    """(cx, cy, length, yaw, inward offset sign) of side k: the object's local x runs along it."""
    if k < 2:
        c = room.x0 if k == 0 else room.x1
        return c, (room.y0 + room.y1) / 2, room.y1 - room.y0, np.pi / 2, 1.0 if k == 0 else -1.0
    c = room.y0 if k == 2 else room.y1
    return (room.x0 + room.x1) / 2, c, room.x1 - room.x0, 0.0, 1.0 if k == 2 else -1.0


def fence(rng, length: float, h: float = FENCE_H) -> list:
    """Boards between posts, along local x (centred), 5 cm deep at y = 0."""
    n = max(1, int(np.ceil(length / 2.0)))
    parts = [(None, shapes.box(-length / 2 + k * length / n, 0, h / 2 + 0.05, 0.08, 0.08, h + 0.1), "wood_dark") for k in range(n + 1)]
    parts.append((None, shapes.box(0, 0, 0.1 + (h - 0.1) / 2, length, 0.03, h - 0.1), "wood"))
    return parts


def railing(rng, length: float, h: float = RAIL_H) -> list:
    """A top rail on balusters 12 cm apart."""
    n = max(2, int(length / 0.12))
    parts = [(None, shapes.box(0, 0, h - 0.03, length, 0.06, 0.06), "metal"), (None, shapes.box(0, 0, 0.06, length, 0.04, 0.04), "metal")]
    parts += [(None, shapes.box(-length / 2 + (k + 0.5) * length / n, 0, h / 2, 0.025, 0.025, h - 0.06), "metal") for k in range(n)]
    return parts


def garage_door(rng, w: float = 2.4, h: float = 2.1) -> list:
    parts = [(None, shapes.box(0, 0.02, h / 2, w, 0.04, h), "white")]
    parts += [(None, shapes.box(0, 0.045, h * k / 5, w - 0.04, 0.012, 0.025), "metal") for k in range(1, 5)]
    return parts + [(None, shapes.box(0, 0.03, h + 0.05, w + 0.16, 0.06, 0.1), "white")]


def pool(rng) -> list:
    """A raised pool: coping 0.45 m high round water (not walked on: the coping blocks knee height)."""
    w, d, h, t = float(rng.uniform(3.0, 4.5)), float(rng.uniform(1.8, 2.6)), 0.45, 0.25
    parts = [(None, shapes.box(0, 0, 0.18, w - t, d - t, 0.36), "water")]
    for sx, sy, ex, ey in ((0, d / 2 - t / 4, w, t / 2), (0, -d / 2 + t / 4, w, t / 2),
                           (w / 2 - t / 4, 0, t / 2, d - t), (-w / 2 + t / 4, 0, t / 2, d - t)):
        parts.append((None, shapes.box(sx, sy, h / 2, ex, ey, h), "white"))
    return parts


def fixtures(rng, f, layout: Layout, height: float, new_id) -> None:
    """Fences, railings, porch posts, garage door and pool of room ``f.room`` (a RoomFurnisher)."""
    room = f.room
    if room.type in ("yard", "balcony"):
        cat, build = ("fence", fence) if room.type == "yard" else ("balcony_railing", railing)
        for k in _open_sides(room, layout):
            cx, cy, length, yaw, sign = _side_line(room, k)
            off = 0.04 * sign
            x, y = (cx + off, cy) if k < 2 else (cx, cy + off)
            f._commit(new_id(), cat, build(rng, length - 0.02), x, y, 0.0, yaw, floor=False)
    if room.type == "porch":
        # posts along the edge opposite the house, on the floor so that nothing is placed through them
        k = _far_side(room, layout)
        cx, cy, length, yaw, sign = _side_line(room, k)
        n = 2 if length < 3.2 else 3
        for j in range(n):
            s = -length / 2 + POST_INSET + j * (length - 2 * POST_INSET) / (n - 1)
            x, y = (cx - POST_INSET, cy + s) if k < 2 else (cx + s, cy - POST_INSET)
            f._commit(new_id(), "porch_post", [(None, shapes.box(0, 0, height / 2, 0.14, 0.14, height), "white")],
                      x, y, 0.0, 0.0, floor=True)
    if room.type == "garage":
        k = _far_side(room, layout)  # the garage door faces the car's nose
        _, _, s0, s1, _, _ = f.sides[k]
        w = min(2.6, s1 - s0 - 0.4)
        parts = garage_door(rng, w)
        x, y, z, yaw = f._against(k, parts, (s0 + s1) / 2)
        f._commit(new_id(), "garage_door", parts, x, y, z, yaw, side=k, floor=False)
        # the car along the garage, nose to the garage door, clear of the floor kept at the house door
        parts = car(rng)
        lo, hi = shapes.footprint(parts)
        back = 1.15 - lo[1]
        if _house_side(room, layout) == 0:
            x, y, yaw = room.x0 + back, (room.y0 + room.y1) / 2, -np.pi / 2
        else:
            x, y, yaw = (room.x0 + room.x1) / 2, room.y0 + back, 0.0
        f._commit(new_id(), "car", parts, x, y, 0.0, yaw)
    if room.type == "yard" and rng.random() < POOL_SHARE:
        f.place_center(new_id(), "pool", pool(rng))  # refused where it does not fit: the id stays unused


# ---------------------------------------------------------------- furniture


def car(rng) -> list:
    L, W = float(rng.uniform(4.1, 4.6)), float(rng.uniform(1.7, 1.85))
    parts = [(None, shapes.box(0, 0, 0.62, W, L, 0.62), "car"), (None, shapes.box(0, -0.2, 1.15, W - 0.12, L * 0.5, 0.45), "car"),
             (None, shapes.box(0, -0.2 + L * 0.25 + 0.005, 1.12, W - 0.2, 0.01, 0.35), "glass")]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append((None, shapes.cyl(sx * (W / 2 - 0.08), sy * (L / 2 - 0.75), 0.33, 0.33, 0.22, axis="x"), "black"))
    return parts


def patio_table(rng) -> list:
    r = float(rng.uniform(0.45, 0.6))
    return [(None, shapes.cyl(0, 0, 0.72, r, 0.03, sections=16), "white"), (None, shapes.cyl(0, 0, 0.36, 0.04, 0.7), "metal")]


def patio_chair(rng) -> list:
    s = 0.5
    return [(None, shapes.box(0, 0, 0.44, s, s, 0.04), "white"), (None, shapes.box(0, -s / 2 + 0.02, 0.72, s, 0.04, 0.55), "white")] + \
        shapes.legs(s, s, 0.42, r=0.02, inset=0.03, slot="metal")


def sun_lounger(rng) -> list:
    return [(None, shapes.box(0, 0.15, 0.32, 0.65, 1.5, 0.06), "fabric_accent"),
            (None, shapes.box(0, -0.7, 0.55, 0.65, 0.3, 0.5), "fabric_accent")] + shapes.legs(0.65, 1.9, 0.3, slot="white")


def grill(rng) -> list:
    return [(None, shapes.box(0, 0, 0.85, 0.9, 0.55, 0.3), "black"), (None, shapes.box(0, -0.05, 1.05, 0.9, 0.45, 0.12), "black")] + \
        shapes.legs(0.9, 0.55, 0.7, slot="metal")


def planter(rng) -> list:
    s = float(rng.uniform(0.8, 1.2))
    return [(None, shapes.box(0, 0, 0.25 * s, 0.5 * s, 0.5 * s, 0.5 * s), "terracotta"),
            (None, shapes.ball(0, 0, 0.7 * s, 0.33 * s), "leaf")]


def bush(rng) -> list:
    s = float(rng.uniform(0.6, 1.1))
    return [(None, shapes.ball(0, 0, 0.45 * s, 0.5 * s), "hedge"), (None, shapes.ball(0.25 * s, 0.1 * s, 0.4 * s, 0.4 * s), "hedge")]


def tree(rng) -> list:
    # under ~2.7 m: an upper level's balcony may stand over the yard
    h = float(rng.uniform(1.1, 1.3))
    return [(None, shapes.cyl(0, 0, h / 2, 0.1, h), "wood_dark"), (None, shapes.ball(0, 0, h + 0.5, 0.7), "leaf"),
            (None, shapes.ball(0.3, 0.2, h + 0.2, 0.5), "leaf")]


def bicycle(rng) -> list:
    wheels = [(None, shapes.cyl(0, y, 0.33, 0.33, 0.04, axis="x", sections=16), "black") for y in (-0.5, 0.5)]
    return wheels + [(None, shapes.box(0, 0, 0.6, 0.04, 1.0, 0.04), "metal"), (None, shapes.box(0, -0.1, 0.8, 0.2, 0.25, 0.05), "black"),
                     (None, shapes.box(0, 0.45, 0.95, 0.5, 0.04, 0.04), "metal")]


def lawn_mower(rng) -> list:
    return [(None, shapes.box(0, 0, 0.22, 0.5, 0.6, 0.3), "fabric_accent"), (None, shapes.box(0, -0.45, 0.6, 0.45, 0.04, 0.04), "black"),
            (None, shapes.box(0, -0.38, 0.4, 0.04, 0.2, 0.5), "black")]


def porch_swing(rng) -> list:
    w = float(rng.uniform(1.2, 1.6))
    return [(None, shapes.box(0, 0, 0.45, w, 0.55, 0.05), "wood"), (None, shapes.box(0, -0.25, 0.72, w, 0.05, 0.5), "wood"),
            (None, shapes.box(-w / 2, 0, 1.4, 0.03, 0.03, 1.9), "metal"), (None, shapes.box(w / 2, 0, 1.4, 0.03, 0.03, 1.9), "metal")]


def rocking_chair(rng) -> list:
    return [(None, shapes.box(0, 0, 0.45, 0.55, 0.55, 0.05), "wood"), (None, shapes.box(0, -0.26, 0.85, 0.55, 0.05, 0.8), "wood"),
            (None, shapes.box(-0.27, 0, 0.04, 0.04, 0.8, 0.06), "wood_dark"), (None, shapes.box(0.27, 0, 0.04, 0.04, 0.8, 0.06), "wood_dark")] + \
        shapes.legs(0.55, 0.5, 0.42, slot="wood")


def umbrella(rng) -> list:
    r = float(rng.uniform(1.0, 1.3))
    return [(None, shapes.cyl(0, 0, 0.8, 0.025, 1.6), "metal"), (None, shapes.cyl(0, 0, 1.55, r, 0.08, sections=16), "fabric_accent")]


def garage_shelf(rng) -> list:
    w = float(rng.uniform(1.0, 1.8))
    parts = [(None, shapes.box(0, 0, 0.1 + k * 0.55, w, 0.45, 0.03), "metal") for k in range(4)]
    return parts + shapes.legs(w, 0.45, 1.85, r=0.02, inset=0.02, slot="metal")


BUILDERS = {"car": car, "patio_table": patio_table, "patio_chair": patio_chair, "sun_lounger": sun_lounger, "grill": grill,
            "planter": planter, "bush": bush, "tree": tree, "bicycle": bicycle, "lawn_mower": lawn_mower,
            "porch_swing": porch_swing, "rocking_chair": rocking_chair, "umbrella": umbrella, "garage_shelf": garage_shelf}
for _cat, _build in BUILDERS.items():
    shapes.BUILDERS.setdefault(_cat, _build)

RULES: dict[str, list[tuple[str, int, int, str]]] = {
    "patio": [("patio_table", 1, 1, "center"), ("patio_chair", 2, 4, "around:patio_table"), ("umbrella", 0, 1, "on:patio_table"),
              ("grill", 0, 1, "wall"), ("sun_lounger", 0, 2, "wall"), ("planter", 1, 3, "corner")],
    "yard": [("tree", 1, 2, "corner"), ("bush", 2, 4, "wall"), ("sun_lounger", 0, 2, "wall"), ("planter", 0, 2, "corner"),
             ("patio_table", 0, 1, "center"), ("patio_chair", 0, 2, "around:patio_table"), ("lawn_mower", 0, 1, "wall")],
    "porch": [("porch_swing", 0, 1, "wall"), ("rocking_chair", 0, 2, "wall"), ("planter", 1, 2, "corner"), ("bench", 0, 1, "wall")],
    "garage": [("garage_shelf", 1, 2, "wall"), ("bicycle", 0, 1, "wall"), ("lawn_mower", 0, 1, "corner"),
               ("box", 0, 3, "corner")],
    "balcony": [("patio_chair", 1, 2, "wall"), ("planter", 1, 2, "corner"), ("patio_table", 0, 1, "center")],
}
LIT_TYPES = frozenset({"porch", "garage"})  # outdoor places with ceiling lights (under a roof)

