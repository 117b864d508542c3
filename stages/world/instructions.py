"""Seed instructions: R2R-like shortest paths with instructions generated from ground truth.

A path is cut into events (the start turn, rooms left and entered, turns, landmarks passed and
on which side, where to stop); each event is realised through one of several templates and the
clauses are joined with varied connectives, so three instructions of one path differ in wording.
"""
from __future__ import annotations

import numpy as np
from stages.graphlib import Graph

from stages.world.catalog import LANDMARKS, spoken_name
from stages.world.house import House
from stages.world.navgraph import NavGraph

MIN_NODES, MAX_NODES = 4, 7
MIN_DIST, MAX_DIST = 5.0, 20.0
LANDMARK_RADIUS = 2.0
MAX_CLAUSES = 6


def heading_of(a: np.ndarray, b: np.ndarray) -> float:
    """World heading from a to b: atan2(dx, dy), 0 along +y, clockwise from above."""
    return float(np.arctan2(b[0] - a[0], b[1] - a[1]))


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def sample_paths(graph: NavGraph, rng: np.random.Generator, count: int) -> list[list[int]]:
    """Up to ``count`` R2R-like shortest paths (node indices), in a random order of (start, goal)."""
    g = Graph.from_arrays(graph.ids, graph.positions, np.ones(len(graph.ids), dtype=bool), graph.adjacency)
    dist = g.distances()
    cand = []
    n = len(graph.ids)
    for a in range(n):
        for b in range(n):
            if a != b and MIN_DIST <= dist[a, b] <= MAX_DIST:
                cand.append((a, b))
    rng.shuffle(cand)
    paths = []
    for a, b in cand:
        p = [g.index[vp] for vp in g.shortest_path(g.ids[a], g.ids[b])]
        if MIN_NODES <= len(p) <= MAX_NODES:
            paths.append(p)
            if len(paths) >= count:
                break
    return paths


ROOM_WORDS = {"entryway": ("entryway", "foyer", "entrance"), "hallway": ("hallway", "hall", "corridor"),
              "living room": ("living room", "lounge"), "laundry room": ("laundry room",),
              "family room": ("family room", "tv room")}


def room_word(rng, rtype: str) -> str:
    return str(rng.choice(ROOM_WORDS.get(rtype, (rtype,))))


def _events(house: House, graph: NavGraph, path: list[int], heading: float):
    pos = graph.positions
    rooms = [graph.rooms[k] for k in path]
    doors = [graph.doorways[k] for k in path]
    ev = []
    first = heading_of(pos[path[0]], pos[path[1]])
    rel = wrap(first - heading)
    ev.append(("start", house.rooms[rooms[0]].type, _turn_word(rel, 0.5)))
    current = rooms[0]
    landmarks = [o for o in house.objects if o.category in LANDMARKS]
    goal_mark = _nearest_landmark(landmarks, pos[path[-1]], rooms[-1] if doors[-1] < 0 else -2, set())
    named = {goal_mark.id} if goal_mark is not None else set()
    for s in range(1, len(path)):
        here = pos[path[s]]
        if s < len(path) - 1:
            turn = wrap(heading_of(here, pos[path[s + 1]]) - heading_of(pos[path[s - 1]], here))
        else:
            turn = 0.0
        room_here = rooms[s] if doors[s] < 0 else None
        if doors[s] >= 0 and s + 1 < len(path):
            # a doorway viewpoint belongs to whichever room the path goes on into
            room_here = rooms[s + 1] if doors[s + 1] < 0 else rooms[s]
            ev.append(("door", None, None))
        if room_here is not None and room_here != current:
            ev.append(("enter", house.rooms[room_here].type, None))
            current = room_here
        if s < len(path) - 1:
            move = pos[path[s + 1]] - here
            best = _nearest_landmark(landmarks, here, current, named)
            if best is not None:
                to_obj = np.array([best.x, best.y]) - here[:2]
                side = move[0] * to_obj[1] - move[1] * to_obj[0]  # > 0: object is to the left
                named.add(best.id)
                ev.append(("pass", best.category, "left" if side > 0 else "right"))
            word = _turn_word(turn, np.radians(40))
            if word != "straight":
                ev.append(("turn", word, None))
    ev.append(("stop", goal_mark.category if goal_mark is not None else None,
               house.rooms[current].type if doors[-1] < 0 else "doorway"))
    return ev


def _nearest_landmark(objs, p, room, exclude):
    best, bd = None, LANDMARK_RADIUS
    for o in objs:
        if o.room != room or o.id in exclude:
            continue
        d = float(np.hypot(o.x - p[0], o.y - p[1]))
        if d < bd:
            best, bd = o, d
    return best


