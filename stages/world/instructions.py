"""Seed instructions: R2R-like shortest paths with instructions generated from ground truth.

A path is cut into events (the start turn, rooms left and entered, doorways, turns, landmarks
passed and on which side, straight stretches and their paces, where to stop and next to what),
each with the slots its ground truth fills (``lexicon.EVENT_ROLES``). Each event is said with a
clause pattern mined from Room-to-Room's training instructions (``data/language/
r2r_phrases.json``, see ``scripts/derive_r2r_language.py``) drawn by its R2R frequency among the
patterns the event can fill, with room and object words drawn from their R2R synonyms (an
object now and then with a colour or material word true of it), and the clauses are joined with
R2R's connectives. Every slot is filled from the path, so what an
instruction says is true of it; the three instructions of a path differ in wording and in which
optional events they mention.

Stairs (houses of several levels, ``stages/world/levels.py``): a segment whose floor changes by
more than ``lexicon.STAIR_CLIMB_M``, or that moves up or down inside a stair hall, is an "up" or
"down" event ("go up the stairs", "head downstairs") where the flight starts; a stair hall is
never entered or named as a room; a turn on the landing at the end of a flight may say "at the top
of the stairs", and a goal on a landing or tread is a "stop_stairs" event ("wait at the bottom of
the stairs", "stop at the top"). A climb or descent of the whole flight may be "all the way up the
stairs" or "to the top", and a climb "to the second floor" (``lexicon.FLOOR_SYNONYMS``); the top of a
flight is also "the landing". A path that does not take the stairs but comes within
``STAIRS_RADIUS`` of a stair hall's doorway in the room it opens from (``LANDMARK_RADIUS`` from
elsewhere) passes them ("walk past the stairs") or, ending within ``LANDMARK_RADIUS``, stops "at
the bottom" or "the top of the stairs" (``_by_stairs``). These templates and their R2R counts are
``lexicon.STAIRS_PATTERNS``. A segment that climbs or descends a few steps (more than
``lexicon.FEW_STEPS_M``, into or out of a raised room) is an "up" or "down" event said with
``lexicon.FEW_PATTERNS`` ("walk up the two steps", "step down"), never "upstairs".

Outdoors (``lexicon.OUTDOOR``: porch, patio, balcony, yard, through a door in the outer wall):
going out to one is an "outside" event ("go outside", "walk out onto the patio"), coming back an
"inside" one ("go indoors", "enter the house"); one is *on* a porch, patio or balcony
(``lexicon.ON_PLACES``: "stop on the balcony", never "in" it), and a goal outdoors may be "wait
outside". The garage is entered like a room. A room type or object category with no hand-written
words is named by its type or its catalogue words (``lexicon.room_words``, ``object_words``).

A room may be "large" or "small" (``Place``: by its floor area); a hallway walked lengthwise to its
far wall has an end ("walk to the end of the hallway", ``lexicon.HALLWAY_PATTERNS``); a goal with
no landmark near it may be named by a smaller thing right beside it (``GOAL_NEAR_M``).
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass, field

import numpy as np

from schemas.views import wrap
from stages.lib.graphlib import Graph

from stages.world import lexicon as lx
from stages.world import phrasebook
from stages.world.catalog import LANDMARKS
from stages.world.house import House
from stages.world.navgraph import CAMERA_HEIGHT, NavGraph

MIN_NODES, MAX_NODES = 4, 7
MIN_DIST, MAX_DIST = 5.0, 20.0
LANDMARK_RADIUS = 2.0
"""Metres: an object this close to a viewpoint is passed there, or is where the path stops."""
STAIRS_RADIUS = 4.0
"""Metres: a stair hall's doorway this close to a viewpoint in the room it opens from is passed
there (a flight is seen from further off than a chair; R2R's flat paths name stairs a fifth of
the time)."""
GOAL_NEAR_M = 1.0
"""Metres: an object that is not a landmark names the goal only this close to it."""
UNNAMED = frozenset({"door", "ceiling_light", "cushion", "clothes", "box", "toilet_paper", "tissue_box"})
"""Categories never named: doorways are said as doors, the rest is out of sight or clutter."""
TURN_ANGLE = np.radians(40)
"""A change of heading above this at a viewpoint is a turn; below it the path goes straight."""


def heading_of(a: np.ndarray, b: np.ndarray) -> float:
    """World heading from a to b: atan2(dx, dy), 0 along +y, clockwise from above."""
    return float(np.arctan2(b[0] - a[0], b[1] - a[1]))


CLIMBING_SHARE = 0.362
"""Share of paths with a climbing edge in a house that has one: R2R train's, 1,274 of its 3,519
paths in the houses spanning more than 2 m (``data/reference/mp3d_r2r.json``,
``r2r_train.paths_climbing_in_spanning`` / ``paths_in_spanning``). Drawing paths uniformly, a
procedural house's flights, one stair hall among many rooms, are on far fewer."""


