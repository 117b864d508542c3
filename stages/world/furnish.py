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
                    ("picture", 1, 2, "mounted:1.3"),
                    ("chandelier", 0, 1, "center"), ("side_table", 0, 1, "beside:sofa"), ("end_table", 0, 1, "beside:armchair"),
                    ("record_player", 0, 1, "on:end_table"), ("firewood", 0, 1, "beside:fireplace"), ("piano", 0, 1, "wall"),
                    ("piano_bench", 1, 1, "front:piano"), ("grandfather_clock", 0, 1, "wall"), ("vase", 0, 1, "corner"),
                    ("statue", 0, 1, "corner"), ("display_case", 0, 1, "wall"), ("fish_tank", 0, 1, "wall"),
                    ("painting", 0, 1, "mounted:1.2"), ("wall_clock", 0, 1, "mounted:1.8"), ("radiator", 0, 1, "mounted:0.12"),
                    ("dog_bed", 0, 1, "corner"), ("sofa_chair", 0, 1, "wall"), ("bonsai", 0, 1, "on:side_table"),
                    ("basket", 0, 1, "corner")],
    "family room": [("rug", 0, 1, "center"), ("sofa", 1, 1, "wall"), ("tv_stand", 1, 1, "wall"), ("tv", 1, 1, "on:tv_stand"),
                    ("armchair", 0, 1, "wall"), ("exercise_bike", 0, 1, "wall"), ("bookshelf", 0, 1, "wall"),
                    ("plant", 0, 2, "corner"), ("floor_lamp", 0, 1, "corner"), ("picture", 0, 2, "mounted:1.3"),
                    ("speaker", 0, 2, "beside:tv_stand"), ("end_table", 0, 1, "beside:sofa"), ("recliner", 0, 1, "wall"),
                    ("bean_bag", 0, 1, "corner"), ("ottoman", 0, 1, "center"), ("ceiling_fan", 0, 1, "center"),
                    ("loveseat", 0, 1, "wall"), ("aquarium", 0, 1, "wall"), ("guitar", 0, 1, "corner"), ("drums", 0, 1, "corner"),
                    ("dog_bed", 0, 1, "corner"), ("poster", 0, 1, "mounted:1.2"), ("wall_clock", 0, 1, "mounted:1.8")],
    "kitchen": [("counter", 1, 2, "wall"), ("sink", 1, 1, "on:counter"), ("upper_cabinet", 1, 1, "above:counter:1.5"),
                ("stove", 1, 1, "wall"), ("refrigerator", 1, 1, "corner"), ("kitchen_island", 0, 1, "center"),
                ("stool", 0, 3, "around:kitchen_island"), ("plant", 0, 1, "corner"), ("picture", 0, 1, "mounted:1.4"),
                ("range_hood", 0, 1, "above:stove:1.6"), ("kettle", 0, 1, "on:stove"), ("dishwasher", 0, 1, "beside:counter"),
                ("microwave", 0, 1, "on:counter"), ("coffee_maker", 0, 1, "on:counter"), ("toaster", 0, 1, "on:counter"),
                ("fruit_bowl", 0, 1, "on:kitchen_island"), ("oven", 0, 1, "wall"), ("pantry", 0, 1, "wall"), ("hutch", 0, 1, "wall"),
                ("high_chair", 0, 1, "wall"), ("trash_can", 0, 1, "corner"), ("cart", 0, 1, "wall"), ("flowerpot", 0, 1, "corner"),
                ("spice_rack", 0, 1, "mounted:1.3"), ("wall_clock", 0, 1, "mounted:1.9"), ("calendar", 0, 1, "mounted:1.3")],
    "dining room": [("dining_table", 1, 1, "center"), ("dining_chair", 4, 6, "around:dining_table"),
                    ("dresser", 0, 1, "wall"), ("plant", 0, 2, "corner"), ("picture", 1, 2, "mounted:1.3"),
                    ("chandelier", 0, 1, "center"), ("flower_vase", 0, 1, "on:dining_table"), ("china_cabinet", 0, 1, "wall"),
                    ("sideboard", 0, 1, "wall"), ("candelabra", 0, 1, "on:sideboard"), ("buffet", 0, 1, "wall"),
                    ("high_chair", 0, 1, "wall"), ("dining_bench", 0, 1, "wall"), ("painting", 0, 1, "mounted:1.2"),
                    ("wall_clock", 0, 1, "mounted:1.8")],
    "bedroom": [("bed", 1, 1, "wall"), ("nightstand", 1, 2, "beside:bed"), ("table_lamp", 1, 1, "on:nightstand"),
                ("wardrobe", 0, 1, "wall"), ("dresser", 0, 1, "wall"), ("rug", 0, 1, "front:bed"), ("desk", 0, 1, "wall"),
                ("dining_chair", 0, 1, "front:desk"), ("plant", 0, 1, "corner"), ("picture", 1, 2, "mounted:1.3"),
                ("mirror", 0, 1, "mounted:1.0"),
                ("chest", 0, 1, "front:bed"), ("laptop", 0, 1, "on:desk"), ("stuffed_animal", 0, 1, "on:dresser"),
                ("chest_of_drawers", 0, 1, "wall"), ("dressing_table", 0, 1, "wall"), ("tissue_box", 0, 1, "on:dressing_table"), ("ceiling_fan", 0, 1, "center"),
                ("pouffe", 0, 1, "corner"), ("rocking_chair", 0, 1, "corner"), ("suitcase", 0, 1, "corner"),
                ("hamper", 0, 1, "corner"), ("fan", 0, 1, "corner"), ("air_conditioner", 0, 1, "mounted:2.0"),
                ("radiator", 0, 1, "mounted:0.12"), ("photo", 0, 1, "mounted:1.4")],
    "bathroom": [("toilet", 1, 1, "wall"), ("vanity", 1, 1, "wall"), ("mirror", 1, 1, "above:vanity:1.15"),
                 ("bathtub", 0, 1, "corner"), ("shower", 0, 1, "corner"), ("towel", 1, 2, "mounted:0.9"),
                 ("plant", 0, 1, "corner"),
                 ("bidet", 0, 1, "wall"), ("bath_mat", 0, 1, "center"), ("towel_rack", 0, 1, "mounted:0.6"),
                 ("medicine_cabinet", 0, 1, "mounted:1.3"), ("toilet_paper", 0, 1, "mounted:0.6"), ("hamper", 0, 1, "corner"),
                 ("scale", 0, 1, "corner"), ("trash_can", 0, 1, "corner"), ("bathrobe", 0, 1, "mounted:1.0")],
    "hallway": [("picture", 1, 3, "mounted:1.3"), ("bench", 0, 1, "wall"), ("plant", 0, 1, "corner"),
                ("wall_shelf", 0, 1, "mounted:1.4"),
                ("side_table", 0, 1, "wall"), ("telephone", 0, 1, "on:side_table"), ("grandfather_clock", 0, 1, "wall"),
                ("vase", 0, 1, "corner"), ("photo", 0, 2, "mounted:1.4"), ("sconce", 0, 2, "mounted:1.7"),
                ("radiator", 0, 1, "mounted:0.12"), ("bicycle", 0, 1, "wall")],
    "office": [("desk", 1, 1, "wall"), ("monitor", 1, 1, "on:desk"), ("office_chair", 1, 1, "front:desk"),
               ("bookshelf", 1, 2, "wall"), ("whiteboard", 0, 1, "mounted:1.0"), ("armchair", 0, 1, "corner"),
               ("exercise_bike", 0, 1, "wall"), ("plant", 0, 1, "corner"),
               ("file_cabinet", 0, 1, "wall"), ("printer", 0, 1, "on:file_cabinet"), ("safe", 0, 1, "corner"),
               ("globe", 0, 1, "corner"), ("easel", 0, 1, "corner"), ("fish_tank", 0, 1, "wall"), ("trash_can", 0, 1, "corner"),
               ("calendar", 0, 1, "mounted:1.3"), ("wall_clock", 0, 1, "mounted:1.8"), ("air_conditioner", 0, 1, "mounted:2.0")],
    "laundry room": [("washer", 1, 1, "wall"), ("dryer", 1, 1, "beside:washer"), ("laundry_basket", 1, 1, "corner"),
                     ("wall_shelf", 0, 1, "above:washer:1.4"), ("box", 0, 2, "corner"),
                     ("ironing_board", 0, 1, "wall"), ("hamper", 0, 1, "corner"), ("storage_cabinet", 0, 1, "wall"),
                     ("sewing_machine", 0, 1, "wall"), ("vacuum_cleaner", 0, 1, "corner"), ("bucket", 0, 1, "corner"),
                     ("broom", 0, 1, "corner"), ("step_stool", 0, 1, "corner"), ("wall_cabinet", 0, 1, "mounted:1.5")],
    "entryway": [("bench", 1, 1, "wall"), ("coat_rack", 0, 1, "corner"), ("rug", 0, 1, "center"),
                 ("plant", 0, 1, "corner"), ("mirror", 0, 1, "mounted:1.0"), ("picture", 0, 1, "mounted:1.3"),
                 ("shoe_rack", 0, 1, "wall"), ("umbrella", 0, 1, "corner"), ("chandelier", 0, 1, "center"),
                 ("planter", 0, 1, "wall"), ("vase", 0, 1, "corner"), ("sconce", 0, 2, "mounted:1.7")],
    "closet": [("clothes", 1, 2, "wall"), ("box", 0, 3, "corner"), ("wall_shelf", 0, 1, "mounted:1.9"),
               ("shoe_rack", 0, 1, "wall"), ("suitcase", 0, 1, "corner"), ("storage_bin", 0, 1, "corner"), ("safe", 0, 1, "corner"),
               ("clothes_rack", 0, 1, "wall")],
    # Matterport3D's other indoor region types (catalog.ROOM_TYPES): what the region's name or
    # note says it holds first (required), then the usual extras
    "library": [("carpet", 0, 1, "center"), ("reading_table", 1, 1, "center"), ("desk_chair", 1, 2, "around:reading_table"),
                ("books", 1, 1, "on:reading_table"), ("bookshelf", 2, 4, "wall"), ("armchair", 1, 2, "wall"),
                ("footstool", 0, 1, "front:armchair"), ("globe", 1, 1, "corner"), ("floor_lamp", 0, 1, "corner"),
                ("trophy", 0, 1, "on:bookshelf"), ("rocking_chair", 0, 1, "corner"), ("grandfather_clock", 0, 1, "wall"),
                ("bust", 0, 1, "corner"), ("telescope", 0, 1, "corner"), ("display_case", 0, 1, "wall"),
                ("piano", 0, 1, "wall"), ("chandelier", 0, 1, "center"), ("painting", 0, 1, "mounted:1.2"),
                ("sconce", 0, 2, "mounted:1.7")],
    "lounge": [("carpet", 0, 1, "center"), ("loveseat", 1, 1, "wall"), ("lounge_chair", 1, 2, "wall"),
               ("side_table", 0, 1, "beside:lounge_chair"), ("desk_lamp", 0, 1, "on:side_table"), ("sofa_chair", 0, 2, "wall"),
               ("corner_sofa", 0, 1, "wall"), ("ottoman", 0, 1, "center"), ("round_table", 0, 1, "center"),
               ("pouffe", 0, 1, "corner"), ("bar_cabinet", 0, 1, "wall"), ("aquarium", 0, 1, "wall"), ("sculpture", 0, 1, "corner"),
               ("planter", 0, 1, "wall"), ("floor_lamp", 0, 1, "corner"), ("plant", 0, 2, "corner"), ("chandelier", 0, 1, "center"),
               ("painting", 0, 1, "mounted:1.2"), ("sconce", 0, 2, "mounted:1.7")],
    # a pool table in the centre needs a larger room than most floor plans have
    "rec room": [("pool_table", 1, 1, "wall"), ("arcade_game", 1, 2, "wall"), ("foosball_table", 0, 1, "wall"),
                 ("ping_pong_table", 0, 1, "wall"), ("folding_table", 0, 1, "wall"), ("sofa", 0, 1, "wall"),
                 ("mini_fridge", 0, 1, "corner"), ("speaker", 0, 2, "corner"), ("drums", 0, 1, "corner"), ("guitar", 0, 1, "corner"),
                 ("bar_stool", 0, 2, "wall"), ("cue_rack", 0, 1, "mounted:0.3"), ("dartboard", 0, 1, "mounted:1.5"),
                 ("poster", 0, 2, "mounted:1.2"), ("blackboard", 0, 1, "mounted:1.0")],
    # a half bath; the wider of its two pieces first, so that a narrow one finds a wall for both
    "half bath": [("vanity", 1, 1, "wall"), ("mirror", 1, 1, "above:vanity:1.15"), ("toilet", 1, 1, "wall"),
               ("toilet_paper", 0, 1, "mounted:0.6"), ("towel", 0, 1, "mounted:0.9"), ("trash_can", 0, 1, "corner")],
    "utility room": [("water_heater", 1, 1, "corner"), ("furnace", 1, 1, "wall"), ("shelving_unit", 0, 1, "wall"),
                     ("workbench", 0, 1, "wall"), ("toolbox", 0, 1, "on:workbench"), ("boiler", 0, 1, "wall"),
                     ("freezer", 0, 1, "wall"), ("storage_cabinet", 0, 1, "wall"), ("storage_bin", 0, 2, "corner"),
                     ("vacuum_cleaner", 0, 1, "corner"), ("bucket", 0, 1, "corner"), ("broom", 0, 1, "corner"),
                     ("bicycle", 0, 1, "wall"), ("heater", 0, 1, "wall"), ("breaker_box", 0, 1, "mounted:1.2")],
    "tv room": [("carpet", 0, 1, "center"), ("tv_stand", 1, 1, "wall"), ("tv", 1, 1, "on:tv_stand"), ("theater_seats", 1, 1, "wall"),
                ("speaker", 0, 2, "beside:tv_stand"), ("recliner", 0, 2, "wall"), ("side_table", 0, 1, "beside:recliner"),
                ("bean_bag", 0, 1, "corner"), ("media_console", 0, 1, "wall"), ("projector", 0, 1, "center"),
                ("projector_screen", 0, 1, "mounted:0.9"), ("poster", 0, 2, "mounted:1.2"), ("sconce", 0, 2, "mounted:1.7")],
    "gym": [("exercise_mat", 0, 1, "center"), ("treadmill", 1, 1, "wall"), ("weight_bench", 1, 1, "wall"), ("mirror", 1, 2, "mounted:0.9"),
            ("exercise_bike", 0, 1, "wall"), ("elliptical", 0, 1, "wall"), ("weight_machine", 0, 1, "wall"), ("weights", 0, 1, "wall"),
            ("exercise_ball", 0, 1, "corner"), ("yoga_mat", 0, 1, "center"), ("water_cooler", 0, 1, "corner"),
            ("fan", 0, 1, "corner"), ("speaker", 0, 1, "corner"), ("towel", 0, 1, "mounted:0.9"), ("wall_clock", 0, 1, "mounted:1.9")],
    "bar": [("wet_bar", 1, 1, "wall"), ("bar_stool", 2, 3, "around:wet_bar"), ("wine_rack", 1, 1, "wall"),
            ("mini_fridge", 0, 1, "beside:wet_bar"), ("wine_cabinet", 0, 1, "wall"), ("bar_cabinet", 0, 1, "wall"),
            ("round_table", 0, 1, "center"), ("lounge_chair", 0, 1, "corner"), ("plant", 0, 1, "corner"),
            ("dartboard", 0, 1, "mounted:1.5"), ("painting", 0, 1, "mounted:1.2"), ("sconce", 0, 2, "mounted:1.7")],
    "spa": [("hot_tub", 1, 1, "corner"), ("sauna_bench", 1, 1, "wall"), ("towel_rack", 1, 1, "mounted:0.6"),
            ("sauna_heater", 0, 1, "beside:sauna_bench"), ("massage_table", 0, 1, "center"), ("towel_basket", 0, 1, "corner"),
            ("shower", 0, 1, "corner"), ("tanning_bed", 0, 1, "wall"), ("bathrobe", 0, 1, "mounted:1.0"), ("plant", 0, 2, "corner"),
            ("towel", 0, 1, "mounted:0.9"), ("sconce", 0, 2, "mounted:1.7")],
}

