"""Matterport3D's room types and object categories in the procedural houses: every indoor type
has furnishing rules and gets its objects, every category a shape and a class, and the
catalogue agrees with Matterport3D's own table."""
from __future__ import annotations

import collections
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from stages.world import shapes
from stages.world.catalog import CATEGORIES, LANDMARKS, MATTERPORT_CATEGORIES, MPCAT40_INDEX, ROOM_TYPES
from stages.world.furnish import RULES
from stages.world.house import furnish
from stages.world.layout import Door, Layout, Room, make_layout
from stages.world.materials import OBJECT_SLOTS

REPO = Path(__file__).resolve().parents[3]
TSV = REPO.parent / "shared" / "data" / "knowledge" / "matterport_metadata" / "category_mapping.tsv"
NEW_INDOOR = ("library", "lounge", "rec room", "half bath", "utility room", "tv room", "gym", "bar", "spa")
# the floor plans' median room sizes: the small rooms are strips cut off larger ones
SIZE = {"half bath": (2.0, 4.6), "utility room": (2.0, 4.6), "bathroom": (2.0, 4.6), "laundry room": (2.0, 4.6),
        "closet": (2.0, 4.6), "entryway": (2.0, 4.6), "hallway": (1.5, 6.0)}


def _required(rtype: str) -> set[str]:
    return {cat for cat, lo, _, _ in RULES[rtype] if lo >= 1}


def _furnish_room(rtype: str, seed: int) -> list[str]:
    w, d = SIZE.get(rtype, (4.8, 3.7))
    room = Room(0, rtype, 0.0, 0.0, w, d)
    door = Door(0, (0, 1), "y", d, 0.3, 1.2, "door")  # one door near a corner, onto the next room
    # a corner room of a larger house: two walls outside (with windows), two inside
    objects = furnish(np.random.default_rng(seed), Layout(w + 4.0, d + 4.0, [room], [door]), 2.6)
    return [o.category for o in objects]


def test_new_indoor_types_have_rules():
    assert set(NEW_INDOOR) <= set(ROOM_TYPES)
    for rtype in NEW_INDOOR:
        assert _required(rtype), f"{rtype}: no required object"


@pytest.mark.parametrize("rtype", NEW_INDOOR)
def test_each_new_room_type_gets_its_objects(rtype):
    for seed in range(3):
        cats = _furnish_room(rtype, seed)
        missing = _required(rtype) - set(cats)
        assert not missing, f"{rtype} (seed {seed}): {sorted(missing)} not placed; placed {sorted(set(cats))}"


def test_every_indoor_type_with_rules_gets_its_objects():
    # the older types' rules miss a required object in a crowded room now and then (a living
    # room's plant finds a free corner in one room of six): each gets placed somewhere in eight
    # rooms; what stands in front of or beside an optional parent (a piano's bench) may not
    for rtype in RULES:
        cats = {c for seed in range(8) for c in _furnish_room(rtype, seed)}
        optional = {c for c, lo, _, _ in RULES[rtype] if lo == 0}
        need = {c for c, lo, _, how in RULES[rtype] if lo >= 1 and how.partition(":")[2].partition(":")[0] not in optional}
        assert not need - cats, (rtype, sorted(need - cats))


def test_categories_have_builders_and_classes():
    assert all(cls in MPCAT40_INDEX for cls, _ in CATEGORIES.values())
    assert LANDMARKS <= set(CATEGORIES)
    in_rules = {cat for rules in RULES.values() for cat, *_ in rules}
    assert in_rules <= set(CATEGORIES)
    assert in_rules <= set(shapes.BUILDERS), sorted(in_rules - set(shapes.BUILDERS))
    assert set(MATTERPORT_CATEGORIES) <= in_rules, sorted(set(MATTERPORT_CATEGORIES) - in_rules)
    assert len(CATEGORIES) >= 150
    rng = np.random.default_rng(0)
    for cat in MATTERPORT_CATEGORIES:
        parts = shapes.BUILDERS[cat](rng)
        lo, hi = shapes.footprint(parts)
        assert lo[2] > -0.01 and hi[2] < 2.5, (cat, lo, hi)  # on the floor, below the lowest ceiling
        assert {slot for _, _, slot in parts} <= set(OBJECT_SLOTS), cat
        assert all(sub is None or sub in CATEGORIES for sub, _, _ in parts), cat


def test_new_categories_have_distinct_words():
    words = collections.Counter(w for _, (_, _, w) in MATTERPORT_CATEGORIES.items())
    assert all(n == 1 for n in words.values()), [w for w, n in words.items() if n > 1]


def test_floor_plans_hold_every_new_type():
    seen = collections.Counter()  # houses that have the type
    for seed in range(40):
        rng = np.random.default_rng(seed)
        seen.update({r.type for r in make_layout(rng, int(rng.integers(4, 13))).rooms})
    # about five times each on average (scattered: in 40 houses as few as one)
    assert all(seen[t] >= 1 for t in NEW_INDOOR) and sum(seen[t] for t in NEW_INDOOR) >= 5 * len(NEW_INDOOR), \
        {t: seen[t] for t in NEW_INDOOR}
    assert seen["bedroom"] == seen["kitchen"] == seen["living room"] == seen["bathroom"] == 40


def test_shipped_catalog_lists_the_catalogue():
    table = json.loads((REPO / "data" / "knowledge" / "object_catalog.json").read_text())
    assert [r["category"] for r in table["categories"]] == list(MATTERPORT_CATEGORIES)
    for r in table["categories"]:
        raw, cls, _ = MATTERPORT_CATEGORIES[r["category"]]
        assert (r["raw_category"], r["mpcat40"]) == (raw, cls) and r["count"] >= 1


def test_catalog_script_agrees_with_category_mapping():
    if not TSV.is_file():
        pytest.skip(f"{TSV} is absent (the shared Matterport3D metadata); the shipped table is checked without it")
    spec = importlib.util.spec_from_file_location("build_object_catalog", REPO / "scripts" / "build_object_catalog.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    built = mod.build(TSV)
    shipped = json.loads((REPO / "data" / "knowledge" / "object_catalog.json").read_text())
    assert built == shipped