def sample_paths(graph: NavGraph, rng: np.random.Generator, count: int) -> list[list[int]]:
    """Up to ``count`` R2R-like shortest paths (node indices), in a random order of (start, goal).

    In a house with stairs, ``CLIMBING_SHARE`` of them climb (where it has that many): the candidates
    are taken in the same random order, climbing ones until their quota is full, flat ones until
    theirs is; either quota left unfilled goes to the other kind. A house without stairs draws
    exactly what it drew before stairs existed."""
    if count <= 0:
        return []
    g = Graph.from_arrays(graph.ids, graph.positions, np.ones(len(graph.ids), dtype=bool), graph.adjacency)
    dist = g.distances()
    cand = []
    n = len(graph.ids)
    for a in range(n):
        for b in range(n):
            if a != b and MIN_DIST <= dist[a, b] <= MAX_DIST:
                cand.append((a, b))
    rng.shuffle(cand)
    z = graph.positions[:, 2]
    e = graph.edges()
    stairs = bool(len(e)) and bool((np.abs(z[e[:, 0]] - z[e[:, 1]]) > lx.STAIR_CLIMB_M).any())
    quota = {True: int(round(count * CLIMBING_SHARE)), False: count - int(round(count * CLIMBING_SHARE))}
    kept: list[tuple[int, bool]] = []  # (candidate index, climbs)
    spare: dict[bool, list[int]] = {True: [], False: []}
    paths: dict[int, list[int]] = {}
    for k, (a, b) in enumerate(cand):
        p = [g.index[vp] for vp in g.shortest_path(g.ids[a], g.ids[b])]
        if not MIN_NODES <= len(p) <= MAX_NODES:
            continue
        climbs = stairs and bool((np.abs(np.diff(z[p])) > lx.STAIR_CLIMB_M).any())
        paths[k] = p
        if not stairs or quota[climbs] > 0:
            kept.append((k, climbs))
            quota[climbs] -= 1
        else:
            spare[climbs].append(k)
        if len(kept) >= count:
            break
    # a quota the house could not fill: the other kind's next candidates, in their order
    for climbs in (True, False):
        while len(kept) < count and spare[climbs]:
            kept.append((spare[climbs].pop(0), climbs))
    return [paths[k] for k, _ in sorted(kept)]


# ---------------------------------------------------------------- what an object looks like


@dataclass(frozen=True)
class Thing:
    """An object as an instruction may name it: its category and the adjectives true of it
    (keys of ``lexicon.COLOUR_SYNONYMS`` and ``MATERIAL_SYNONYMS``)."""

    category: str
    adjectives: tuple[str, ...] = ()
    count: int = 1
    """Landmarks of its category in its room within ``lexicon.GROUP_M`` of it, itself included."""
    chairs: bool = False
    """A table with two or more chairs round it ("the table and chairs")."""


def colour_name(rgb) -> str:
    """The colour word (a ``lexicon.COLOUR_SYNONYMS`` key) for an RGB colour in [0, 1]."""
    h, s, v = colorsys.rgb_to_hsv(*(float(c) for c in rgb))
    deg = h * 360
    if v < 0.22:
        return "black"
    if s < 0.18:
        return "white" if v > 0.8 else "grey"
    if deg < 15 or deg >= 340:
        return "red" if v > 0.45 else "brown"
    if deg < 45:  # wood, leather, tan: brown unless very light (beige) or vivid (orange)
        if s < 0.4 and v > 0.7:
            return "beige"
        return "orange" if s > 0.7 and v > 0.8 else "brown"
    if deg < 70:
        return "beige" if s < 0.4 else "yellow"
    if deg < 165:
        return "green"
    if deg < 255:
        return "blue"
    if deg < 290:
        return "purple"
    return "pink"


class Place(str):
    """A room type as an instruction may name it: the type (it compares as the type) and its
    size word, "large" or "small" (a key of ``lexicon.SIZE_SYNONYMS``), where one is true."""

    size: str | None

    def __new__(cls, room_type: str, size: str | None = None):
        place = super().__new__(cls, room_type)
        place.size = size
        return place


def room_place(room) -> Place:
    size = "large" if room.area >= lx.ROOM_LARGE_M2 else "small" if room.area <= lx.ROOM_SMALL_M2 else None
    return Place(room.type, size)


NO_COLOUR_SLOTS = frozenset({"mirror", "glass"})
"""Material slots whose colour is what is seen through or in them, not the object's own."""


TABLES = frozenset({"dining_table", "round_table", "patio_table", "reading_table", "folding_table"})
CHAIRS = frozenset({"dining_chair", "patio_chair", "desk_chair", "office_chair"})
CHAIRS_M = 0.9
"""Metres from a table's footprint within which a chair is one of its chairs."""