NO_FLOOR = {"tv", "sink", "monitor", "table_lamp", "picture", "mirror", "towel", "whiteboard", "upper_cabinet",
            "wall_shelf", "ceiling_light", "window", "curtain", "rug", "front_door", "door",
            # hung from the ceiling (shapes.hanging), flat on the floor, on the wall or on a parent
            "chandelier", "ceiling_fan", "projector", "carpet", "exercise_mat", "yoga_mat", "bath_mat",
            "sconce", "wall_clock", "photo", "painting", "poster", "calendar", "projector_screen", "blackboard",
            "dartboard", "cue_rack", "medicine_cabinet", "wall_cabinet", "spice_rack", "towel_rack", "bathrobe",
            "toilet_paper", "breaker_box", "radiator", "air_conditioner", "range_hood", "microwave", "coffee_maker",
            "toaster", "kettle", "fruit_bowl", "flower_vase", "candelabra", "books", "trophy", "laptop", "printer",
            "desk_lamp", "record_player", "telephone", "stuffed_animal", "toolbox", "bonsai", "tissue_box"}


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
        self.on_top: dict[int, list[tuple[float, float]]] = {}  # parent id -> spans taken along its top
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
            # along the parent's top, clear of what already stands on it (a sink, a microwave and a
            # toaster share a counter); a counter is tried at a few offsets, anything else centred
            half, taken = self._span(parts) / 2, self.on_top.setdefault(parent.id, [])
            reach = max(parent.length / 2 - 0.45, 0) if parent.category == "counter" else 0.0
            for _ in range(8 if reach > 0 else 1):
                off = float(self.rng.uniform(-reach, reach)) if reach > 0 else 0.0
                if all(off + half <= a or b <= off - half for a, b in taken):
                    break
            else:
                return None
            xy = np.array([parent.x, parent.y]) + tan * off + fwd * (0.0 if cat != "monitor" else 0.05)
            p = self._commit(oid, cat, parts, xy[0], xy[1], parent.hi[2], parent.yaw, floor=False)
            if p:
                taken.append((off - half - 0.02, off + half + 0.02))
            return p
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
            if cat in ("stool", "bar_stool"):  # in a row along the front, not round the back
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
