"""rooms/<scan>.json: round trip, and bad files named by file, record and field."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from schemas.errors import DataError
from schemas.rooms import RoomsFile, dump_rooms, key_node_count, load_rooms


def good() -> dict:
    return {
        "scan": "house-7",
        "key_node_fraction": 0.25,
        "betweenness": {"a": 0.0, "b": 0.6666666666666666, "c": 0.1 + 0.2, "d": 0.0,
                        "e": 0.123456789012345, "f": 0.0, "g": 0.0, "h": 0.0},
        "key_nodes": ["b", "c"],
        "rooms": [["a"], ["d", "e", "f"], ["g", "h"]],
    }


def write(path: Path, obj) -> Path:
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def test_round_trip_is_exact(tmp_path):
    rooms = RoomsFile.model_validate(good())
    path = write(tmp_path / "house-7.json", dump_rooms(rooms))
    again = load_rooms(path)
    assert again == rooms
    assert again.betweenness["c"] == 0.1 + 0.2  # floats survive bit for bit
    assert dump_rooms(again) == path.read_text()
    assert list(json.loads(path.read_text())) == ["scan", "key_node_fraction", "betweenness",
                                                  "key_nodes", "rooms"]


def test_key_node_count():
    assert key_node_count(0.1, 30) == 3
    assert key_node_count(0.1, 31) == 4
    assert key_node_count(0.1, 0) == 0
    assert key_node_count(1.0, 7) == 7
    assert key_node_count(0.0, 7) == 0


def _set(key, value):
    return lambda d: d.__setitem__(key, value)


@pytest.mark.parametrize("mutate, record, field, match", [
    (lambda d: d["rooms"][2].remove("h"), "h", "rooms", "neither a key node nor in a room"),
    (lambda d: d["rooms"][1].reverse(), "room 1", "rooms", "members are not sorted"),
    (lambda d: d["rooms"][2].insert(0, "a"), "room 2", "rooms", "also in room 0"),
    (lambda d: d["rooms"].append(["x"]), "room 3", "rooms", "no betweenness"),
    (lambda d: d["rooms"].append([]), "room 3", "rooms", "empty room"),
    (lambda d: d["rooms"].reverse(), "house-7", "rooms", "rooms are not sorted"),
    (lambda d: d["key_nodes"].append("a") or d["rooms"].pop(0), "house-7", "key_nodes", "expected ceil"),
    (lambda d: d.__setitem__("key_nodes", ["b", "e"]) or d["rooms"].__setitem__(1, ["c", "d", "f"]),
     "house-7", "key_nodes", "higher betweenness"),
    (lambda d: d["betweenness"].__setitem__("c", math.nan), "c", "betweenness", "not in"),
    (lambda d: d["betweenness"].__setitem__("c", 1.5), "c", "betweenness", "not in"),
    (lambda d: d["betweenness"].__setitem__("x_y", 0.0) or d["rooms"].append(["x_y"]), "x_y",
     "betweenness", "not a plain name"),
    (_set("scan", "house_7"), "house_7", "scan", "not a plain name"),
    (_set("key_node_fraction", 2.0), "house-7", "key_node_fraction", "less than or equal"),
    (lambda d: d.pop("rooms"), "house-7", "rooms", "required"),
    (_set("extra", 1), "house-7", "extra", "not permitted"),
    (lambda d: d["key_nodes"].__setitem__(0, 3), "house-7", "key_nodes.0", "string"),
    (lambda d: d["betweenness"].__setitem__("c", "0.5"), "house-7", "betweenness.c", "number"),
    (_set("key_node_fraction", "0.1"), "house-7", "key_node_fraction", "number"),
])
def test_bad_rooms_files_name_file_record_field(tmp_path, mutate, record, field, match):
    data = good()
    mutate(data)
    path = write(tmp_path / "house-7.json", data)
    with pytest.raises(DataError, match=match) as err:
        load_rooms(path)
    assert (err.value.file, err.value.record, err.value.field) == (str(path), record, field)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("text, match", [("", "empty file"), ("{", "malformed JSON"),
                                         ("[1, 2]", "valid dictionary")])
def test_unreadable_rooms_files(tmp_path, text, match):
    path = write(tmp_path / "r.json", text)
    with pytest.raises(DataError, match=match) as err:
        load_rooms(path)
    assert err.value.file == str(path)


def test_models_built_in_code_are_checked_too():
    data = good()
    data["key_nodes"] = ["b"]
    with pytest.raises(DataError, match="rooms/house-7.json") as err:
        RoomsFile(**data)
    assert err.value.field == "key_nodes"