def _company(house: House, obj) -> tuple[int, bool]:
    """(landmarks of ``obj``'s category in its room within ``lexicon.GROUP_M``, itself included;
    whether it is a table with two or more chairs round it)."""
    near = lambda o, d: np.hypot(o.x - obj.x, o.y - obj.y) <= d  # noqa: E731
    same = [o for o in house.objects if o.room == obj.room and o.category == obj.category and near(o, lx.GROUP_M)]
    chairs = 0
    if obj.category in TABLES:
        lo, hi = obj.lo[:2] - CHAIRS_M, obj.hi[:2] + CHAIRS_M
        chairs = sum(1 for o in house.objects if o.room == obj.room and o.category in CHAIRS
                     and lo[0] <= o.x <= hi[0] and lo[1] <= o.y <= hi[1])
    return max(1, len(same)), chairs >= 2


def object_thing(house: House, obj) -> Thing:
    """``obj`` with the colour and material of the material slot covering most of its surface,
    and the company it keeps (``_company``)."""
    count, chairs = _company(house, obj)
    area: dict[str, float] = {}
    for sub, mesh, slot in obj.parts:
        if sub is None:  # sub-parts (pillows) are objects of their own
            area[slot] = area.get(slot, 0.0) + float(mesh.area)
    if not area:
        return Thing(obj.category, (), count, chairs)
    slot = max(sorted(area), key=area.get)
    adjectives = []
    if slot not in NO_COLOUR_SLOTS:
        texture = house.bank.materials[house.bank.index(f"obj-{slot}")].texture
        adjectives.append(colour_name(texture.reshape(-1, 3).mean(0) / 255.0))
    if slot in lx.MATERIAL_SYNONYMS:
        adjectives.append(slot)
    return Thing(obj.category, tuple(adjectives), count, chairs)


# ---------------------------------------------------------------- events of a path


@dataclass
class Event:
    """Something a path does, and the slot fillers its ground truth gives: (slot, role) -> value.

    ``joins`` maps a (slot, role) to the index of a later event that a pattern using it also
    says ("turn left into the kitchen" is the turn and the entering), so that one is skipped.
    ``optional`` events may go unsaid, as annotators leave out some of what they pass.
    """

    kind: str
    fill: dict[tuple[str, str], object] = field(default_factory=dict)
    joins: dict[tuple[str, str], int] = field(default_factory=dict)
    optional: bool = False


def _turn_word(rel: float, straight: float) -> str:
    if abs(rel) <= straight:
        return "straight"
    if abs(rel) > np.radians(150):
        return "around"
    return "right" if rel > 0 else "left"  # headings grow clockwise: positive is a right turn


def _side(move: np.ndarray, to_obj: np.ndarray) -> str:
    cross = move[0] * to_obj[1] - move[1] * to_obj[0]  # > 0: the object is to the left
    return "left" if cross > 0 else "right"


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return np.pi
    return float(np.arccos(np.clip(np.dot(a, b) / (na * nb), -1.0, 1.0)))


def _reach(o, p) -> float:
    """Metres from p to the object's footprint (its centre where it has no bounding box): a pool
    or a long counter is passed from beside its edge, not its middle."""
    lo, hi = np.asarray(o.lo, dtype=np.float64), np.asarray(o.hi, dtype=np.float64)
    if not (hi[:2] > lo[:2]).all():
        return float(np.hypot(o.x - p[0], o.y - p[1]))
    return float(np.hypot(max(lo[0] - p[0], 0.0, p[0] - hi[0]), max(lo[1] - p[1], 0.0, p[1] - hi[1])))


def _nearest_landmark(objs, p, room, exclude, radius=LANDMARK_RADIUS):
    best, bd = None, radius
    for o in objs:
        if o.room != room or o.id in exclude:
            continue
        d = _reach(o, p)
        if d < bd:
            best, bd = o, d
    return best


