"""REVERIE's annotated objects placed in 3-D around a twin's real graph, and room types from them.

An object is seen from one or more viewpoints, in some of the 36 views of each, as a 2-D box
(``schemas.reverie``). Each view is a pinhole camera at the viewpoint's pose: 640x480 pixels,
60 degrees vertical field of view, looking at heading ``30 k`` degrees (clockwise from +y seen
from above) and elevation ``(row - 1) * 30`` degrees for view ``12 row + k`` (R2R's convention,
``schemas.views``). A box's centre is then a ray; the object's centre is the least-squares
intersection of the rays of its uncut boxes (a box touching the image border has lost part of
the object, so its centre is biased and is not used) from two or more viewpoints. An object seen
from one viewpoint only lies along the mean ray of its boxes at the distance its box size and
its category's typical size give. Its extent comes from the boxes' angular sizes at that
distance; its shape from the procedural catalogue by mpcat40 class, scaled to the extent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from schemas.reverie import VIEW_H, VIEW_VFOV_DEG, VIEW_W, ReverieObject
from schemas.views import HEADINGS

FOCAL = (VIEW_H / 2) / math.tan(math.radians(VIEW_VFOV_DEG) / 2)  # pixels (square pixels)
BORDER = 1.0  # pixels: a box this close to the image border is cut
MAX_RANGE = 3.5  # metres: REVERIE lists objects within 3 m of a viewpoint (a margin for box noise)
MIN_RANGE = 0.3

# Classes that are the house's own structure (the twin builds walls, floors, ceilings, doorways
# and stairs itself) or no object at all: never placed.
NOT_PLACED = frozenset({"void", "wall", "floor", "ceiling", "door", "stairs", "railing", "unlabeled", "beam", "column"})

# A typical largest side (m) per mpcat40 class, for an object seen from one viewpoint only: its
# distance is this size over the box's angular size. Rough sizes of common household items.
TYPICAL_SIZE = {
    "chair": 0.9, "table": 1.2, "picture": 0.7, "cabinet": 1.0, "cushion": 0.45, "window": 1.2, "sofa": 2.0,
    "bed": 2.0, "curtain": 1.8, "chest_of_drawers": 1.0, "plant": 0.8, "sink": 0.6, "toilet": 0.7, "stool": 0.5,
    "towel": 0.6, "mirror": 0.8, "tv_monitor": 0.9, "shower": 1.9, "bathtub": 1.6, "counter": 1.8, "fireplace": 1.3,
    "lighting": 0.5, "shelving": 1.5, "blinds": 1.2, "gym_equipment": 1.4, "seating": 1.2, "board_panel": 1.0,
    "furniture": 1.0, "appliances": 0.9, "clothes": 0.8, "objects": 0.4, "misc": 0.5,
}

# mpcat40 class -> the procedural catalogue's shape (stages.world.shapes.SHAPES) that stands for it.
SHAPE_OF_CLASS = {
    "chair": "dining_chair", "table": "dining_table", "picture": "picture", "cabinet": "wardrobe", "cushion": "box",
    "window": "window", "sofa": "sofa", "bed": "bed", "curtain": "curtain", "chest_of_drawers": "dresser",
    "plant": "plant", "sink": "vanity", "toilet": "toilet", "stool": "stool", "towel": "towel", "mirror": "mirror",
    "tv_monitor": "tv", "shower": "shower", "bathtub": "bathtub", "counter": "counter", "fireplace": "fireplace",
    "lighting": "floor_lamp", "shelving": "bookshelf", "blinds": "curtain", "gym_equipment": "exercise_bike",
    "seating": "bench", "board_panel": "whiteboard", "furniture": "dresser", "appliances": "washer",
    "clothes": "clothes", "objects": "box", "misc": "box",
}


def view_basis(view: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) unit vectors (world, z up) of R2R view ``view``."""
    h = (view % HEADINGS) * math.radians(30)
    e = (view // HEADINGS - 1) * math.radians(30)
    fwd = np.array([math.sin(h) * math.cos(e), math.cos(h) * math.cos(e), math.sin(e)])
    right = np.array([math.cos(h), -math.sin(h), 0.0])
    return fwd, right, np.cross(right, fwd)


def pixel_ray(view: int, px: float, py: float) -> np.ndarray:
    """Unit world direction through pixel (px, py) of view ``view``."""
    fwd, right, up = view_basis(view)
    d = fwd + (px - VIEW_W / 2) / FOCAL * right - (py - VIEW_H / 2) / FOCAL * up
    return d / np.linalg.norm(d)


def project(view: int, origin: np.ndarray, point: np.ndarray) -> tuple[float, float, float]:
    """(px, py, depth along the view's axis) of a world point in view ``view`` from ``origin``."""
    fwd, right, up = view_basis(view)
    v = np.asarray(point, float) - origin
    z = float(v @ fwd)
    if z <= 1e-6:
        return math.nan, math.nan, z
    return VIEW_W / 2 + FOCAL * float(v @ right) / z, VIEW_H / 2 - FOCAL * float(v @ up) / z, z


def project_box(view: int, origin: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, float, float, float] | None:
    """The 2-D box (x, y, w, h) of the 3-D box [lo, hi] in the view, clipped to the image; None when
    it lies behind the camera or outside the image."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    fwd, right, up = view_basis(view)
    v = corners - origin
    z = v @ fwd
    if (z <= 0.05).any():
        return None
    px = VIEW_W / 2 + FOCAL * (v @ right) / z
    py = VIEW_H / 2 - FOCAL * (v @ up) / z
    x0, x1 = max(0.0, px.min()), min(float(VIEW_W), px.max())
    y0, y1 = max(0.0, py.min()), min(float(VIEW_H), py.max())
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1 - x0, y1 - y0


def box_iou(a, b) -> float:
    ax0, ay0, aw, ah = a
    bx0, by0, bw, bh = b
    iw = max(0.0, min(ax0 + aw, bx0 + bw) - max(ax0, bx0))
    ih = max(0.0, min(ay0 + ah, by0 + bh) - max(ay0, by0))
    inter = iw * ih
    union = aw * ah + bw * bh - inter
    return inter / union if union > 0 else 0.0


def is_cut(box) -> bool:
    x, y, w, h = box
    return x <= BORDER or y <= BORDER or x + w >= VIEW_W - BORDER or y + h >= VIEW_H - BORDER


def intersect_rays(origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, float]:
    """(the point nearest to all rays in least squares, the smallest eigenvalue of the normal
    matrix: near 0 when the rays are near parallel and the point is ill defined)."""
    eye = np.eye(3)
    proj = eye[None] - dirs[:, :, None] * dirs[:, None, :]  # (K, 3, 3)
    a = proj.sum(0)
    b = (proj @ origins[:, :, None]).sum(0)[:, 0]
    return np.linalg.solve(a, b), float(np.linalg.eigvalsh(a)[0])


@dataclass
class PlacedObject:
    """An object's estimated box in the world (axis aligned) and where it came from."""

    obj_id: str
    name: str
    mpcat40: str
    center: np.ndarray
    size: np.ndarray
    method: str  # "triangulated", "single-view" or "cut boxes"


class Views:
    """The boxes of one object as arrays, to score a candidate 3-D box against all at once."""

    def __init__(self, origins: np.ndarray, views: np.ndarray, boxes: np.ndarray):
        self.origins, self.boxes = origins, boxes  # (K, 3), (K, 4) x, y, w, h
        bases = np.array([np.stack(view_basis(int(v))) for v in views])  # (K, 3, 3): fwd, right, up
        self.fwd, self.right, self.up = bases[:, 0], bases[:, 1], bases[:, 2]

    def iou(self, center: np.ndarray, size: np.ndarray) -> np.ndarray:
        """(K,) IoU of the projected box [center -+ size / 2] (clipped to the image, like REVERIE's
        boxes) with each view's box; 0 where it lies partly behind the camera or off the image."""
        signs = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
        v = (center + signs * size)[None] - self.origins[:, None]  # (K, 8, 3)
        z = np.einsum("kcd,kd->kc", v, self.fwd)
        ok = (z > 0.05).all(1)
        z = np.maximum(z, 0.05)
        px = VIEW_W / 2 + FOCAL * np.einsum("kcd,kd->kc", v, self.right) / z
        py = VIEW_H / 2 - FOCAL * np.einsum("kcd,kd->kc", v, self.up) / z
        x0, x1 = np.clip(px.min(1), 0, VIEW_W), np.clip(px.max(1), 0, VIEW_W)
        y0, y1 = np.clip(py.min(1), 0, VIEW_H), np.clip(py.max(1), 0, VIEW_H)
        bx, by, bw, bh = self.boxes.T
        iw = np.maximum(0, np.minimum(x1, bx + bw) - np.maximum(x0, bx))
        ih = np.maximum(0, np.minimum(y1, by + bh) - np.maximum(y0, by))
        inter = iw * ih
        union = (x1 - x0) * (y1 - y0) + bw * bh - inter
        return np.where(ok & (union > 0), inter / np.maximum(union, 1e-9), 0.0)


def fit_box(views: Views, center: np.ndarray, size: np.ndarray, rounds: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Centre and size refined by coordinate search to the largest mean IoU with the boxes: the
    first estimate takes one number per box (its centre ray, its angular size), this uses their
    edges too, and the cut boxes, which a projection clipped to the image matches as they are."""
    params = np.concatenate([center, size]).astype(float)
    best = float(views.iou(params[:3], params[3:]).mean())
    for step in (0.4, 0.2, 0.1, 0.05)[:rounds + 1]:
        for k in range(6):
            for sign in (1.0, -1.0):
                trial = params.copy()
                if k < 3:
                    trial[k] += sign * step
                else:
                    trial[k] = float(np.clip(trial[k] * (1 + sign * step), 0.05, 5.0))
                score = float(views.iou(trial[:3], trial[3:]).mean())
                if score > best + 1e-6:
                    params, best = trial, score
    return params[:3], params[3:]


def place(obj: ReverieObject, mpcat40: str, cameras: dict[str, np.ndarray]) -> tuple[PlacedObject | None, str]:
    """(the placed object, "") or (None, why it cannot be placed). ``cameras``: viewpoint ->
    camera position (the pose translation)."""
    rays, by_vp, every = [], {}, []
    for s in obj.sightings:
        if s.viewpoint not in cameras:
            continue
        for view, box in zip(s.views, s.boxes):
            if box[2] <= 0 or box[3] <= 0:
                continue
            every.append((cameras[s.viewpoint], view, box))
            if is_cut(box):
                continue
            d = pixel_ray(view, box[0] + box[2] / 2, box[1] + box[3] / 2)
            rays.append((cameras[s.viewpoint], d, view, box))
            by_vp.setdefault(s.viewpoint, []).append(d)
    if not every:
        return None, "no box in a view of a graph viewpoint"
    method = "triangulated"
    if not rays:
        # Every box is cut: the centres are biased towards the image, but still on the object;
        # the fit below moves the box to match the cut boxes as they are.
        method = "cut boxes"
        for o, view, box in every:
            d = pixel_ray(view, box[0] + box[2] / 2, box[1] + box[3] / 2)
            rays.append((o, d, view, box))
            by_vp.setdefault(next(v for v, c in cameras.items() if c is o), []).append(d)
    origins = np.array([r[0] for r in rays])
    dirs = np.array([r[1] for r in rays])
    centre = None
    if len(by_vp) >= 2:
        p, smallest = intersect_rays(origins, dirs)
        ranges = np.linalg.norm(p - origins, axis=1)
        in_front = ((p - origins) * dirs).sum(1) > 0
        if smallest > 0.05 and in_front.all() and MIN_RANGE <= ranges.max() <= MAX_RANGE + 1.0:
            centre = p
    if centre is None:
        # One viewpoint (or rays too near parallel): along the mean ray of the viewpoint with the
        # most boxes, at the distance the typical size gives.
        method = "single-view" if method == "triangulated" else method
        vp = max(by_vp, key=lambda v: len(by_vp[v]))
        d = np.mean(by_vp[vp], axis=0)
        d /= np.linalg.norm(d)
        sizes = [max(b[2], b[3]) / FOCAL for o, _, _, b in rays if o is cameras[vp]]
        dist = float(np.clip(TYPICAL_SIZE.get(mpcat40, 0.6) / max(np.median(sizes), 1e-3), MIN_RANGE + 0.2, MAX_RANGE - 0.5))
        centre = cameras[vp] + dist * d
    # Extent: each box's angular size times the centre's depth in that view.
    widths, heights = [], []
    for o, _, view, box in rays:
        _, _, z = project(view, o, centre)
        if z > 0:
            widths.append(box[2] / FOCAL * z)
            heights.append(box[3] / FOCAL * z)
    if not widths:
        return None, "behind every camera that sees it"
    w = float(np.clip(np.median(widths), 0.1, 4.0))
    h = float(np.clip(np.median(heights), 0.1, 3.0))
    views = Views(np.array([o for o, _, _ in every]), np.array([v for _, v, _ in every]), np.array([b for _, _, b in every]))
    centre, size = fit_box(views, centre, np.array([w, w, h]))
    return PlacedObject(obj.obj_id, obj.name, mpcat40, centre, size, method), ""


# ---------------------------------------------------------------- room types from their objects

# (room type, the raw-name words or mpcat40 classes that make it, where the rule comes from).
# The rule that most of a room's objects match decides its type; on a tie the earlier rule wins,
# and the order puts the rules whose objects are the most specific first (a bedroom may hold a desk). Region names are Matterport3D's (niessner/Matterport data_organization.md, region labels).
ROOM_RULES: tuple[tuple[str, frozenset[str], str], ...] = (
    ("bathroom", frozenset({"shower", "bathtub", "bath tub", "toilet"}),
     "Matterport region 'a': 'should have a toilet and a sink'; a shower or tub is only ever in one"),
    ("bedroom", frozenset({"bed"}), "a bed: Matterport region 'b'"),
    ("kitchen", frozenset({"stove", "oven", "refrigerator", "fridge", "microwave", "dishwasher", "range hood", "cooktop"}),
     "cooking appliances: Matterport region 'k'"),
    ("laundry room", frozenset({"washing machine", "washer", "dryer", "clothes dryer"}),
     "Matterport region 'j': 'place where people do laundry'"),
    ("gym", frozenset({"gym_equipment", "treadmill", "exercise bike", "exercise machine", "weights"}),
     "Matterport region 'w' (workout/gym/exercise)"),
    ("rec room", frozenset({"pool table", "billiard table", "ping pong table", "foosball table"}),
     "Matterport region 'r': 'should have recreational objects, like pool table'"),
    ("bar", frozenset({"bar counter", "bar stool", "wine rack"}), "Matterport region 'B' (bar)"),
    ("office", frozenset({"desk", "office chair", "computer", "keyboard", "printer"}),
     "Matterport region 'o': a desk for an individual"),
    ("dining room", frozenset({"dining table", "dining chair"}),
     "Matterport region 'd': a room people mainly eat in"),
    ("living room", frozenset({"sofa", "couch", "fireplace", "coffee table"}),
     "couches and a fireplace: Matterport regions 'l' and 'f' (the one with the most of them: living room)"),
    ("tv room", frozenset({"tv_monitor", "tv", "television"}), "Matterport region 'v' (tv)"),
    ("closet", frozenset({"clothes", "hanger", "shoes"}), "Matterport region 'c': clothes without a bed"),
)


def _matches(words: frozenset[str], name: str, mpcat40: str) -> bool:
    """A rule's one-word entries match a name's head noun (its last word: a "bath cabinet" is a
    cabinet, a "bed sheet" no bed), its several-word entries any part of the name."""
    head = name.split()[-1] if name.split() else ""
    return mpcat40 in words or head in words or any(w in name for w in words if " " in w)


def room_type(objects: list[tuple[str, str]], *, stairs: bool = False, hallway: bool = False) -> tuple[str, str]:
    """(type, the rule that decided it) of a room from its objects' (raw name, mpcat40 class).

    A room that is part of a staircase is ``stairs``; otherwise the rule of ``ROOM_RULES`` that
    most of its objects match (ties: the earlier rule); a room with none that the partition found as a key-node corridor is a
    ``hallway`` (KED's key nodes: the corridors and doorways every route passes); else ``other
    room`` (Matterport region 'z': 'clearly a room, but the function is not clear')."""
    if stairs:
        return "stairs", "a landing between levels"
    names = [(n.lower().replace("_", " ").replace("#", " ").strip(), c) for n, c in objects]
    # the rule most of the room's objects match (a large room that holds one toilet and a sofa
    # group is a living room); ties go to the earlier rule
    votes = [sum(_matches(words, n, c) for n, c in names) for _, words, _ in ROOM_RULES]
    if max(votes, default=0) > 0:
        kind, _, why = ROOM_RULES[votes.index(max(votes))]
        return kind, why
    if hallway:
        return "hallway", "no typed object; key nodes of the partition (corridors)"
    return "other room", "no object that types a room"
