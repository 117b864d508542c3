"""Seed instructions on houses of several levels: a path that climbs says so ("go up the stairs"),
one that descends says "down", a goal on a landing is "the top" or "the bottom of the stairs", and
a house of one level never mentions stairs."""
from __future__ import annotations

import re

import numpy as np
import pytest

from stages.lib.graphlib import Graph
from stages.world.instructions import path_events, realise, sample_paths
from stages.world.levels import procedural_house

WORLD = dict(min_rooms=4, max_rooms=5, viewpoint_spacing=2.0, max_edge_length=4.0, prune_beta=0.6,
             max_levels=2, level_shares=[0.0, 1.0, 0.0])
STAIRS = r"(stairs|steps|staircase|stairway|stairwell|flight of stairs)"
UP = re.compile(rf"\b(up the {STAIRS}|upstairs|(climb|ascend) the {STAIRS})\b", re.I)
DOWN = re.compile(rf"\b(down the {STAIRS}|downstairs|descend the {STAIRS})\b", re.I)
ANY_STAIRS = re.compile(r"\b(stairs?|staircase|stairway|upstairs|downstairs)\b", re.I)


@pytest.fixture(scope="module")
def two_levels():
    house, _, graph = procedural_house(np.random.default_rng(7), WORLD, threads=1)
    return house, graph


def _path(graph, a: int, b: int) -> list[int]:
    g = Graph.from_arrays(graph.ids, graph.positions, np.ones(len(graph.ids), dtype=bool), graph.adjacency)
    return [g.index[vp] for vp in g.shortest_path(graph.ids[a], graph.ids[b])]


def _flight(house, graph) -> tuple[list[int], list[int]]:
    """(the hall's viewpoints from the bottom landing up, the viewpoints off the hall)."""
    hall = next(r.id for r in house.rooms if r.type == "stairs")
    on = sorted((k for k, r in enumerate(graph.rooms) if r == hall), key=lambda k: graph.positions[k, 2])
    return on, [k for k, r in enumerate(graph.rooms) if r != hall and graph.doorways[k] < 0]


def _texts(events, n=12, seed=0):
    rng = np.random.default_rng(seed)
    return [realise(rng, events) for _ in range(n)]


def test_climbing_and_descending_paths_say_up_and_down(two_levels):
    house, graph = two_levels
    on, off = _flight(house, graph)
    z = graph.positions[:, 2]
    lower = min(off, key=lambda k: np.linalg.norm(graph.positions[k] - graph.positions[on[0]]))
    upper = min((k for k in off if z[k] > z[on[-1]] - 0.1),
                key=lambda k: np.linalg.norm(graph.positions[k] - graph.positions[on[-1]]))
    up = _path(graph, lower, upper)
    assert z[up[-1]] - z[up[0]] > 2.0
    for path, kind, said, unsaid in ((up, "up", UP, DOWN), (up[::-1], "down", DOWN, UP)):
        events = path_events(house, graph, path, heading=0.0)
        kinds = [e.kind for e in events]
        assert kind in kinds and "enter" not in [k for k, e in zip(kinds, events) if ("room", "enter") in e.fill
                                                 and e.fill[("room", "enter")] == "stairs"]
        assert not any(v == "stairs" for e in events for (slot, _), v in e.fill.items() if slot == "room")
        for text in _texts(events):
            assert said.search(text) and not unsaid.search(text), text
            assert "the stairs room" not in text and not re.search(r"\b(enter|into|in) the stairs\b", text), text