def path_events(house: House, graph: NavGraph, path: list[int], heading: float) -> list[Event]:
    """The events of ``path`` (node indices) walked from ``heading``, in order."""
    pos = graph.positions[:, :2]
    doors = [graph.doorways[k] for k in path]
    # A doorway viewpoint belongs to the room the path goes on into (or came from, at the end).
    rooms = []
    for s, k in enumerate(path):
        if doors[s] < 0:
            rooms.append(graph.rooms[k])
        else:
            nxt = next((graph.rooms[path[j]] for j in range(s + 1, len(path)) if doors[j] < 0), None)
            rooms.append(nxt if nxt is not None else rooms[-1] if rooms else graph.rooms[k])
    rtype = lambda r: room_place(house.rooms[r])  # noqa: E731
    thing = lambda o: object_thing(house, o)  # noqa: E731
    landmarks = [o for o in house.objects if o.category in LANDMARKS]
    moves = [pos[path[s + 1]] - pos[path[s]] for s in range(len(path) - 1)]
    headings = [float(np.arctan2(m[0], m[1])) for m in moves]
    goal_room = rooms[-1]
    goal = _nearest_landmark(landmarks, pos[path[-1]], goal_room if doors[-1] < 0 else -2, set())
    if goal is None:  # no landmark near the goal: a smaller thing right beside it ("stop next to the sink")
        near = [o for o in house.objects if o.category not in LANDMARKS and o.category not in UNNAMED]
        goal = _nearest_landmark(near, pos[path[-1]], goal_room if doors[-1] < 0 else -2, set(), radius=GOAL_NEAR_M)
    named = {goal.id} if goal is not None else set()
    # Stairs (houses of several levels): a segment whose floor changes by more than
    # STAIR_CLIMB_M, or that moves up or down inside a stair hall, goes up or down the flight.
    z = graph.positions[:, 2]
    dz = [float(z[path[s + 1]] - z[path[s]]) for s in range(len(path) - 1)]
    is_hall = lambda r: 0 <= r < len(house.rooms) and rtype(r) == lx.STAIRS_ROOM  # noqa: E731
    stair_seg = [abs(d) > lx.STAIR_CLIMB_M or (is_hall(rooms[s]) and rooms[s + 1] == rooms[s] and abs(d) > 0.05)
                 for s, d in enumerate(dz)]
    hall_z = {}
    if any(is_hall(graph.rooms[k]) for k in path):
        for k, r in enumerate(graph.rooms):
            if is_hall(r):
                lo, hi = hall_z.get(r, (np.inf, -np.inf))
                hall_z[r] = (min(lo, float(z[k])), max(hi, float(z[k])))

    def landing(k: int) -> str | None:
        """Where viewpoint k stands on a stair hall's flight: "bottom", "top", "on" (a tread), or None."""
        r = graph.rooms[k]
        if r not in hall_z or graph.doorways[k] >= 0:
            return None
        lo, hi = hall_z[r]
        return "bottom" if z[k] - lo < 0.05 else "top" if hi - z[k] < 0.05 else "on"

    ends = _hallway_ends(house, pos, path, rooms)
    # A path that does not take the stairs may still pass them or stop by them ("walk past the
    # stairs", "wait at the bottom of the stairs"): a fifth of R2R's flat paths say so.
    by_stairs = [] if hall_z else [_by_stairs(house, pos[k], float(z[k]) - CAMERA_HEIGHT, rooms[s]) for s, k in enumerate(path)]
    ev: list[Event] = []

    start = _turn_word(float(wrap(headings[0] - heading)), np.radians(30))
    if start == "around":
        ev.append(Event("around", {("room", "in"): rtype(rooms[0])}))
    elif start != "straight":
        ev.append(Event("turn", {("dir", "turn"): start, ("room", "in"): rtype(rooms[0])}))
    current = rooms[0]
    run = 0.0  # metres walked straight since the last turn or room change
    for s in range(len(path) - 1):
        here, move = pos[path[s]], moves[s]
        if s > 0:
            word = _turn_word(float(wrap(headings[s] - headings[s - 1])), TURN_ANGLE)
            if word in ("left", "right"):
                if run >= 2 * lx.STEP_M:
                    ev.append(_straight(run, rtype(current), None))
                turn = Event("turn", {("dir", "turn"): word, ("room", "in"): rtype(current)})
                if doors[s + 1] >= 0:  # "take the second door on the left"
                    u = _unit(moves[s - 1])  # the walk before the turn began ``run`` metres back
                    nth = _nth_door(house, current, doors[s + 1], here - run * u, u, word)
                    if nth is not None:
                        turn.fill[("nth", "door")] = nth
                        turn.fill[("dir", "side")] = word
                run = 0.0
                if s in ends:  # "at the end of the hallway turn left"
                    turn.fill[("room", "end")] = rtype(current)
                at = _nearest_landmark(landmarks, here, current, named, radius=1.5)
                if at is not None:
                    turn.fill[("obj", "at")] = thing(at)
                    named.add(at.id)
                end = landing(path[s]) if stair_seg[s - 1] and not stair_seg[s] else None
                if end in ("top", "bottom"):  # "at the top of the stairs turn left"
                    turn.fill[("stairs", end)] = "stairs"
                    if ev and ev[-1].kind in ("up", "down"):
                        turn.fill[("end", "after")] = end
                ev.append(turn)
        if stair_seg[s] and (s == 0 or not stair_seg[s - 1] or (dz[s] > 0) != (dz[s - 1] > 0)):
            if run >= 2 * lx.STEP_M:
                ev.append(_straight(run, rtype(current), None))
            ev.append(_flight(house, graph, path, s, stair_seg, dz, landing))
        if not stair_seg[s] and abs(dz[s]) > lx.FEW_STEPS_M:  # into or out of a raised room
            if run >= 2 * lx.STEP_M:
                ev.append(_straight(run, rtype(current), None))
            run = 0.0
            way = "up" if dz[s] > 0 else "down"
            ev.append(Event(way, {("few", way): "steps"}))
        if 0 < s and by_stairs and by_stairs[s] and not any(e.kind == "stairs_pass" for e in ev):
            ev.append(Event("stairs_pass", {("stairs", "pass"): "stairs"}))
        passed = _nearest_landmark(landmarks, here, current, named)
        if passed is not None and s > 0:
            named.add(passed.id)
            side = _side(move, np.array([passed.x, passed.y]) - here)
            ev.append(Event("pass", {("obj", "pass"): thing(passed), ("dir", "side"): side,
                                     ("room", "in"): rtype(current)}, optional=True))
        run = 0.0 if stair_seg[s] else run + float(np.linalg.norm(move))
        nxt_room = rooms[s + 1]
        if doors[s + 1] >= 0 and s + 1 < len(path) - 1:
            kind = house.doors[doors[s + 1]].kind
            if nxt_room != current:
                ev.append(Event("exit", {("room", "exit"): rtype(current)}, optional=True))
            ev.append(Event("door", {("door", "through"): kind, ("room", "exit"): rtype(current)}))
        if nxt_room != current:
            if run >= 2 * lx.STEP_M and ev and ev[-1].kind not in ("door", "exit"):
                ev.append(_straight(run, rtype(current), None))
            run = 0.0
            if is_hall(nxt_room):
                # a stair hall is not entered but climbed ("up"/"down" at its first step), or passed
                j = s + 1
                while j + 1 < len(path) and rooms[j + 1] == nxt_room:
                    j += 1
                if j < len(path) - 1 and not any(stair_seg[s + 1 : j + 1]):
                    ev.append(Event("stairs_pass", {("stairs", "pass"): "stairs"}))
                current = nxt_room
                continue
            if rtype(nxt_room) in lx.OUTDOOR:  # "go outside", "step out onto the patio"
                out = Event("outside", {("out", "to"): rtype(nxt_room)} if rtype(current) not in lx.OUTDOOR else {})
                if rtype(nxt_room) in lx.ON_PLACES:
                    out.fill[("room", "onto")] = rtype(nxt_room)
                if out.fill:
                    ev.append(out)
            elif rtype(current) in lx.OUTDOOR:  # "go inside", "enter the house"
                ev.append(Event("inside", {("in", "from"): rtype(current)}))
            if rtype(nxt_room) not in lx.ON_PLACES:  # one is on a patio, not in it
                ev.append(Event("enter", {("room", "enter"): rtype(nxt_room)}))
            stay = sum(1 for r in rooms[s + 1 :] if r == nxt_room)
            if stay >= 2 and rtype(nxt_room) == "hallway":
                along = Event("along", {("room", "along"): rtype(nxt_room)}, optional=True)
                j = s + 1
                while j + 1 < len(path) and rooms[j + 1] == nxt_room:
                    j += 1
                if j in ends:  # "walk to the end of the hallway"
                    along.fill[("room", "end")] = rtype(nxt_room)
                ev.append(along)
            current = nxt_room
    # The stretch before the goal: straight on, towards the goal's landmark if it lies ahead.
    ahead = goal is not None and _angle_between(moves[-1], np.array([goal.x, goal.y]) - pos[path[-2]]) < np.radians(45)
    if run >= 2 * lx.STEP_M:
        ev.append(_straight(run, rtype(current), thing(goal) if ahead else None))
    elif ahead:
        ev.append(Event("approach", {("obj", "approach"): thing(goal), ("room", "in"): rtype(current)}, optional=True))
    stop = Event("stop", {})
    # a goal is "at the bottom of the stairs" only as near them as any landmark it stops at
    end = landing(path[-1]) or (_by_stairs(house, pos[path[-1]], float(z[path[-1]]) - CAMERA_HEIGHT, rooms[-1], LANDMARK_RADIUS)
                                if by_stairs else None)
    if end is not None:  # "stop at the top of the stairs", "go down the steps and wait at the bottom"
        stop = Event("stop_stairs", {("stairs", end): "stairs"})
        if end in ("top", "bottom") and ev and ev[-1].kind in ("up", "down"):
            stop.fill[("end", "after")] = end
    elif goal is not None:
        stop.fill[("obj", "at")] = thing(goal)
        if ahead:
            stop.fill[("obj", "approach")] = thing(goal)
        to_goal = np.array([goal.x, goal.y]) - pos[path[-1]]
        if _angle_between(moves[-1], to_goal) > np.radians(45) and np.linalg.norm(to_goal) > 0.3:
            stop.fill[("dir", "side")] = _side(moves[-1], to_goal)
    if end is not None:
        pass
    elif doors[-1] >= 0:
        stop.fill[("door", "at")] = house.doors[doors[-1]].kind
    else:
        stop.fill[("room", "in")] = rtype(goal_room)
        if len(path) - 1 in ends:
            stop.fill[("room", "end")] = rtype(goal_room)
        if goal_room != rooms[0] and rtype(goal_room) not in lx.ON_PLACES:
            stop.fill[("room", "enter")] = rtype(goal_room)
        if rtype(goal_room) in lx.OUTDOOR:
            stop.fill[("out", "at")] = rtype(goal_room)
    ev.append(stop)
    if hall_z:
        ev = _unname_halls(ev)
    for e in ev:  # "walk across the patio", "stop on the balcony": an on-place is not "in"
        if e.fill.get(("room", "in")) in lx.ON_PLACES:
            e.fill[("room", "on")] = e.fill.pop(("room", "in"))
    # A turn straight before an entering or a doorway may say both in one clause.
    for i, e in enumerate(ev[:-1]):
        nxt = ev[i + 1]
        if e.kind == "turn" and nxt.kind == "enter":
            e.fill[("room", "enter")] = nxt.fill[("room", "enter")]
            e.joins[("room", "enter")] = i + 1
        if e.kind == "turn" and nxt.kind == "door":
            e.fill[("door", "through")] = nxt.fill[("door", "through")]
            e.joins[("door", "through")] = i + 1
        if e.kind in ("exit", "enter") and nxt.kind == "door":
            e.fill[("door", "through")] = nxt.fill[("door", "through")]
            e.joins[("door", "through")] = i + 1
        if e.kind == "door" and nxt.kind == "enter":
            e.fill[("room", "enter")] = nxt.fill[("room", "enter")]
            e.joins[("room", "enter")] = i + 1
    # A turn into the nth door of a room says the doorway too (an exit before it goes unsaid with it).
    for i, e in enumerate(ev):
        if ("nth", "door") not in e.fill:
            continue
        j = _past_exit(ev, i)
        if j < len(ev) and ev[j].kind == "door":
            e.fill[("door", "through")] = ev[j].fill[("door", "through")]
            e.joins[("door", "through")] = j
            if j == i + 2:
                e.joins[("nth", "door")] = i + 1
        else:
            del e.fill[("nth", "door")], e.fill[("dir", "side")]
    # A straight stretch or a walk down a hallway may end "until you get to" what comes next: the
    # doorway it reaches (an exit before it goes unsaid with it), the room it enters, or the
    # landmark it walks towards (its own).
    for i, e in enumerate(ev):
        if e.kind not in ("straight", "along"):
            continue
        if ("obj", "approach") in e.fill:
            e.fill[("until", "approach")] = e.fill[("obj", "approach")]
            continue
        j = _past_exit(ev, i)
        if j < len(ev) and ev[j].kind in ("door", "enter"):
            e.fill[("until", ev[j].kind)] = ev[j].fill[("door", "through") if ev[j].kind == "door" else ("room", "enter")]
            e.joins[("until", ev[j].kind)] = j
            if j == i + 2:
                e.joins[("until", "exit")] = i + 1
    return ev


