"""Two of R2R's constructions the seed instructions now have: "walk down the hallway until you get
to the kitchen" (a stretch and what ends it, one clause) and "take the second door on the left"
(a doorway's ordinal among the room's doorways on that side of the walk)."""
from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from stages.world import lexicon as lx
from stages.world.instructions import Event, _nth_door, path_events, realise, sample_paths
from stages.world.layout import Door
from stages.world.levels import procedural_house


def _hall(extra: list[Door] = ()):
    """A hallway (room 0) 2 m wide along y from 0 to 10: doorways at y = 2, 5, 8 on its x = 0 wall
    (the left of a walk towards +y) and one at y = 5 on its x = 2 wall (the right)."""
    doors = [Door(0, (0, 1), "x", 0.0, 1.6, 2.4, "door"), Door(1, (0, 2), "x", 0.0, 4.6, 5.4, "door"),
             Door(2, (0, 3), "x", 0.0, 7.6, 8.4, "door"), Door(3, (0, 4), "x", 2.0, 4.6, 5.4, "door"),
             Door(4, (5, 6), "x", 0.0, 3.0, 3.8, "door"),  # another room's: never counted
             *extra]
    return SimpleNamespace(doors=doors)


START, NORTH = np.array([1.0, 0.0]), np.array([0.0, 1.0])


def test_a_doorway_is_counted_among_those_on_its_side_ahead_of_the_walk():
    house = _hall()
    assert [_nth_door(house, 0, d, START, NORTH, "left") for d in (0, 1, 2)] == ["first", "second", "last"]
    assert _nth_door(house, 0, 3, START, NORTH, "right") == "first"
    assert _nth_door(house, 0, 1, START, NORTH, "right") is None  # it is on the left
    # walked from y = 3: the doorway at y = 2 is behind, so y = 5 is the first
    assert _nth_door(house, 0, 1, np.array([1.0, 3.0]), NORTH, "left") == "first"
    # walked the other way (from y = 10 towards -y), the left is the x = 2 wall
    assert _nth_door(house, 0, 3, np.array([1.0, 10.0]), -NORTH, "left") == "first"
    assert _nth_door(house, 0, 2, np.array([1.0, 10.0]), -NORTH, "right") == "first"


def test_a_doorway_beside_another_has_no_ordinal():
    house = _hall([Door(5, (0, 7), "x", 0.0, 5.0, 5.4, "door")])  # 0.2 m along from the one at y = 5
    assert _nth_door(house, 0, 1, START, NORTH, "left") is None
    assert _nth_door(house, 0, 0, START, NORTH, "left") == "first"


def test_until_says_the_stretch_and_what_ends_it_in_one_clause(monkeypatch):
    monkeypatch.setattr(lx, "UNTIL_RATE", 1.0)
    events = [Event("along", {("room", "along"): "hallway"}), Event("exit", {("room", "exit"): "hallway"}),
              Event("door", {("door", "through"): "door", ("room", "exit"): "hallway"}),
              Event("enter", {("room", "enter"): "kitchen"}), Event("stop", {("room", "in"): "kitchen"})]
    events[0].fill[("until", "door")] = "door"
    events[0].joins.update({("until", "door"): 2, ("until", "exit"): 1})
    rng = np.random.default_rng(0)
    for _ in range(20):
        text = realise(rng, events).lower()
        m = re.match(r"(.*?) until you (get to|reach) the (doorway|door|open door)\b", text)
        assert m and re.search(r"\b(hallway|hall|corridor)\b", m.group(1)), text
        assert not re.search(r"\b(into|enter|end of|all the way)\b", m.group(1)), text
        rest = text[m.end():]  # the exit and the doorway went with the until; the entering is still said
        assert not re.search(r"\b(exit the hall(way)?|out of the hall(way)?|through the (door|doorway))\b", rest), text
        assert "kitchen" in rest, text


def test_houses_say_until_and_ordinals_and_only_where_true():
    world = dict(min_rooms=6, max_rooms=8, viewpoint_spacing=2.0, max_edge_length=4.0, prune_beta=0.6)
    texts, ordinals = [], 0
    for seed in range(4):
        house, _, graph = procedural_house(np.random.default_rng(seed), world, threads=1)
        rng = np.random.default_rng(seed)
        for path in sample_paths(graph, rng, 60):
            events = path_events(house, graph, path, heading=0.0)
            for e in events:
                if ("nth", "door") in e.fill:
                    ordinals += 1
                    assert e.kind == "turn" and e.fill[("dir", "side")] == e.fill[("dir", "turn")]
                    assert ("door", "through") in e.fill  # the doorway is said with it
            texts += [realise(rng, events) for _ in range(3)]
    assert ordinals > 0
    lower = [t.lower() for t in texts]
    share = np.mean([" until you " in t for t in lower])
    assert 0.02 < share < 0.2, share  # R2R: 7.1%
    assert any(re.search(r"\b(first|second|third|last) (door|doorway|open door|archway|opening) (on|to) (the|your) "
                         r"(left|right)\b", t) for t in lower)
    # an until never repeats the landmark its first half walks towards
    for t in lower:
        for clause in re.split(r"[.,]| and ", t):
            if " until you " in clause:
                first, _, second = clause.partition(" until you ")
                assert not re.search(r"\b(towards?|to) the\b", first), clause


@pytest.mark.parametrize("name", ["UNTIL_PATTERNS", "ORDINAL_PATTERNS"])
def test_the_templates_use_only_frame_words_and_their_slots(name):
    for kind, entries in getattr(lx, name).items():
        for text, count, roles in entries:
            assert count >= 5
            slots = set(re.findall(r"\{(\w+)\}", text))
            assert slots == set(roles), text
            words = re.sub(r"\{\w+\}", " ", text).split()
            assert all(w in lx.FRAME_WORDS for w in words), text