def _turn_word(rel: float, straight: float) -> str:
    if abs(rel) <= straight:
        return "straight"
    if abs(rel) > np.radians(150):
        return "around"
    return "right" if rel > 0 else "left"  # headings grow clockwise: positive is a right turn


T_START = {
    "straight": ["walk forward {inside}", "go straight ahead {inside}", "head forward {inside}", "move ahead {inside}"],
    "left": ["turn left {inside}", "make a left {inside}", "turn to your left {inside}", "face left {inside}"],
    "right": ["turn right {inside}", "make a right {inside}", "turn to your right {inside}", "face right {inside}"],
    "around": ["turn around {inside}", "turn all the way around {inside}", "spin around {inside}"],
}
T_INSIDE = ["in the {room}", "inside the {room}", "from the {room}", "", ""]
T_DOOR = ["go through the doorway", "walk through the door", "pass through the doorway", "head through the open door"]
T_ENTER = ["enter the {room}", "walk into the {room}", "go into the {room}", "continue into the {room}", "step into the {room}"]
T_ENTER_HALL = ["go down the {room}", "walk along the {room}", "enter the {room}", "head down the {room}"]
T_PASS = ["walk past the {obj} on your {side}", "pass the {obj} on your {side}", "go by the {obj}",
          "keep the {obj} on your {side}", "walk by the {obj} on your {side}", "continue past the {obj}"]
T_TURN = {"left": ["turn left", "make a left", "go left", "take a left"], "right": ["turn right", "make a right", "go right", "take a right"],
          "around": ["turn around", "double back"]}
T_STOP_OBJ = ["stop next to the {obj}", "wait by the {obj}", "stop in front of the {obj}", "stop when you reach the {obj}",
              "wait near the {obj}", "stop beside the {obj}", "stop at the {obj}"]
T_STOP_ROOM = ["stop in the {room}", "wait in the middle of the {room}", "stop once you are inside the {room}",
               "stop just inside the {room}"]
T_STOP_DOOR = ["stop in the doorway", "wait at the door", "stop at the entrance"]
JOIN = [", ", " and ", ", then ", ". ", " then ", ", and ", ". Then "]


def realise(rng: np.random.Generator, events) -> str:
    pick = lambda options: str(options[int(rng.integers(len(options)))])  # noqa: E731
    clauses = []
    for kind, a, b in events:
        if kind == "start":
            inside = pick(T_INSIDE).format(room=room_word(rng, a))
            clauses.append(pick(T_START[b]).format(inside=inside).strip())
        elif kind == "door":
            if rng.random() < 0.5:
                clauses.append(pick(T_DOOR))
        elif kind == "enter":
            clauses.append(pick(T_ENTER_HALL if a == "hallway" else T_ENTER).format(room=room_word(rng, a)))
        elif kind == "pass":
            if rng.random() < 0.6:
                clauses.append(pick(T_PASS).format(obj=spoken_name(a), side=b))
        elif kind == "turn":
            clauses.append(pick(T_TURN[a]))
        elif kind == "stop":
            if a is not None:
                clauses.append(pick(T_STOP_OBJ).format(obj=spoken_name(a)))
            elif b == "doorway":
                clauses.append(pick(T_STOP_DOOR))
            else:
                clauses.append(pick(T_STOP_ROOM).format(room=room_word(rng, b)))
    # collapse repeats ("go through the doorway, go through the doorway")
    dedup = [c for i, c in enumerate(clauses) if i == 0 or c != clauses[i - 1]]
    # long paths: keep the start, the stop and a random ordered subset of the middle
    if len(dedup) > MAX_CLAUSES:
        keep = np.sort(rng.choice(np.arange(1, len(dedup) - 1), MAX_CLAUSES - 2, replace=False))
        dedup = [dedup[0]] + [dedup[k] for k in keep] + [dedup[-1]]
    text = dedup[0]
    for c in dedup[1:]:
        j = pick(JOIN)
        text += j + (c[0].upper() + c[1:] if j == ". " else c)
    text = text[0].upper() + text[1:]
    return text + "."


def make_episodes(house: House, graph: NavGraph, scan: str, rng: np.random.Generator, count: int, per_path: int) -> list[dict]:
    """R2R records (path_id local to the house; the stage's finish renumbers them)."""
    episodes = []
    for k, path in enumerate(sample_paths(graph, rng, count)):
        heading = float(rng.uniform(0, 2 * np.pi))
        events = _events(house, graph, path, heading)
        pos = graph.positions[path]
        dist = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
        episodes.append({"path_id": k, "scan": scan, "path": [graph.ids[i] for i in path], "heading": round(heading, 6),
                         "distance": round(dist, 4), "instructions": [realise(rng, events) for _ in range(per_path)]})
    return episodes
