"""The seed language on the whole house: outdoor places (going out onto the patio, coming back in),
room types and object categories with no hand-written words, every word true of its path, and a
vocabulary that grows with the world."""
from __future__ import annotations

import copy
import re

import numpy as np
import pytest

from stages.lib import textmetrics as tm
from stages.world import lexicon as lx
from stages.world.catalog import CATEGORIES, LANDMARKS
from stages.world.instructions import UNTIL_SLOTS, Thing, make_episodes, object_thing, path_events, realise, sample_paths
from stages.world.phrasebook import default

OUT_WORDS = {"outside", "outdoors"}
IN_WORDS = {"inside", "indoors", "house"}


def _words(phrases) -> set[str]:
    return {w for p in phrases for w in tm.tokens(p)}


@pytest.fixture(scope="module")
def outdoor_house():
    from stages.world.house import generate_house
    from stages.world.navgraph import build_graph
    from stages.world.render import Renderer

    for seed in range(3, 13):  # a house with a place one steps out onto (porch, patio, balcony)
        rng = np.random.default_rng(seed)
        house = generate_house(rng, 5, 6, outdoor=True)
        if any(r.type in lx.ON_PLACES for r in house.rooms):
            break
    else:  # no outdoor places in this catalogue: make a room with one door a patio
        leaf = next(r for r in house.rooms if sum(r.id in d.rooms for d in house.doors) == 1)
        leaf.type = "patio"
    graph = build_graph(house, Renderer(house, nthreads=1), rng, 2.0, 4.0, 0.6)
    return house, graph


@pytest.fixture(scope="module")
def two_levels():
    from stages.world.levels import procedural_house

    world = dict(min_rooms=4, max_rooms=5, viewpoint_spacing=2.0, max_edge_length=4.0, prune_beta=0.6,
                 max_levels=2, level_shares=[0.0, 1.0, 0.0])
    house, _, graph = procedural_house(np.random.default_rng(7), world, threads=1)
    return house, graph


def _types(house, graph, path) -> list[str]:
    return [house.rooms[graph.rooms[k]].type for k in path]


def _paths_between(house, graph, out_first: bool, n: int = 6) -> list[list[int]]:
    """Sampled paths that start indoors and end outdoors (or the reverse)."""
    got = []
    for path in sample_paths(graph, np.random.default_rng(0), 400):
        t = _types(house, graph, path)
        if (t[0] in lx.OUTDOOR) != out_first and (t[-1] in lx.OUTDOOR) == out_first and graph.doorways[path[-1]] < 0:
            got.append(path)
            if len(got) == n:
                break
    assert got
    return got


def test_going_outdoors_says_so_and_names_the_place(outdoor_house):
    house, graph = outdoor_house
    for path in _paths_between(house, graph, out_first=True):
        place = _types(house, graph, path)[-1]
        names = _words(lx.ROOM_SYNONYMS[place])
        events = path_events(house, graph, path, heading=0.0)
        assert "outside" in [e.kind for e in events]
        texts = [realise(np.random.default_rng(s), events) for s in range(6)]
        for text in texts:
            words = set(tm.tokens(text))
            assert words & (OUT_WORDS | names), text
            if place in lx.ON_PLACES:  # on the porch, not in it
                assert not re.search(rf"\b(in|into|inside) (the |a )?({'|'.join(lx.ROOM_SYNONYMS[place])})\b", text.lower()), text
        assert any(set(tm.tokens(t)) & names for t in texts), texts


def test_coming_in_says_so(outdoor_house):
    house, graph = outdoor_house
    for path in _paths_between(house, graph, out_first=False):
        events = path_events(house, graph, path, heading=0.0)
        assert "inside" in [e.kind for e in events]
        for s in range(6):
            text = realise(np.random.default_rng(s), events)
            assert set(tm.tokens(text)) & IN_WORDS, text


def test_an_indoor_path_never_goes_outside():
    from stages.world.house import generate_house
    from stages.world.navgraph import build_graph
    from stages.world.render import Renderer

    rng = np.random.default_rng(3)
    house = generate_house(rng, 5, 6)
    graph = build_graph(house, Renderer(house, nthreads=1), rng, 2.0, 4.0, 0.6)
    for path in sample_paths(graph, rng, 20):
        events = path_events(house, graph, path, heading=0.0)
        assert not {"outside", "inside"} & {e.kind for e in events}
        for s in range(3):
            assert not set(tm.tokens(realise(np.random.default_rng(s), events))) & (OUT_WORDS | {"indoors", "house"})


