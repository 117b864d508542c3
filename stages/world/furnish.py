"""Placing objects in a room by room-type rules: against walls, in the centre, on or beside a
parent object, mounted on walls and on the ceiling.

A rule is (category, min count, max count, placement). Placements: "wall", "corner", "center",
"ceiling", "mounted:<bottom z>", "on:<parent>", "beside:<parent>", "around:<parent>",
"front:<parent>", "above:<parent>:<bottom z>", "flank:<parent>". Parents are the last placed
object of that category in the room; a rule whose parent is missing places nothing.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from stages.world import shapes
from stages.world.layout import EPS, Door, Room

WALL_T = 0.06  # each room's wall slab; two rooms back to back make a 12 cm wall
DOOR_H = 2.1
CLEARANCE = 0.35  # free floor kept around floor objects, for walking and viewpoints
PASSAGE = 0.3  # half the width of floor a person (and a navigation edge) needs to pass
PASSAGE_CELL = 0.1  # grid of the passage check
PASSAGE_SHARE = 0.75  # the doors' part of the free floor must hold at least this share of it

RULES: dict[str, list[tuple[str, int, int, str]]] = {
    "living room": [("rug", 0, 1, "center"), ("sofa", 1, 1, "wall"), ("tv_stand", 1, 1, "wall"), ("tv", 1, 1, "on:tv_stand"),
                    ("coffee_table", 1, 1, "center"), ("armchair", 0, 2, "wall"), ("fireplace", 0, 1, "wall"),
                    ("bookshelf", 0, 1, "wall"), ("floor_lamp", 0, 1, "corner"), ("plant", 1, 2, "corner"),
                    ("picture", 1, 2, "mounted:1.3")],
    "family room": [("sofa", 1, 1, "wall"), ("tv_stand", 1, 1, "wall"), ("tv", 1, 1, "on:tv_stand"),
                    ("armchair", 0, 1, "wall"), ("exercise_bike", 0, 1, "wall"), ("bookshelf", 0, 1, "wall"),
                    ("plant", 0, 2, "corner"), ("floor_lamp", 0, 1, "corner"), ("picture", 0, 2, "mounted:1.3")],
    "kitchen": [("counter", 1, 2, "wall"), ("sink", 1, 1, "on:counter"), ("upper_cabinet", 1, 1, "above:counter:1.5"),
                ("stove", 1, 1, "wall"), ("refrigerator", 1, 1, "corner"), ("kitchen_island", 0, 1, "center"),
                ("stool", 0, 3, "around:kitchen_island"), ("plant", 0, 1, "corner"), ("picture", 0, 1, "mounted:1.4")],
    "dining room": [("dining_table", 1, 1, "center"), ("dining_chair", 4, 6, "around:dining_table"),
                    ("dresser", 0, 1, "wall"), ("plant", 0, 2, "corner"), ("picture", 1, 2, "mounted:1.3")],
    "bedroom": [("bed", 1, 1, "wall"), ("nightstand", 1, 2, "beside:bed"), ("table_lamp", 1, 1, "on:nightstand"),
                ("wardrobe", 0, 1, "wall"), ("dresser", 0, 1, "wall"), ("rug", 0, 1, "front:bed"), ("desk", 0, 1, "wall"),
                ("dining_chair", 0, 1, "front:desk"), ("plant", 0, 1, "corner"), ("picture", 1, 2, "mounted:1.3"),
                ("mirror", 0, 1, "mounted:1.0")],
    "bathroom": [("toilet", 1, 1, "wall"), ("vanity", 1, 1, "wall"), ("mirror", 1, 1, "above:vanity:1.15"),
                 ("bathtub", 0, 1, "corner"), ("shower", 0, 1, "corner"), ("towel", 1, 2, "mounted:0.9"),
                 ("plant", 0, 1, "corner")],
    "hallway": [("picture", 1, 3, "mounted:1.3"), ("bench", 0, 1, "wall"), ("plant", 0, 1, "corner"),
                ("wall_shelf", 0, 1, "mounted:1.4")],
    "office": [("desk", 1, 1, "wall"), ("monitor", 1, 1, "on:desk"), ("office_chair", 1, 1, "front:desk"),
               ("bookshelf", 1, 2, "wall"), ("whiteboard", 0, 1, "mounted:1.0"), ("armchair", 0, 1, "corner"),
               ("exercise_bike", 0, 1, "wall"), ("plant", 0, 1, "corner")],
    "laundry room": [("washer", 1, 1, "wall"), ("dryer", 1, 1, "beside:washer"), ("laundry_basket", 1, 1, "corner"),
                     ("wall_shelf", 0, 1, "above:washer:1.4"), ("box", 0, 2, "corner")],
    "entryway": [("bench", 1, 1, "wall"), ("coat_rack", 0, 1, "corner"), ("rug", 0, 1, "center"),
                 ("plant", 0, 1, "corner"), ("mirror", 0, 1, "mounted:1.0"), ("picture", 0, 1, "mounted:1.3")],
    "closet": [("clothes", 1, 2, "wall"), ("box", 0, 3, "corner"), ("wall_shelf", 0, 1, "mounted:1.9")],
}

NO_FLOOR = {"tv", "sink", "monitor", "table_lamp", "picture", "mirror", "towel", "whiteboard", "upper_cabinet",
            "wall_shelf", "ceiling_light", "window", "curtain", "rug", "front_door", "door"}


@dataclass
class Placed:
    id: int
    category: str
    room: int
    parts: list
    x: float
    y: float
    z: float
    yaw: float
    side: int = -1  # index of the wall it stands against
    lo: np.ndarray = field(default_factory=lambda: np.zeros(3))  # world AABB
    hi: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length: float = 0.0


def yaw_facing(n) -> float:
    """The yaw that turns the object's front (+y) to the direction n."""
    return float(np.arctan2(-n[0], n[1]))


