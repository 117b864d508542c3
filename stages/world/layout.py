"""Floor plans: a rectangle footprint cut into rooms, room types, and doors between rooms.

Rooms are axis-aligned rectangles that tile the footprint. With enough rooms, a living zone is
cut off one end and the rest gets a central hallway so private rooms open onto it, as in most
real single-floor homes; otherwise rooms come from a plain binary space partition.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EPS = 1e-6
GRID = 0.1  # floor-plan coordinates snap to 10 cm
MIN_SIDE = 1.8
DOOR_MARGIN = 0.2  # free wall kept between a door and a room corner


@dataclass
class Room:
    id: int
    type: str
    x0: float
    y0: float
    x1: float
    y1: float
    floor: float = 0.0
    """Metres the room's floor stands above its level's floor: a raised room, a few steps up
    (``house.RAISED_STEPS``); 0 for all others."""

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return self.x0 + margin <= x <= self.x1 - margin and self.y0 + margin <= y <= self.y1 - margin


@dataclass
class Door:
    """An opening in the wall line ``axis = coord`` ('x': the wall is x = coord, running along y)."""

    id: int
    rooms: tuple[int, int]  # second is -1 for the outside
    axis: str
    coord: float
    s0: float
    s1: float
    kind: str  # "door", "opening" (wide, open plan) or "front" (closed front door)

    @property
    def width(self) -> float:
        return self.s1 - self.s0

    @property
    def center(self) -> tuple[float, float]:
        mid = (self.s0 + self.s1) / 2
        return (self.coord, mid) if self.axis == "x" else (mid, self.coord)


@dataclass
class Layout:
    width: float
    depth: float
    rooms: list[Room]
    doors: list[Door]


def _snap(v: float) -> float:
    return round(round(v / GRID) * GRID, 3)


def _split(rng, rect, axis=None):
    """Split (x0, y0, x1, y1) across its longer side, or None when too small."""
    x0, y0, x1, y1 = rect
    w, d = x1 - x0, y1 - y0
    if axis is None:
        axis = "x" if w >= d else "y"
    length = w if axis == "x" else d
    if length < 2 * MIN_SIDE:
        return None
    lo, hi = max(MIN_SIDE, 0.35 * length), min(length - MIN_SIDE, 0.65 * length)
    cut = _snap((x0 if axis == "x" else y0) + rng.uniform(lo, hi))
    if axis == "x":
        return (x0, y0, cut, y1), (cut, y0, x1, y1)
    return (x0, y0, x1, cut), (x0, cut, x1, y1)


def _partition(rng, rects: list, n: int) -> list:
    rects = list(rects)
    while len(rects) < n:
        areas = np.array([(r[2] - r[0]) * (r[3] - r[1]) for r in rects])
        order = np.argsort(-areas * rng.uniform(0.7, 1.3, len(rects)), kind="stable")
        for i in order:
            parts = _split(rng, rects[i])
            if parts:
                rects[i:i + 1] = list(parts)
                break
        else:
            break
    return rects


BIG_TYPES = ("living room", "kitchen", "bedroom")  # the three largest rooms, in this order
SMALL_TYPES = ("bathroom",)  # the first small room
# The other rooms' types are drawn by these weights, each type at most once a house but
# bedrooms and bathrooms. A house of eight rooms or more has one to three more big rooms (fewer
# have none) and up to four more small ones: the weights give a dining room to about one house in
# five, and each of Matterport3D's rarer region types to about one in seven (a home gym or a sauna
# fits a small room as well), so that 40 houses hold each of them a few times.
EXTRA_TYPES = {"dining room": 3.0, "bedroom": 2.0, "office": 0.8, "family room": 0.6, "library": 1.8,
               "lounge": 1.8, "rec room": 1.8, "tv room": 1.5, "bar": 1.8, "gym": 0.8, "spa": 0.8}
SMALL_EXTRA_TYPES = {"entryway": 3.0, "laundry room": 3.0, "closet": 3.0, "half bath": 2.0, "utility room": 2.0,
                     "bathroom": 1.0, "gym": 0.7, "spa": 0.7}
REPEATABLE = {"bedroom", "bathroom"}
PUBLIC = {"living room", "kitchen", "dining room", "family room", "hallway", "entryway", "lounge", "bar",
          "rec room", "tv room"}
SOCIAL = {"living room", "kitchen", "dining room", "entryway", "family room"}
LEISURE = {"lounge", "tv room", "rec room", "bar", "library"}  # family rooms of other names
WET = {"bathroom", "half bath", "spa"}


def _n_small(n: int) -> int:
    return 1 + (n >= 5) + (n >= 7) + (n >= 9) + (n >= 11)


def _carve_small(rng, rects: list, n_small: int, keep: int | None) -> list:
    """Cut ``n_small`` narrow rooms (bathrooms, closets) off the ends of the largest rooms."""
    rects = list(rects)
    carved = 0
    for _ in range(n_small):
        areas = [(r[2] - r[0]) * (r[3] - r[1]) if i != keep else -1 for i, r in enumerate(rects)]
        i = int(np.argmax(areas))
        x0, y0, x1, y1 = rects[i]
        along_x = (x1 - x0) >= (y1 - y0)
        length = (x1 - x0) if along_x else (y1 - y0)
        if length < 3.0 + 1.6:
            break
        strip = _snap(rng.uniform(1.6, max(1.6, min(2.4, length - 3.0))))
        if along_x:
            cut = x0 + strip if rng.random() < 0.5 else x1 - strip
            a, b = (x0, y0, cut, y1), (cut, y0, x1, y1)
        else:
            cut = y0 + strip if rng.random() < 0.5 else y1 - strip
            a, b = (x0, y0, x1, cut), (x0, cut, x1, y1)
        small, big = (a, b) if abs(cut - (x0 if along_x else y0) - strip) < EPS else (b, a)
        rects[i] = big
        rects.append(small)
        carved += 1
    return rects, carved


def _assign_types(rng, rects: list, hallway_index: int | None, n_small: int) -> list[str]:
    """Types by size: the last ``n_small`` rects are the carved small rooms."""
    others = [i for i in range(len(rects)) if i != hallway_index]
    big = [i for i in others if i < len(rects) - n_small]
    areas = {i: (rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1]) for i in big}
    types = ["hallway"] * len(rects)
    big_types = list(BIG_TYPES) + _draw_types(rng, EXTRA_TYPES, max(0, len(big) - len(BIG_TYPES)))
    small_types = list(SMALL_TYPES) + _draw_types(rng, SMALL_EXTRA_TYPES, max(0, n_small - len(SMALL_TYPES)), set(big_types))
    for k, i in enumerate(sorted(big, key=lambda i: (-areas[i], i))):
        types[i] = big_types[k]
    for k in range(n_small):
        types[len(rects) - n_small + k] = small_types[k]
    return types


def _draw_types(rng, weights: dict[str, float], n: int, taken=frozenset()) -> list[str]:
    names = list(weights)
    w = np.array([0.0 if t in taken - REPEATABLE else weights[t] for t in names])
    out = []
    for _ in range(n):
        k = int(rng.choice(len(names), p=w / w.sum()))
        out.append(names[k])
        if names[k] not in REPEATABLE:
            w[k] = 0.0
    return out


def _shared_wall(a: Room, b: Room):
    """(axis, coord, s0, s1) of the wall a and b share, or None."""
    for axis, (ca1, cb0, ca0, cb1) in (("x", (a.x1, b.x0, a.x0, b.x1)), ("y", (a.y1, b.y0, a.y0, b.y1))):
        for coord in ((ca1 if abs(ca1 - cb0) < EPS else None), (ca0 if abs(ca0 - cb1) < EPS else None)):
            if coord is None:
                continue
            if axis == "x":
                s0, s1 = max(a.y0, b.y0), min(a.y1, b.y1)
            else:
                s0, s1 = max(a.x0, b.x0), min(a.x1, b.x1)
            if s1 - s0 > EPS:
                return axis, coord, s0, s1
    return None


def _pair_cost(ta: str, tb: str) -> float:
    pair = {ta, tb}
    if "hallway" in pair:
        return 0.0
    if pair <= SOCIAL:
        return 0.2
    if pair <= SOCIAL | LEISURE:
        return 0.5
    if pair == {"bedroom", "closet"} or pair in ({"kitchen", "laundry room"}, {"kitchen", "utility room"},
                                                 {"laundry room", "utility room"}):
        return 0.3
    if pair in ({"bedroom", "bathroom"}, {"gym", "spa"}, {"spa", "bathroom"}):
        return 0.6
    if "closet" in pair or (pair & WET and pair & {"kitchen", "dining room", "bar"}):
        return 3.0
    return 1.5


def _place_door(rng, door_id, ia, ib, wall, kind, width) -> Door | None:
    axis, coord, s0, s1 = wall
    room = s1 - s0 - 2 * DOOR_MARGIN
    if room < width:
        return None
    start = _snap(s0 + DOOR_MARGIN + rng.uniform(0, room - width))
    start = min(max(start, s0 + DOOR_MARGIN), s1 - DOOR_MARGIN - width)
    return Door(door_id, (ia, ib), axis, coord, start, start + width, kind)


def _connect(rng, rooms: list[Room]) -> list[Door]:
    walls = {}
    for i in range(len(rooms)):
        for j in range(i + 1, len(rooms)):
            w = _shared_wall(rooms[i], rooms[j])
            if w and w[3] - w[2] >= 0.9 + 2 * DOOR_MARGIN:
                walls[(i, j)] = w
    cost = {p: _pair_cost(rooms[p[0]].type, rooms[p[1]].type) + rng.uniform(0, 1) for p in walls}
    parent = list(range(len(rooms)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    chosen = []
    for p in sorted(walls, key=lambda p: (cost[p], p)):
        ra, rb = find(p[0]), find(p[1])
        if ra != rb:
            parent[ra] = rb
            chosen.append(p)
    for p in sorted(walls):
        if p not in chosen and {rooms[p[0]].type, rooms[p[1]].type} <= PUBLIC and rng.random() < 0.5:
            chosen.append(p)
    doors = []
    for p in sorted(chosen):
        wall = walls[p]
        open_plan = {rooms[p[0]].type, rooms[p[1]].type} <= PUBLIC - {"hallway"}
        length = wall[3] - wall[2] - 2 * DOOR_MARGIN
        if open_plan and length >= 1.6 and rng.random() < 0.7:
            width, kind = _snap(rng.uniform(1.4, min(3.0, length))), "opening"
        else:
            width, kind = 0.9, "door"
        door = _place_door(rng, len(doors), p[0], p[1], wall, kind, width)
        if door:
            doors.append(door)
    return doors


def exterior_walls(room: Room, width: float, depth: float):
    """The room's sides on the house outline, as (axis, coord, s0, s1, inward normal)."""
    out = []
    if abs(room.x0) < EPS:
        out.append(("x", 0.0, room.y0, room.y1, (1.0, 0.0)))
    if abs(room.x1 - width) < EPS:
        out.append(("x", width, room.y0, room.y1, (-1.0, 0.0)))
    if abs(room.y0) < EPS:
        out.append(("y", 0.0, room.x0, room.x1, (0.0, 1.0)))
    if abs(room.y1 - depth) < EPS:
        out.append(("y", depth, room.x0, room.x1, (0.0, -1.0)))
    return out