def test_categories_and_rooms_without_synonyms_are_named_by_their_catalogue_words(monkeypatch):
    book = default()
    rng = np.random.default_rng(0)
    bare = sorted(c for c in LANDMARKS if c not in lx.OBJECT_SYNONYMS and c not in book.synonyms["obj"])
    for c in bare:
        assert book.word(rng, "obj", Thing(c)) == CATEGORIES[c][1]
    monkeypatch.setitem(CATEGORIES, "zz_widget", ("objects", "widget"))
    assert book.word(rng, "obj", Thing("zz_widget")) == "widget"
    assert book.word(rng, "obj", "zz_widget") == "widget"
    assert book.word(rng, "room", "zz room") == "zz room"
    # every room type but the stair hall has words of its own
    from stages.world.catalog import ROOM_TYPES

    assert set(ROOM_TYPES) - set(lx.ROOM_SYNONYMS) == {lx.STAIRS_ROOM}


def _allowed(house, graph, path, events, book) -> set[str]:
    """The words an instruction of ``path`` may use: frame words, the templates' own words, and
    the words of what the path's events name."""
    allowed = set(lx.FRAME_WORDS) | set(lx.STEP_WORDS.values()) | {"then", "left", "right"}
    for kind in book.patterns.values():
        for p in kind:
            allowed |= {w for w in tm.tokens(_SLOTS.sub(" ", p.text))}
    allowed |= _words(book.joins[0])
    for e in events:
        for (slot, role), v in e.fill.items():
            if slot == "until":  # "until you get to the {room}": the room, object or doorway it ends at
                slot = UNTIL_SLOTS[role][0]
            if slot == "nth":  # "the second door on the left": the ordinal that is true of it
                allowed.add(v)
            elif slot == "room":
                allowed |= _words(book.synonyms["room"].get(v, (lx.room_words(v),))[0])
                allowed |= _words(book.sizes[v.size][0]) if v.size else set()
            elif slot == "obj":
                names = book.synonyms["obj"].get(v.category, (lx.object_words(v.category),))[0]
                allowed |= _words(names)
                allowed |= _words(w for a in v.adjectives for w in book.adjectives.get(a, ((),))[0])
                if v.count > 1:  # a group: "the armchairs", "the two beds"
                    allowed |= _words(lx.plural(w) for w in names) | {lx.NUMERALS.get(v.count, "")}
                if v.chairs:  # "the table and chairs"
                    allowed |= {"and", "chairs"}
            elif slot == "door":
                allowed |= _words(book.synonyms["door"][v][0])
            elif slot == "stairs":
                allowed |= _words(w for w, _ in lx.STAIRS_SYNONYMS["stairs"])
            elif slot == "few":
                allowed |= _words(w for w, _ in lx.FEW_SYNONYMS["steps"])
            elif slot == "floor":
                allowed |= _words(w for k in v for w, _ in lx.FLOOR_SYNONYMS[k])
    return allowed


_SLOTS = re.compile(r"\{\w+\}")
# words of the mined patterns that every path makes true (checked against FRAME_WORDS elsewhere)


def test_every_word_is_a_frame_word_or_true_of_the_path(outdoor_house, two_levels):
    book = default()
    seen = 0
    for house, graph in (outdoor_house, two_levels):
        rooms = {r.type for r in house.rooms}
        for path in sample_paths(graph, np.random.default_rng(2), 40):
            events = path_events(house, graph, path, heading=0.0)
            on_path = set(_types(house, graph, path))
            for e in events:
                for (slot, _), v in e.fill.items():
                    if slot == "room":
                        assert v in on_path, (e.kind, v)
                    if slot == "obj":
                        assert v in {object_thing(house, o) for o in house.objects}
            allowed = _allowed(house, graph, path, events, book)
            # words that belong to a room type the path does not visit are never said
            foreign = _words(w for t in rooms - on_path for w in lx.room_words(t)) - allowed
            for s in range(3):
                words = set(tm.tokens(realise(np.random.default_rng(s), events)))
                assert words <= allowed, (words - allowed, path)
                assert not words & foreign
                seen += 1
    assert seen >= 150


def test_size_words_only_for_large_and_small_rooms():
    from stages.world.instructions import Place

    book = default()
    rng = np.random.default_rng(0)
    sizes = _words(w for ws in lx.SIZE_SYNONYMS.values() for w in ws)
    plain = [book.word(rng, "room", Place("bedroom")) for _ in range(3000)]
    assert not _words(plain) & sizes
    large = [book.word(rng, "room", Place("bedroom", "large")) for _ in range(3000)]
    said = [w.split()[0] for w in large if w.split()[0] in sizes]
    assert set(said) <= {"large", "big"} and said
    assert abs(len(said) / len(large) - book.size_rate) < 0.01