def _past_exit(ev: list[Event], i: int) -> int:
    """The index of the event after ``ev[i]``, past one exit (said with the doorway after it: a
    clause that joins that doorway skips the exit at ``i + 1`` too)."""
    return i + 2 if i + 2 < len(ev) and ev[i + 1].kind == "exit" else i + 1


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


NTH_SIDE_M = 0.4
"""A doorway counts as on one side of a walk when its centre is this far (metres) off the line."""
NTH_GAP_M = 0.3
"""Doorways closer than this along the walk are side by side: which is first cannot be told."""


def _nth_door(house: House, room: int, taken: int, start: np.ndarray, u: np.ndarray, side: str) -> str | None:
    """The ordinal of doorway ``taken`` (an index of ``house.doors``) among ``room``'s doorways on
    the ``side`` of a walk from ``start`` along ``u``: "first", "second", "third", "last" (of
    three or more), or None where it cannot be told (the doorway is not off that side, or another
    is beside it)."""
    def place(d):
        v = np.asarray(house.doors[d].center, dtype=np.float64) - start
        return float(u @ v), float(u[0] * v[1] - u[1] * v[0])  # > 0: left, as _side

    along, lat = place(taken)
    if abs(lat) < NTH_SIDE_M or (lat > 0) != (side == "left"):
        return None
    others = [place(k) for k, d in enumerate(house.doors) if room in d.rooms and k != taken]  # ids are per level
    same = [a for a, b in others if abs(b) >= NTH_SIDE_M and (b > 0) == (lat > 0) and a > -NTH_GAP_M]
    if any(abs(a - along) <= NTH_GAP_M for a in same):
        return None
    before, after = sum(a < along for a in same), sum(a > along for a in same)
    if before < 3 and (before < 2 or after):
        return lx.ORDINALS[before]
    return "last" if not after else None


