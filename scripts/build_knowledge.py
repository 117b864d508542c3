"""Build the small knowledge base the seed agents SSR and VLN-KHVR read, once.

    .venv/bin/python scripts/build_knowledge.py --dataset DIR \
        [--regions ../shared/data/knowledge/matterport_metadata/region_labels.json]

``DIR`` is an envdream dataset made with the default profile (``make augment``; its world stage
alone is enough): the script counts, over the rooms of its *train* houses, which mpcat40 object
classes and which objects (by their spoken names) occur together in one room and in which room
types. Writes, beside ``data/knowledge/PROVENANCE.md``:

- ``data/knowledge/graph.json``: the prior knowledge graph (docs/validation.md 3.5): nodes are the
  mpcat40 object classes present in the houses and the room types; an object-object edge when
  the pointwise mutual information (PMI) of the two occurring in one room is >= ``MIN_PMI``, a
  room-object edge when the PMI of the class and the room type is >= ``MIN_PMI``, and the
  room-object facts of the Matterport3D region notes ("bathroom: should have a toilet and a
  sink"). Every edge says where it came from and its counts.
- ``data/knowledge/sentences.json``: short knowledge sentences for retrieval (docs/validation.md 3.6):
  "a toilet in a bathroom" for each (object, room type) and "a sink near a mirror" for each pair
  of objects with positive PMI in at least ``MIN_ROOMS`` rooms, the region-note facts, each with
  its source.

The default run reads only these files (nothing from ``../shared``); they are small JSON.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from itertools import combinations
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from schemas.layout import Dataset  # noqa: E402
from stages.lib.text import split_words  # noqa: E402
from stages.world.catalog import CATEGORIES, MPCAT40_INDEX, ROOM_TYPES, spoken_name  # noqa: E402

OUT = REPO / "data" / "knowledge"
MIN_PMI = 0.5
MIN_ROOMS = 3
NOT_OBJECTS = {"void", "wall", "floor", "ceiling", "door", "window", "stairs", "column", "beam", "railing",
               "misc", "objects", "unlabeled"}
"""mpcat40 classes that are not objects (docs/validation.md section 4); ``furniture`` and the rest are."""
REGION_ROOMS = {"bathroom": "bathroom", "bedroom": "bedroom", "closet": "closet", "dining room": "dining room",
                "entryway/foyer/lobby": "entryway", "familyroom": "family room", "hallway": "hallway",
                "laundryroom/mudroom": "laundry room", "kitchen": "kitchen", "living room": "living room",
                "office": "office", "library": "library", "lounge": "lounge", "rec/game": "rec room", "toilet": "half bath",
                "utilityroom/toolroom": "utility room", "tv": "tv room", "workout/gym/exercise": "gym", "bar": "bar",
                "spa/sauna": "spa", "stairs": "stairs", "garage": "garage", "porch/terrace/deck/driveway": "porch",
                "balcony": "balcony", "outdoor areas containing grass, plants, bushes, trees, etc.": "yard"}
"""Matterport3D region names -> the procedural houses' room types (the other regions have none)."""


def pmi(n_ab: int, n_a: int, n_b: int, n: int) -> float:
    return math.log(n_ab * n / (n_a * n_b)) if n_ab else float("-inf")


def article(words: str) -> str:
    plural = words.endswith("s") and not words.endswith(("ss", "us")) or words in {"clothes"}
    if plural:
        return words
    return ("an " if words[0] in "aeiou" else "a ") + words


def room_objects(ds: Dataset) -> list[tuple[str, set[str], set[str]]]:
    """(room type, mpcat40 classes, fine categories) of every room of the train houses."""
    out = []
    for scan in ds.houses(["train"]):
        house = ds.house(scan)
        by_room: dict[int, tuple[set, set]] = {r.id: (set(), set()) for r in house.rooms}
        for o in house.objects:
            if o.room in by_room and o.mpcat40 not in NOT_OBJECTS:
                by_room[o.room][0].add(o.mpcat40)
                by_room[o.room][1].add(o.category)
        out += [(r.type, *by_room[r.id]) for r in house.rooms]
    return out


def region_facts(path: Path | None) -> list[dict]:
    """Room-object facts of the region notes that say what a room "should have"."""
    if path is None or not path.is_file():
        return []
    words_to_class = {tuple(split_words(w)): c for c, (cls, w) in CATEGORIES.items() if cls not in NOT_OBJECTS}
    facts = []
    for code, region in json.loads(path.read_text()).items():
        room = REGION_ROOMS.get(region["name"])
        note = region.get("note", "")
        if room is None or "should have" not in note:
            continue
        words = split_words(note.split("should have", 1)[1])
        for n in (3, 2, 1):
            for i in range(len(words) - n + 1):
                cat = words_to_class.get(tuple(words[i:i + n]))
                if cat is not None and not any(f["category"] == cat for f in facts if f["room"] == room):
                    facts.append({"room": room, "category": cat, "mpcat40": CATEGORIES[cat][0],
                                  "source": f"Matterport3D region note {code!r} ({region['name']}): {note!r}"})
    return facts