def test_climbs_are_said_in_varied_words(two_levels):
    house, graph = two_levels
    z = graph.positions[:, 2]
    said = set()
    for path in sample_paths(graph, np.random.default_rng(1), 80):
        if abs(z[path[-1]] - z[path[0]]) < 1.0:
            continue
        events = path_events(house, graph, path, heading=0.0)
        for s in range(6):
            said |= set(tm.tokens(realise(np.random.default_rng(s), events)))
    stairs_words = {"stairs", "steps", "staircase", "stairway", "stairwell", "flight", "upstairs", "downstairs",
                    "landing", "top", "bottom", "floor", "level", "climb", "ascend", "descend"}
    assert len(said & stairs_words) >= 8, said & stairs_words


VOCAB_N = 600
VOCAB_MIN = 200
"""The seed pool's vocabulary at VOCAB_N instructions on the houses of ``_vocabulary_houses``.
Measured 2026-12-25: 220 words; the generator before the room synonyms of the new types, the
outdoor and wider stairs templates and the re-mined phrases (reconstructed: the earlier phrase
table and stairs templates, rooms named by their type, no outdoor events) said 190 there."""
NEW_ROOMS = ("library", "lounge", "rec room", "half bath", "utility room", "tv room", "gym", "bar", "spa")


def _vocabulary_houses(outdoor_house, two_levels):
    """Four houses whose indoor rooms take Matterport3D's other room types in turn (a type is a
    label: its words are what is measured), two with outdoor places, one of two levels."""
    from stages.world.house import generate_house
    from stages.world.navgraph import build_graph
    from stages.world.render import Renderer

    houses = [outdoor_house, two_levels]
    for seed in (11, 12):
        rng = np.random.default_rng(seed)
        house = generate_house(rng, 6, 8, outdoor=True)
        houses.append((house, build_graph(house, Renderer(house, nthreads=1), rng, 2.0, 4.0, 0.6)))
    out = []
    for k, (house, graph) in enumerate(houses):
        house = copy.deepcopy(house)
        indoor = [r for r in house.rooms if r.type not in lx.OUTDOOR | {"garage", lx.STAIRS_ROOM}]
        for i, r in enumerate(indoor[1::2]):  # every other room, so the common types stay too
            r.type = NEW_ROOMS[(i + 3 * k) % len(NEW_ROOMS)]
        out.append((house, graph))
    return out


def vocabulary_of(houses) -> int:
    texts = []
    for k, (house, graph) in enumerate(houses):
        for e in make_episodes(house, graph, f"v{k}", np.random.default_rng(k), 60, 3):
            texts += e["instructions"]
    assert len(texts) >= VOCAB_N
    sample = [texts[i] for i in np.random.default_rng(0).choice(len(texts), VOCAB_N, replace=False)]
    return len({w for t in sample for w in tm.tokens(t)})


def test_vocabulary_at_a_fixed_size(outdoor_house, two_levels):
    assert vocabulary_of(_vocabulary_houses(outdoor_house, two_levels)) >= VOCAB_MIN


def test_the_end_of_a_hallway_is_where_a_lengthwise_walk_reaches_its_far_wall():
    from types import SimpleNamespace

    from stages.world.instructions import _hallway_ends
    from stages.world.layout import Room

    house = SimpleNamespace(rooms=[Room(0, "kitchen", 0, 0, 4, 4), Room(1, "hallway", 4, 0, 12, 1.5)])
    pos = np.array([[2, 1], [5, 0.7], [7, 0.7], [9, 0.7], [11, 0.7], [8, 0.7]], dtype=float)
    assert _hallway_ends(house, pos, [0, 1, 2, 3, 4], [0, 1, 1, 1, 1]) == {4}  # 0.8 m from the end wall
    assert _hallway_ends(house, pos, [0, 1, 2, 3], [0, 1, 1, 1]) == set()  # 3 m short of it
    assert _hallway_ends(house, pos, [4, 5], [1, 1]) == set()  # back the way it came, 3 m
    kitchen = SimpleNamespace(rooms=[Room(0, "kitchen", 0, 0, 12, 1.5)])
    assert _hallway_ends(kitchen, pos, [1, 2, 3, 4], [0, 0, 0, 0]) == set()  # only hallways have ends
