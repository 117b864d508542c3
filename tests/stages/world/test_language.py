"""The seed language: the R2R phrase miner on a handful of sentences, and the realiser's truth."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from stages.world import lexicon as lx
from stages.world.phrasebook import PHRASES, Phrasebook, default

REPO = Path(__file__).resolve().parents[3]


def _miner():
    spec = importlib.util.spec_from_file_location("derive_r2r_language", REPO / "scripts" / "derive_r2r_language.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


SENTENCES = [
    "Walk past the couch on your left and turn left into the kitchen. Stop next to the fridge.",
    "walk past the sofa on your right, then turn right into the bedroom. Stop next to the bed.",
    "Walk past the bed on your left and turn left into the hallway. Wait by the stairs.",
    "Walk past the desk on your right and turn right into the office. Stop next to the desk.",
    "walk past the table on your left and turn left into the dining room. stop next to the table.",
    "Go up the stairs and walk past the marilyn statue on your left.",
]


def test_miner_abstracts_slots_and_keeps_frequent_generic_clauses(monkeypatch):
    miner = _miner()
    monkeypatch.setattr(miner, "MIN_COUNT", 5)
    out = miner.mine(SENTENCES)
    pats = {p["text"]: p for kind in out["patterns"].values() for p in kind}
    passing = pats["walk past the {obj} on your {dir}"]
    # Five, not six: "past the marilyn statue" has a word ("marilyn") that is not true of every house.
    assert passing["count"] == 5 and passing["roles"] == {"obj": "pass", "dir": "side"}
    assert passing in out["patterns"]["pass"]
    turn = pats["turn {dir} into the {room}"]
    assert turn["count"] == 5 and turn["roles"] == {"dir": "turn", "room": "enter"}
    assert turn in out["patterns"]["turn"]
    # "stop next to the {obj}" is in only 4 of the sentences: under MIN_COUNT, not kept.
    assert "stop next to the {obj}" not in pats
    # Stairs are not a frame word: no clause about them survives.
    assert not any("stairs" in t for t in pats)
    assert dict(out["synonyms"]["obj"]["sofa"]) == {"couch": 1, "sofa": 1}
    assert ["and", 5] in out["joins"]


def test_miner_counts_colours_and_materials_before_objects():
    miner = _miner()
    out = miner.mine(["Walk past the white couch and stop next to the wooden table.",
                      "Walk past the couch and stop next to the gray table.", "Turn left into the kitchen."])
    adj = out["adjectives"]
    assert adj["rate"] == 3 / 4  # of four object names, three have a colour or material word
    assert dict(adj["colour"]["white"]) == {"white": 1} and dict(adj["colour"]["grey"]) == {"grey": 1, "gray": 1}
    assert dict(adj["material"]["wood"]) == {"wooden": 1, "wood": 1}  # unseen words keep a count of one
    # The adjective is part of the slot, not of the pattern.
    assert miner.abstract("walk past the white couch")[0] == "walk past the {obj}"


def test_colour_names():
    from stages.world.instructions import colour_name

    named = {(1, 1, 1): "white", (0.05, 0.05, 0.05): "black", (0.5, 0.5, 0.52): "grey", (0.85, 0.1, 0.1): "red",
             (0.45, 0.3, 0.15): "brown", (0.9, 0.85, 0.7): "beige", (0.2, 0.6, 0.2): "green", (0.2, 0.3, 0.8): "blue",
             (0.5, 0.2, 0.7): "purple", (0.9, 0.85, 0.2): "yellow", (0.9, 0.4, 0.7): "pink"}
    for rgb, name in named.items():
        assert colour_name(rgb) == name, rgb
        assert name in lx.COLOUR_SYNONYMS


def test_objects_are_described_by_their_own_materials(house_and_graph):
    from stages.world.instructions import colour_name, object_thing

    house, _ = house_and_graph
    sofa = next(o for o in house.objects if o.category == "sofa")
    thing = object_thing(house, sofa)
    fabric = house.bank.materials[house.bank.index("obj-fabric")].texture.reshape(-1, 3).mean(0) / 255
    assert thing.adjectives == (colour_name(fabric),)  # a sofa is mostly its fabric
    bed = next(o for o in house.objects if o.category == "bed")
    assert "wood" in object_thing(house, bed).adjectives  # its frame, larger than the mattress


def test_phrasebook_says_only_true_adjectives_at_r2rs_rate():
    from stages.world.instructions import Thing

    book = default()
    rng = np.random.default_rng(0)
    words = [book.word(rng, "obj", Thing("sofa", ("red", "wood"))) for _ in range(4000)]
    said = [w.split()[0] for w in words if len(w.split()) > 1]
    assert set(said) <= {"red", "wooden", "wood"}
    assert abs(len(said) / len(words) - book.adjective_rate) < 0.02
    assert all(w in ("couch", "sofa") for w in (book.word(rng, "obj", Thing("sofa")) for _ in range(50)))


def test_groups_are_plural_and_tables_have_their_chairs():
    from stages.world.house import house_from_layout
    from stages.world.instructions import Thing, object_thing
    from stages.world.layout import Layout, Room

    assert [lx.plural(w) for w in ("chair", "couch", "bookshelf", "chest of drawers", "theater seats", "dress")] == \
        ["chairs", "couches", "bookshelves", "chests of drawers", "theater seats", "dresses"]
    book = default()
    rng = np.random.default_rng(0)
    pair = [book.word(rng, "obj", Thing("bed", (), 2)) for _ in range(2000)]
    plural = [w for w in pair if w.split()[-1] == "beds"]
    assert abs(len(plural) / len(pair) - lx.PLURAL_RATE) < 0.04
    assert abs(sum(w.startswith("two ") for w in plural) / len(plural) - lx.NUMERAL_SHARE) < 0.05
    assert not any(w.endswith("beds") for w in (book.word(rng, "obj", Thing("bed")) for _ in range(200)))
    tables = [book.word(rng, "obj", Thing("dining_table", (), 1, True)) for _ in range(3000)]
    with_chairs = sum(w.endswith("table and chairs") for w in tables) / len(tables)
    assert abs(with_chairs - lx.TABLE_CHAIRS_RATE) < 0.02  # every dining table word ends in "table"
    # a furnished dining room: its table has its chairs round it
    house = house_from_layout(np.random.default_rng(0), Layout(5.0, 4.2, [Room(0, "dining room", 0.0, 0.0, 5.0, 4.2)], []))
    table = next(o for o in house.objects if o.category == "dining_table")
    assert object_thing(house, table).chairs
    chairs = [o for o in house.objects if o.category == "dining_chair" and o.room == table.room]
    assert len(chairs) >= 2


def test_slot_roles_follow_their_prepositions():
    assert lx.slot_role("room", ["walk", "into"]) == "enter"
    assert lx.slot_role("room", ["exit", "the"]) == "exit"
    assert lx.slot_role("room", ["walk", "down", "the"]) == "along"
    assert lx.slot_role("obj", ["stop", "in", "front", "of", "the"]) == "at"
    assert lx.slot_role("obj", ["walk", "past", "the"]) == "pass"
    assert lx.slot_role("dir", ["walk", "past", "the", "{obj}", "on", "your"]) == "side"
    assert lx.slot_role("dir", ["turn", "to", "your"]) == "turn"
    assert lx.slot_role("dir", ["make", "a"]) == "turn"


def test_shipped_phrase_table_holds_only_slots_and_frame_words():
    table = json.loads(PHRASES.read_text())
    assert table["min_count"] >= 5
    for kind, entries in table["patterns"].items():
        assert entries, f"no pattern of kind {kind}"
        for p in entries:
            assert p["count"] >= table["min_count"]
            for w in p["text"].split():
                assert w in lx.FRAME_WORDS or w.strip("{}") in ("room", "obj", "door", "dir", "steps"), (kind, p["text"])
            for slot, role in p["roles"].items():
                assert role in lx.EVENT_ROLES[kind][slot]


def test_phrasebook_fills_only_what_an_event_offers():
    book = default()
    rng = np.random.default_rng(0)
    fill = {("obj", "pass"): "sofa", ("dir", "side"): "left", ("room", "in"): "living room"}
    for _ in range(50):
        text, used = book.say(rng, "pass", fill)
        assert used <= set(fill)
        assert "couch" in text or "sofa" in text
        assert "right" not in text
    # Every passing pattern names what is passed: without an object there is nothing to say.
    assert book.say(rng, "pass", {}) is None


def test_phrasebook_joins_sentences_with_capitals():
    book = Phrasebook({"patterns": {}, "synonyms": {"room": {}, "obj": {}, "door": {}}, "joins": [[".", 1]]})
    assert book.join(np.random.default_rng(0), ["walk ahead", "stop"]) == "Walk ahead. Stop."


@pytest.fixture(scope="module")
def house_and_graph():
    from stages.world.house import generate_house
    from stages.world.navgraph import build_graph
    from stages.world.render import Renderer

    rng = np.random.default_rng(3)
    house = generate_house(rng, 5, 6)
    graph = build_graph(house, Renderer(house), rng, 2.0, 4.0, 0.6)
    return house, graph


def test_events_are_true_of_the_path(house_and_graph):
    from stages.world.instructions import object_thing, path_events, sample_paths

    house, graph = house_and_graph
    rng = np.random.default_rng(0)
    for path in sample_paths(graph, rng, 20):
        events = path_events(house, graph, path, heading=0.0)
        assert events[-1].kind == "stop"
        rooms_on_path = {house.rooms[graph.rooms[k]].type for k in path}
        for e in events:
            for (slot, role), value in e.fill.items():
                if slot == "room":
                    assert value in rooms_on_path
                if slot == "obj":
                    assert value in {object_thing(house, o) for o in house.objects}
        entered = [e.fill[("room", "enter")] for e in events if e.kind == "enter"]
        assert all(r in rooms_on_path for r in entered)


def test_episodes_vary_in_wording(house_and_graph):
    from stages.world.instructions import make_episodes

    house, graph = house_and_graph
    eps = make_episodes(house, graph, "t0", np.random.default_rng(1), 20, 3)
    texts = [t for e in eps for t in e["instructions"]]
    assert len(set(texts)) / len(texts) > 0.95
    assert all(t[0].isupper() and t.endswith(".") for t in texts)
