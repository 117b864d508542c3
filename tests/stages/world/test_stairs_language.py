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