UNTIL_SLOTS = {"approach": ("obj", "approach"), "enter": ("room", "enter"), "door": ("door", "at")}
"""The slot of lexicon.UNTIL_PATTERNS that an "until" of each kind fills (a door is reached, "at")."""


HALL_END_M = 1.5
"""Metres: a viewpoint this close to a hallway's end wall is at the end of the hallway."""


def _by_stairs(house: House, xy: np.ndarray, floor: float, room: int, radius: float = STAIRS_RADIUS) -> str | None:
    """"bottom" or "top" where a viewpoint at ``xy`` on ``floor``, in ``room``, stands by the doorway
    of a stair hall's foot or head, else None: within ``LANDMARK_RADIUS`` of it from anywhere, or
    within ``radius`` in the room the doorway opens from (where the flight is in view)."""
    if house.room_level is None:
        return None
    for d in house.doors:
        hall = d.rooms[1]
        if hall < 0 or house.rooms[hall].type != lx.STAIRS_ROOM:
            continue
        level = house.room_level[d.rooms[0]]
        dist = float(np.hypot(*(np.asarray(d.center) - xy)))
        if abs(house.level_floor[level] - floor) > 0.5 or dist > (radius if room == d.rooms[0] else min(radius, LANDMARK_RADIUS)):
            continue
        return "bottom" if level == house.room_level[hall] else "top"
    return None