def build(ds: Dataset, regions: Path | None) -> tuple[dict, list[dict]]:
    rooms = room_objects(ds)
    n = len(rooms)
    cls_count = Counter(c for _, cs, _ in rooms for c in cs)
    cat_count = Counter(c for _, _, cs in rooms for c in cs)
    type_count = Counter(t for t, _, _ in rooms)
    pair_cls = Counter(p for _, cs, _ in rooms for p in combinations(sorted(cs), 2))
    pair_cat = Counter(p for _, _, cs in rooms for p in combinations(sorted(cs), 2))
    room_cls = Counter((t, c) for t, cs, _ in rooms for c in cs)
    room_cat = Counter((t, c) for t, _, cs in rooms for c in cs)
    facts = region_facts(regions)

    classes = sorted(cls_count, key=lambda c: MPCAT40_INDEX[c])
    nodes = [{"name": c, "kind": "object", "mpcat40": MPCAT40_INDEX[c], "rooms": cls_count[c]} for c in classes]
    nodes += [{"name": t, "kind": "room", "mpcat40": None, "rooms": type_count[t]} for t in ROOM_TYPES]
    edges = []
    for (a, b), k in sorted(pair_cls.items()):
        v = pmi(k, cls_count[a], cls_count[b], n)
        if v >= MIN_PMI:
            edges.append({"a": a, "b": b, "pmi": round(v, 3), "rooms": k, "sources": ["co-occurrence in a train room"]})
    for (t, c), k in sorted(room_cls.items()):
        v = pmi(k, type_count[t], cls_count[c], n)
        if v >= MIN_PMI:
            edges.append({"a": t, "b": c, "pmi": round(v, 3), "rooms": k, "sources": ["co-occurrence in a train room"]})
    for f in facts:  # a note confirms a counted edge or adds one
        same = [e for e in edges if e["a"] == f["room"] and e["b"] == f["mpcat40"]]
        if same:
            same[0]["sources"].append(f["source"])
        else:
            edges.append({"a": f["room"], "b": f["mpcat40"], "pmi": None, "rooms": room_cls[(f["room"], f["mpcat40"])],
                          "sources": [f["source"]]})
    graph = {"nodes": nodes, "edges": edges, "min_pmi": MIN_PMI, "train_rooms": n,
             "train_houses": len(ds.houses(["train"]))}

    sentences = []
    for (t, c), k in sorted(room_cat.items()):
        v = pmi(k, type_count[t], cat_count[c], n)
        if v > 0 and k >= MIN_ROOMS:
            sentences.append({"text": f"{article(spoken_name(c))} in {article(t)}", "objects": [c], "room": t,
                              "pmi": round(v, 3), "rooms": k, "sources": ["co-occurrence in a train room"]})
    for (a, b), k in sorted(pair_cat.items()):
        v = pmi(k, cat_count[a], cat_count[b], n)
        if v > 0 and k >= MIN_ROOMS and spoken_name(a) != spoken_name(b):
            sentences.append({"text": f"{article(spoken_name(a))} near {article(spoken_name(b))}", "objects": [a, b],
                              "room": None, "pmi": round(v, 3), "rooms": k, "sources": ["co-occurrence in a train room"]})
    for f in facts:
        text = f"{article(spoken_name(f['category']))} in {article(f['room'])}"
        same = [x for x in sentences if x["text"] == text]
        if same:
            same[0]["sources"].append(f["source"])
        else:
            sentences.append({"text": text, "objects": [f["category"]], "room": f["room"], "pmi": None,
                              "rooms": room_cat[(f["room"], f["category"])], "sources": [f["source"]]})
    return graph, _merged(sentences)


def _merged(sentences: list[dict]) -> list[dict]:
    """One sentence per text: categories with the same spoken name ("sink": the sink and the
    vanity) say the same sentence, kept once with both categories and the stronger counts."""
    out: dict[str, dict] = {}
    for x in sentences:
        first = out.setdefault(x["text"], x)
        if first is not x:
            first["objects"] = sorted(set(first["objects"]) | set(x["objects"]))
            if (x["pmi"] or 0) > (first["pmi"] or 0):
                first["pmi"], first["rooms"] = x["pmi"], x["rooms"]
    return list(out.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", type=Path, required=True, help="an envdream dataset of the default profile")
    ap.add_argument("--regions", type=Path,
                    default=REPO.parent / "shared" / "data" / "knowledge" / "matterport_metadata" / "region_labels.json")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    graph, sentences = build(Dataset(args.dataset), args.regions)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "graph.json").write_text(json.dumps(graph, indent=1) + "\n")
    (args.out / "sentences.json").write_text(json.dumps(sentences, indent=1) + "\n")
    notes = sum(1 for e in graph["edges"] if any(x.startswith("Matterport3D") for x in e["sources"]))
    print(f"{len(graph['nodes'])} nodes, {len(graph['edges'])} edges ({notes} with a region note) over "
          f"{graph['train_rooms']} rooms of {graph['train_houses']} train houses; {len(sentences)} sentences")


if __name__ == "__main__":
    main()