def test_a_goal_on_a_landing_is_the_top_or_the_bottom_of_the_stairs(two_levels):
    house, graph = two_levels
    on, off = _flight(house, graph)
    z = graph.positions[:, 2]
    below = [k for k in off if z[k] < z[on[0]] + 0.1]
    above = [k for k in off if z[k] > z[on[-1]] - 0.1]
    far_below = max(below, key=lambda k: np.linalg.norm(graph.positions[k] - graph.positions[on[0]]))
    far_above = max(above, key=lambda k: np.linalg.norm(graph.positions[k] - graph.positions[on[-1]]))
    cases = ((_path(graph, far_below, on[-1]), "top", UP), (_path(graph, far_above, on[0]), "bottom", DOWN),
             (_path(graph, far_below, on[0]), "bottom", None), (_path(graph, far_above, on[-1]), "top", None))
    for path, end, way in cases:
        events = path_events(house, graph, path, heading=0.0)
        assert events[-1].kind == "stop_stairs" and ("stairs", end) in events[-1].fill
        for text in _texts(events):
            last = text.rstrip(".").split(".")[-1]
            # the top of a flight is its landing
            assert re.search(rf"\bat the {end}\b", last) or (end == "top" and " the landing" in last), text
            if way is not None:
                assert way.search(text), text


def test_sampled_paths_that_change_level_mention_stairs(two_levels):
    house, graph = two_levels
    z = graph.positions[:, 2]
    rng = np.random.default_rng(1)
    seen = 0
    for path in sample_paths(graph, rng, 60):
        climb = z[path[-1]] - z[path[0]]
        if abs(climb) < 1.0:
            continue
        seen += 1
        for text in _texts(path_events(house, graph, path, heading=float(rng.uniform(0, 2 * np.pi))), n=3):
            assert (UP if climb > 0 else DOWN).search(text), text
    assert seen >= 3


def test_a_house_of_one_level_never_mentions_stairs():
    from stages.world.house import generate_house
    from stages.world.navgraph import build_graph
    from stages.world.render import Renderer

    rng = np.random.default_rng(3)
    house = generate_house(rng, 5, 6)
    graph = build_graph(house, Renderer(house, nthreads=1), rng, 2.0, 4.0, 0.6)
    for path in sample_paths(graph, rng, 20):
        events = path_events(house, graph, path, heading=float(rng.uniform(0, 2 * np.pi)))
        assert not {"up", "down", "stop_stairs", "stairs_pass"} & {e.kind for e in events}
        for text in _texts(events, n=3):
            assert not ANY_STAIRS.search(text), text


def test_a_path_by_the_stairs_names_them(two_levels):
    """A path that does not take the stairs but ends by the foot of the flight stops "at the bottom
    of the stairs"; one that ends far from any stair doorway never names them."""
    from stages.world.instructions import LANDMARK_RADIUS
    house, graph = two_levels
    on, off = _flight(house, graph)
    hall = graph.rooms[on[0]]
    foot = next(d for d in house.doors if d.rooms[1] == hall and house.room_level[d.rooms[0]] == house.room_level[hall])
    z = graph.positions[:, 2]
    ground = [k for k in off if abs(z[k] - z[on[0]]) < 0.1]
    dist = {k: float(np.hypot(*(graph.positions[k, :2] - np.asarray(foot.center)))) for k in ground}
    near = min(ground, key=dist.get)
    assert dist[near] <= LANDMARK_RADIUS
    start = max((k for k in ground if 5.0 <= np.linalg.norm(graph.positions[k] - graph.positions[near]) <= 12.0), key=dist.get)
    path = _path(graph, start, near)
    assert not any(graph.rooms[k] == hall for k in path)
    events = path_events(house, graph, path, heading=0.0)
    assert events[-1].kind == "stop_stairs" and events[-1].fill == {("stairs", "bottom"): "stairs"}
    named = re.compile(rf"\b{STAIRS}\b", re.I)
    for text in _texts(events):
        assert named.search(text) and not UP.search(text) and not DOWN.search(text), text
    far = [k for k in ground if dist[k] > 2 * LANDMARK_RADIUS + 1]
    away = _path(graph, far[0], far[-1])
    if all(dist.get(k, 99) > LANDMARK_RADIUS for k in away):
        assert not any(named.search(t) for t in _texts(path_events(house, graph, away, heading=0.0)))