def _hallway_ends(house: House, pos: np.ndarray, path: list[int], rooms: list[int]) -> set[int]:
    """Positions on ``path`` where it has walked a hallway lengthwise (2 m or more) to its far end:
    the last viewpoint of such a stretch, within ``HALL_END_M`` of the end wall it walked towards."""
    out = set()
    i = 0
    while i < len(path):
        j = i
        while j + 1 < len(path) and rooms[j + 1] == rooms[i]:
            j += 1
        r = rooms[i]
        if 0 <= r < len(house.rooms) and house.rooms[r].type == "hallway" and j > i:
            room = house.rooms[r]
            ax = 0 if room.x1 - room.x0 >= room.y1 - room.y0 else 1
            lo, hi = (room.x0, room.x1) if ax == 0 else (room.y0, room.y1)
            a, b = pos[path[i]][ax], pos[path[j]][ax]
            if abs(b - a) >= 2.0 and ((b > a and hi - b <= HALL_END_M) or (b < a and b - lo <= HALL_END_M)):
                out.add(j)
        i = j + 1
    return out


ROOM_EVENTS = frozenset({"exit", "enter", "along", "straight", "approach"})
"""Events that are about their room: said of a stair hall, they are dropped."""


def _unname_halls(ev: list[Event]) -> list[Event]:
    """``ev`` with no stair hall named as a room: the events about one dropped, the others
    without their room slot (the flight is said by the "up", "down" and stairs events)."""
    out = []
    for e in ev:
        hall = [k for k, v in e.fill.items() if k[0] == "room" and v == lx.STAIRS_ROOM]
        if hall and e.kind in ROOM_EVENTS:
            continue
        for k in hall:
            del e.fill[k]
        out.append(e)
    return out


def _flight(house: House, graph: NavGraph, path: list[int], s: int, stair_seg, dz, landing) -> Event:
    """The "up" or "down" event of the flight whose first segment is ``s``: whether it covers the
    whole flight ("all the way up", "to the top") and, for a climb, which floor it reaches."""
    way = "up" if dz[s] > 0 else "down"
    e = Event(way, {("stairs", way): "stairs"})
    j = s
    while j + 1 < len(dz) and stair_seg[j + 1] and (dz[j + 1] > 0) == (dz[s] > 0):
        j += 1
    first, last = ("bottom", "top") if way == "up" else ("top", "bottom")
    if landing(path[s]) in (None, first) and landing(path[j + 1]) in (None, last):
        e.fill[("flight", "full")] = True
        floors = house.level_floor
        if way == "up" and floors and len(floors) > 1:
            z = graph.positions[:, 2] - graph.positions[:, 2].min()  # viewpoints stand above the floor
            level = lambda k: max(i for i, f in enumerate(floors) if f - floors[0] <= z[k] + 0.1)  # noqa: E731
            lo, hi = level(path[s]), level(path[j + 1])
            keys = tuple(k for k, true in (("next", hi == lo + 1), ("second", hi == 1), ("top", hi == len(floors) - 1))
                         if true)
            if keys and hi > lo:
                e.fill[("floor", "to")] = keys
    return e


