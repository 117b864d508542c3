"""Ten random generated instructions beside what their paths do, to read as a user would."""
from __future__ import annotations

import math

import numpy as np

from stages.qa.builder import Report, section, table

EXAMPLES = 10
TURN_DEG = 40.0
START_DEG = 30.0
"""Degrees: as the seed instructions count a turn at a viewpoint, and at the start."""
NEAR_M = 2.0


def _turn(rel_deg: float, straight: float) -> str:
    rel = (rel_deg + 180) % 360 - 180
    if abs(rel) <= straight:
        return "straight"
    if abs(rel) > 150:
        return "around"
    return "right" if rel > 0 else "left"  # headings grow clockwise


def path_summary(house: dict, path: list[str], heading: float) -> dict:
    """How the path starts (from ``heading``), the rooms walked through, turns and the objects
    near the goal, from the house's ground truth."""
    vps = {v["id"]: v for v in house["viewpoints"]}
    room_type = {r["id"]: r["type"] for r in house["rooms"]}
    rooms: list[str] = []
    for vp in path:
        v = vps[vp]
        name = "doorway" if v.get("doorway", -1) >= 0 else room_type.get(v["room"], "?")
        if not rooms or rooms[-1] != name:
            rooms.append(name)
    pos = [np.array(vps[vp]["position"][:2]) for vp in path]
    first = pos[1] - pos[0]
    start = _turn(math.degrees(math.atan2(first[0], first[1]) - heading), START_DEG)
    turns = []
    for s in range(1, len(path) - 1):
        a, b = pos[s] - pos[s - 1], pos[s + 1] - pos[s]
        word = _turn(math.degrees(math.atan2(b[0], b[1]) - math.atan2(a[0], a[1])), TURN_DEG)
        if word != "straight":
            turns.append(f"{word} at {s + 1}")
    goal = pos[-1]
    goal_room = vps[path[-1]]["room"]
    near = sorted({o["category"].replace("_", " ") for o in house["objects"]
                   if o["room"] == goal_room and math.dist(o["center"][:2], goal) < NEAR_M})
    return {"start": start, "rooms": rooms, "turns": turns, "near_goal": near}


def build(r: Report) -> dict:
    eps = [e for e in r.data.generated_eps if e.scan in r.data.houses]
    if not eps:
        return section("examples", "Generated instructions and their paths", absent="No generated annotations.")
    rng = np.random.default_rng(r.seed)
    rows, listed = [], []
    for i in sorted(rng.choice(len(eps), min(EXAMPLES, len(eps)), replace=False)):
        e = eps[i]
        s = path_summary(r.data.houses[e.scan], e.path, e.heading)
        text = e.instructions[int(rng.integers(len(e.instructions)))]
        rows.append([text, f"{e.scan} #{e.path_id}: {len(e.path)} viewpoints, {e.distance or 0:.1f} m",
                     s["start"], " > ".join(s["rooms"]), ", ".join(s["turns"]) or "none", ", ".join(s["near_goal"]) or "nothing"])
        listed.append({"path_id": e.path_id, "scan": e.scan, "instruction": text, **s})
    r.metrics["examples"] = listed
    return section("examples", "Generated instructions and their paths",
                   tables=[table(["instruction", "path", "first turn", "rooms walked", "turns (at viewpoint)", "near the goal (2 m)"], rows)],
                   notes=["Read each against its path: rooms and turns are the house's ground truth along the path."])