def world_aabb(parts, x, y, z, yaw):
    lo, hi = shapes.footprint(parts)
    corners = np.array([[a, b] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])])
    c, s = np.cos(yaw), np.sin(yaw)
    xy = corners @ np.array([[c, s], [-s, c]]) + (x, y)
    return np.array([xy[:, 0].min(), xy[:, 1].min(), z + lo[2]]), np.array([xy[:, 0].max(), xy[:, 1].max(), z + hi[2]])


class RoomFurnisher:
    """Places the objects of one room, keeping floor and wall space free where needed."""

    def __init__(self, room: Room, doors: list[Door], height: float, house_w: float, house_d: float, rng):
        self.room, self.height, self.rng = room, height, rng
        t = WALL_T
        r = room
        # sides: (axis, coord of inner face, s0, s1, inward normal, boundary coord)
        self.sides = [("x", r.x0 + t, r.y0 + t, r.y1 - t, (1.0, 0.0), r.x0), ("x", r.x1 - t, r.y0 + t, r.y1 - t, (-1.0, 0.0), r.x1),
                      ("y", r.y0 + t, r.x0 + t, r.x1 - t, (0.0, 1.0), r.y0), ("y", r.y1 - t, r.x0 + t, r.x1 - t, (0.0, -1.0), r.y1)]
        self.exterior = [abs(s[5]) < EPS or abs(s[5] - (house_w if s[0] == "x" else house_d)) < EPS for s in self.sides]
        self.floor: list[tuple[np.ndarray, np.ndarray, int]] = []  # (lo, hi, object id or -1)
        self.wall: dict[int, list[tuple[float, float, float, float]]] = {k: [] for k in range(4)}  # s0, s1, z0, z1
        self.doors = [d for d in doors if room.id in d.rooms]
        for d in self.doors:
            k = self.side_of(d)
            self.wall[k].append((d.s0 - 0.12, d.s1 + 0.12, 0.0, height))
            ax, coord, s0, s1, n, _ = self.sides[k]
            a, b = d.s0 - 0.15, d.s1 + 0.15
            far = coord + n[0 if ax == "x" else 1] * 1.0
            c0, c1 = min(coord, far), max(coord, far)
            lo, hi = (np.array([c0, a, 0]), np.array([c1, b, 3])) if ax == "x" else (np.array([a, c0, 0]), np.array([b, c1, 3]))
            self.floor.append((lo, hi, -1))
        self.placed: list[Placed] = []
        self.blockers: list[tuple[np.ndarray, np.ndarray]] = []  # footprints of floor objects
        self._passable = self.passable(self.blockers)

    def side_of(self, d: Door) -> int:
        for k, s in enumerate(self.sides):
            if s[0] == d.axis and abs(s[5] - d.coord) < EPS:
                return k
        raise ValueError("door not on this room's walls")

    # -- checks
    def floor_free(self, lo, hi, ignore=()) -> bool:
        r, t = self.room, WALL_T
        if lo[0] < r.x0 + t - EPS or lo[1] < r.y0 + t - EPS or hi[0] > r.x1 - t + EPS or hi[1] > r.y1 - t + EPS:
            return False
        for flo, fhi, oid in self.floor:
            if oid in ignore:
                continue
            if lo[0] < fhi[0] and flo[0] < hi[0] and lo[1] < fhi[1] and flo[1] < hi[1]:
                return False
        return True

    def wall_free(self, k, s0, s1, z0, z1) -> bool:
        return all(not (s0 < b and a < s1 and z0 < d and c < z1) for a, b, c, d in self.wall[k])

    # -- placing
    def passable(self, blockers) -> bool:
        """The room's doors are joined by floor at least 2 * PASSAGE wide, which holds most of
        the room's free floor: no object cuts the room in two (a bed across a narrow bedroom
        would leave half of it, and the rooms beyond it, unreachable)."""
        r, t, c = self.room, WALL_T, PASSAGE_CELL
        xs = np.arange(r.x0 + t + PASSAGE, r.x1 - t - PASSAGE + EPS, c)
        ys = np.arange(r.y0 + t + PASSAGE, r.y1 - t - PASSAGE + EPS, c)
        if not len(xs) or not len(ys) or not self.doors:
            return True
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        free = np.ones(gx.shape, dtype=bool)
        for lo, hi in blockers:
            dx = np.maximum(np.maximum(lo[0] - gx, gx - hi[0]), 0.0)
            dy = np.maximum(np.maximum(lo[1] - gy, gy - hi[1]), 0.0)
            free &= dx * dx + dy * dy >= PASSAGE * PASSAGE
        labels, _ = ndimage.label(free)
        at_doors = set()
        for d in self.doors:  # the free cell nearest a spot a step inside each door
            ax, coord, _, _, n, _ = self.sides[self.side_of(d)]
            mid, step = (d.s0 + d.s1) / 2, coord + n[0 if ax == "x" else 1] * (PASSAGE + 0.15)
            px, py = (step, mid) if ax == "x" else (mid, step)
            near = np.hypot(gx - px, gy - py) <= PASSAGE + c
            at_doors.add(int(labels[near].max()) if near.any() else 0)
        if len(at_doors) != 1 or 0 in at_doors:
            return False
        return (labels == at_doors.pop()).sum() >= PASSAGE_SHARE * free.sum()

    def _commit(self, obj_id, category, parts, x, y, z, yaw, side=-1, floor=True, ignore=(), length=0.0):
        lo, hi = world_aabb(parts, x, y, z, yaw)
        if floor:
            pad = np.array([CLEARANCE * 0.3, CLEARANCE * 0.3, 0])
            if not self.floor_free(lo, hi, ignore) :
                return None
            # Refuse an object that makes a passable room impassable (one that already was not,
            # a cramped closet, stays furnishable).
            after = self.passable(self.blockers + [(lo, hi)])
            if self._passable and not after:
                return None
            self._passable = after
            self.blockers.append((lo, hi))
            self.floor.append((lo - pad, hi + pad, obj_id))
        p = Placed(obj_id, category, self.room.id, parts, x, y, z, yaw, side, lo, hi, length)
        if side >= 0:
            ax = self.sides[side][0]
            s0, s1 = (lo[1], hi[1]) if ax == "x" else (lo[0], hi[0])
            self.wall[side].append((s0, s1, lo[2], hi[2]))
        self.placed.append(p)
        return p

    def _against(self, k, parts, s, z=0.0):
        ax, coord, _, _, n, _ = self.sides[k]
        lo, _ = shapes.footprint(parts)
        off = -lo[1] + 0.005
        if ax == "x":
            return coord + n[0] * off, s, z, yaw_facing(n)
        return s, coord + n[1] * off, z, yaw_facing(n)

    def _span(self, parts):
        lo, hi = shapes.footprint(parts)
        return hi[0] - lo[0]

    def place_wall(self, oid, cat, parts, corner=False, z=0.0, floor=True, tries=25):
        w = self._span(parts)
        lo, hi = shapes.footprint(parts)
        tall = hi[2] - lo[2] > 1.0
        for _ in range(tries):
            k = int(self.rng.integers(4))
            _, _, s0, s1, _, _ = self.sides[k]
            if s1 - s0 < w + 0.02:
                continue
            if corner:
                s = s0 + w / 2 + 0.01 if self.rng.random() < 0.5 else s1 - w / 2 - 0.01
            else:
                s = float(self.rng.uniform(s0 + w / 2, s1 - w / 2))
            if not self.wall_free(k, s - w / 2, s + w / 2, z + lo[2], z + (hi[2] if (tall or not floor) else 0.9)):
                continue
            x, y, zz, yaw = self._against(k, parts, s, z)
            p = self._commit(oid, cat, parts, x, y, zz, yaw, side=k, floor=floor)
            if p:
                return p
        return None

    def place_center(self, oid, cat, parts, floor=True):
        r = self.room
        cx, cy = r.center
        yaw = 0.0 if (r.x1 - r.x0 >= r.y1 - r.y0) else np.pi / 2
        lo0, hi0 = world_aabb(parts, 0.0, 0.0, 0.0, yaw)
        for k in range(30):
            if k < 10:
                x, y = cx + float(self.rng.uniform(-0.4, 0.4)), cy + float(self.rng.uniform(-0.4, 0.4))
            else:  # anywhere that leaves a walkway round the object
                m = 2 * CLEARANCE + WALL_T
                x = float(self.rng.uniform(r.x0 + m - lo0[0], max(r.x0 + m - lo0[0], r.x1 - m - hi0[0])))
                y = float(self.rng.uniform(r.y0 + m - lo0[1], max(r.y0 + m - lo0[1], r.y1 - m - hi0[1])))
            lo, hi = lo0 + (x, y, 0), hi0 + (x, y, 0)
            if floor and not self.floor_free(lo - 2 * CLEARANCE, hi + 2 * CLEARANCE):
                continue
            p = self._commit(oid, cat, parts, x, y, 0.0, yaw, floor=floor)
            if p:
                return p
        return None

    def parent(self, cat):
        for p in reversed(self.placed):
            if p.category == cat:
                return p
        return None

    def place_related(self, oid, cat, parts, how, parent, z=0.0, index=0):
        c, s = np.cos(parent.yaw), np.sin(parent.yaw)
        fwd, tan = np.array([-s, c]), np.array([c, s])
        plo, phi = shapes.footprint(parent.parts)
        if how == "on":
            off = 0.0
            if parent.category == "counter":
                off = float(self.rng.uniform(-max(parent.length / 2 - 0.45, 0), max(parent.length / 2 - 0.45, 0)))
            xy = np.array([parent.x, parent.y]) + tan * off + fwd * (0.0 if cat != "monitor" else 0.05)
            return self._commit(oid, cat, parts, xy[0], xy[1], parent.hi[2], parent.yaw, floor=False)
        if how == "beside":
            w = self._span(parts)
            for sign in ([1, -1] if index % 2 == 0 else [-1, 1]):
                off = sign * ((phi[0] - plo[0]) / 2 + w / 2 + 0.05)
                xy = np.array([parent.x, parent.y]) + tan * off + fwd * ((plo[1] - shapes.footprint(parts)[0][1]) + 0.0)
                p = self._commit(oid, cat, parts, xy[0], xy[1], 0.0, parent.yaw, side=parent.side, ignore=(parent.id,))
                if p:
                    return p
            return None
        if how == "front":
            depth = phi[1]
            xy = np.array([parent.x, parent.y]) + fwd * (depth + (0.3 if cat != "rug" else 0.2))
            yaw = parent.yaw + np.pi if cat != "rug" else parent.yaw
            if cat == "rug":
                xy = np.array([parent.x, parent.y]) + fwd * 0.3
            return self._commit(oid, cat, parts, xy[0], xy[1], 0.0, yaw, floor=cat != "rug", ignore=(parent.id,))
        if how == "around":
            half_w, half_d = (phi[0] - plo[0]) / 2, (phi[1] - plo[1]) / 2
            slots = [(-half_w * 0.5, -half_d - 0.2, 0.0), (half_w * 0.5, -half_d - 0.2, 0.0),
                     (-half_w * 0.5, half_d + 0.2, np.pi), (half_w * 0.5, half_d + 0.2, np.pi),
                     (-half_w - 0.2, 0.0, -np.pi / 2), (half_w + 0.2, 0.0, np.pi / 2)]
            if cat == "stool":
                slots = [(x, y, a) for x, y, a in slots[2:4]] + [(0.0, half_d + 0.2, np.pi)]
            for lx, ly, a in slots[index:] + slots[:index]:
                xy = np.array([parent.x, parent.y]) + tan * lx + fwd * ly
                p = self._commit(oid, cat, parts, xy[0], xy[1], 0.0, parent.yaw + a, ignore=(parent.id,) + tuple(q.id for q in self.placed if q.category == cat))
                if p:
                    return p
            return None
        if how == "above":
            if parent.side < 0:
                return None
            x, y = parent.x, parent.y
            ax, coord, _, _, n, _ = self.sides[parent.side]
            off = -shapes.footprint(parts)[0][1] + 0.005
            if ax == "x":
                x = coord + n[0] * off
            else:
                y = coord + n[1] * off
            return self._commit(oid, cat, parts, x, y, z, parent.yaw, side=parent.side, floor=False)
        if how == "flank":
            # curtains either side of a window, hanging from above it to the floor
            w = (phi[0] - plo[0]) / 2 + 0.2
            off = w if index % 2 == 0 else -w
            xy = np.array([parent.x, parent.y]) + tan * off + fwd * 0.02
            return self._commit(oid, cat, parts, xy[0], xy[1], 0.02, parent.yaw, floor=False)
        raise ValueError(f"unknown placement {how!r}")