def _straight(metres: float, room: str, towards: Thing | None) -> Event:
    e = Event("straight", {("room", "in"): room}, optional=True)
    paces = int(round(metres / lx.STEP_M))
    if paces in lx.STEP_WORDS:
        e.fill[("steps", "count")] = lx.STEP_WORDS[paces]
    if towards is not None:
        e.fill[("obj", "approach")] = towards
    if room == "hallway":
        e.fill[("room", "along")] = room
    return e


# ---------------------------------------------------------------- realisation


def realise(rng: np.random.Generator, events: list[Event], book: "phrasebook.Phrasebook | None" = None) -> str:
    """One instruction for ``events``: a mined pattern per event, R2R's connectives between."""
    book = book or phrasebook.default()
    clauses: list[tuple[str, str]] = []  # (event kind, clause)
    skip: set[int] = set()
    for i, e in enumerate(events):
        if i in skip or (e.optional and rng.random() < OPTIONAL_SKIP):
            continue
        kind, until = e.kind, _until(rng, book, e, skip)
        if until is not None:
            kind, said = until[0], until[1:]
        else:  # an ordinal doorway is said at R2R's rate, not whenever one can be told
            fill = e.fill if ("nth", "door") not in e.fill or rng.random() < lx.ORDINAL_RATE else \
                {k: v for k, v in e.fill.items() if k != ("nth", "door")}
            said = book.say(rng, e.kind, fill)
        if said is None:
            continue
        text, used = said
        skip.update(e.joins[k] for k in used if k in e.joins)
        if not clauses or text != clauses[-1][1]:
            clauses.append((kind, text))
    # Long paths: leave out what a follower can best do without (the turns and the stop stay).
    while len(clauses) > MAX_CLAUSES:
        least = min(PRIORITY[k] for k, _ in clauses)
        drop = [i for i, (k, _) in enumerate(clauses) if PRIORITY[k] == least]
        del clauses[int(drop[rng.integers(len(drop))])]
    return book.join(rng, [c for _, c in clauses])


def _until(rng: np.random.Generator, book: "phrasebook.Phrasebook", e: Event, skip: set[int]):
    """(kind, clause, used) for "walk down the hallway until you get to the kitchen", drawn for an
    event that can say it with chance lexicon.UNTIL_RATE, else None. The first half is the event's
    own clause without its landmark, from the patterns that do not already say where the stretch
    ends; the events the second half says are added to ``skip``."""
    keys = [k for k in e.fill if k[0] == "until" and k[1] in UNTIL_SLOTS]
    if not keys or rng.random() >= lx.UNTIL_RATE:
        return None
    key = keys[0]
    own = {k: v for k, v in e.fill.items() if k[0] != "until" and k != ("obj", "approach")}
    first = book.say(rng, e.kind, own,
                     where=lambda p: not lx.UNTIL_FIRST.search(p.text) and ("steps", "count") not in p.needs)
    second = book.say(rng, "until", {UNTIL_SLOTS[key[1]]: e.fill[key]})
    if first is None or second is None:
        return None
    skip.update(j for k, j in e.joins.items() if k[0] == "until")
    return (key[1] if key in e.joins else e.kind), f"{first[0]} until {second[0]}", first[1]


OPTIONAL_SKIP = 0.3
"""Chance that an optional event (a landmark passed, a straight stretch) goes unsaid."""
MAX_CLAUSES = 7
PRIORITY = {"exit": 0, "along": 0, "straight": 0, "approach": 1, "pass": 1, "door": 2, "enter": 3, "turn": 4,
            "around": 4, "stop": 5, "stairs_pass": 3, "up": 4.5, "down": 4.5, "stop_stairs": 5,
            "outside": 3.5, "inside": 3.5}
"""Which clauses a long instruction keeps: the highest; an exit is implied by the next doorway, and
going up or down stairs outranks a turn ("stop at the top" needs the climb said)."""


def make_episodes(house: House, graph: NavGraph, scan: str, rng: np.random.Generator, count: int, per_path: int) -> list[dict]:
    """R2R records (path_id local to the house; the stage's finish renumbers them)."""
    episodes = []
    for k, path in enumerate(sample_paths(graph, rng, count)):
        heading = float(rng.uniform(0, 2 * np.pi))
        events = path_events(house, graph, path, heading)
        pos = graph.positions[path]
        dist = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
        episodes.append({"path_id": k, "scan": scan, "path": [graph.ids[i] for i in path], "heading": round(heading, 6),
                         "distance": round(dist, 4), "instructions": [realise(rng, events) for _ in range(per_path)]})
    return episodes