def _front_door(rng, rooms: list[Room], doors: list[Door], width: float, depth: float) -> None:
    for wanted in ("entryway", "living room", "hallway", "kitchen"):
        for room in rooms:
            if room.type != wanted:
                continue
            walls = [w for w in exterior_walls(room, width, depth) if w[3] - w[2] >= 1.0 + 2 * DOOR_MARGIN]
            if walls:
                axis, coord, s0, s1, _ = walls[int(rng.integers(len(walls)))]
                door = _place_door(rng, len(doors), room.id, -1, (axis, coord, s0, s1), "front", 1.0)
                if door:
                    doors.append(door)
                    return


def _connected(n: int, doors: list[Door]) -> bool:
    adj = {i: set() for i in range(n)}
    for d in doors:
        if d.rooms[1] >= 0:
            adj[d.rooms[0]].add(d.rooms[1])
            adj[d.rooms[1]].add(d.rooms[0])
    seen, todo = {0}, [0]
    while todo:
        for j in adj[todo.pop()] - seen:
            seen.add(j)
            todo.append(j)
    return len(seen) == n


def make_layout(rng: np.random.Generator, n_rooms: int) -> Layout:
    """A floor plan of about ``n_rooms`` rooms whose doors connect every room."""
    for _ in range(20):
        area = n_rooms * rng.uniform(13.0, 19.0)
        aspect = rng.uniform(1.1, 1.8)
        width, depth = _snap(np.sqrt(area * aspect)), _snap(np.sqrt(area / aspect))
        hallway_index = None
        n_small = _n_small(n_rooms)
        n_big = n_rooms - n_small
        if n_rooms >= 6 and rng.random() < 0.75:
            a = _snap(width * rng.uniform(0.3, 0.42))
            hw = _snap(rng.uniform(1.3, 1.8))
            yc = _snap(depth / 2 + rng.uniform(-0.5, 0.5))
            n_big -= 1
            public = _partition(rng, [(0.0, 0.0, a, depth)], max(1, round(n_big * a / width)))
            lower, upper = (a, 0.0, width, yc - hw / 2), (a, yc + hw / 2, width, depth)
            private = _partition(rng, [lower, upper], max(2, n_big - len(public)))
            rects = public + [(a, yc - hw / 2, width, yc + hw / 2)] + private
            hallway_index = len(public)
        else:
            rects = _partition(rng, [(0.0, 0.0, width, depth)], n_big)
        rects, n_small = _carve_small(rng, rects, n_small, hallway_index)
        if len(rects) < min(4, n_rooms):
            continue
        rects = [tuple(_snap(v) for v in r) for r in rects]
        types = _assign_types(rng, rects, hallway_index, n_small)
        rooms = [Room(i, t, *r) for i, (t, r) in enumerate(zip(types, rects))]
        doors = _connect(rng, rooms)
        if not _connected(len(rooms), doors):
            continue
        _front_door(rng, rooms, doors, width, depth)
        return Layout(width, depth, rooms, doors)
    raise RuntimeError(f"could not lay out a connected house of {n_rooms} rooms")
