"""The mined phrase table (``data/language/r2r_phrases.json``) as draws: patterns, words, joins.

Patterns are drawn with weight ``count ** FLATTEN`` (R2R's frequencies, flattened so that the
long tail of phrasings is heard too) times ``SLOT_WEIGHT`` per slot the pattern fills (a clause
that names the room or the object tells the follower more than "walk forward"). Synonyms and
connectives are drawn by their R2R counts.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from stages.world import lexicon as lx

PHRASES = Path(__file__).resolve().parents[2] / "data" / "language" / "r2r_phrases.json"
FLATTEN = 0.5
SLOT_WEIGHT = 3.0
_SLOT = re.compile(r"\{(\w+)\}")


@dataclass
class Pattern:
    text: str
    weight: float
    needs: frozenset[tuple[str, str]]
    """The (slot, role) pairs the pattern fills: all must be in an event's fillers."""


class Phrasebook:
    def __init__(self, table: dict):
        self.patterns: dict[str, list[Pattern]] = {
            kind: [Pattern(p["text"], p["count"] ** FLATTEN * SLOT_WEIGHT ** len(p["roles"]),
                           frozenset(p["roles"].items())) for p in entries]
            for kind, entries in table["patterns"].items()}
        self.synonyms = {kind: {key: ([w for w, _ in ws], np.array([c for _, c in ws], dtype=np.float64))
                                for key, ws in table["synonyms"][kind].items()} for kind in ("room", "obj", "door")}
        # stairs, a few steps, outdoors, the end of a hallway, "until", ordinal doorways:
        # hand-written templates with R2R counts (lexicon.STAIRS_PATTERNS, FEW_PATTERNS,
        # OUTDOOR_PATTERNS, HALLWAY_PATTERNS, UNTIL_PATTERNS, ORDINAL_PATTERNS), appended after the
        # mined ones, for what the miner cannot make true. Only the slots said in the text weigh:
        # a condition ("go outside" needs the path to go out) names nothing.
        for table_ in (lx.STAIRS_PATTERNS, lx.FEW_PATTERNS, lx.OUTDOOR_PATTERNS, lx.HALLWAY_PATTERNS,
                       lx.UNTIL_PATTERNS, lx.ORDINAL_PATTERNS):
            for kind, entries in table_.items():
                self.patterns.setdefault(kind, []).extend(
                    Pattern(text, count ** FLATTEN * SLOT_WEIGHT ** len(_SLOT.findall(text)), frozenset(roles.items()))
                    for text, count, roles in entries)
        for slot, table_ in (("stairs", lx.STAIRS_SYNONYMS), ("few", lx.FEW_SYNONYMS)):
            self.synonyms[slot] = {key: ([w for w, _ in ws], np.array([c for _, c in ws], dtype=np.float64))
                                   for key, ws in table_.items()}
        self.joins = ([j for j, _ in table["joins"]], np.array([c for _, c in table["joins"]], dtype=np.float64))
        adj = table.get("adjectives", {})
        self.adjective_rate = float(adj.get("rate", 0.0))
        self.adjectives = {key: ([w for w, _ in ws], np.array([c for _, c in ws], dtype=np.float64))
                           for kind in ("colour", "material") for key, ws in adj.get(kind, {}).items()}
        sizes = table.get("room_sizes", {})
        self.size_rate = float(sizes.get("rate", 0.0))
        self.sizes = {key: ([w for w, _ in ws], np.array([c for _, c in ws], dtype=np.float64))
                      for key, ws in sizes.get("size", {}).items()}

    @staticmethod
    def _draw(rng: np.random.Generator, items: list, weights: np.ndarray):
        return items[int(rng.choice(len(items), p=weights / weights.sum()))]

    def word(self, rng: np.random.Generator, slot: str, value) -> str:
        """How to say a slot's value: a synonym drawn by its R2R count (sides, paces as they are).

        An object (``instructions.Thing``) gets one of its true adjectives as often as R2R gives
        an object's name one, the adjective drawn by R2R's counts of the words for it; a room
        (``instructions.Place``) its size word likewise.
        """
        if slot == "obj" and hasattr(value, "category"):
            name = self.word(rng, slot, value.category)
            if value.chairs and name.endswith("table") and rng.random() < lx.TABLE_CHAIRS_RATE:
                name += " and chairs"  # "the table and chairs"
            elif value.count > 1 and rng.random() < lx.PLURAL_RATE:  # "the armchairs", "the two beds"
                name = lx.plural(name)
                if value.count in lx.NUMERALS and rng.random() < lx.NUMERAL_SHARE:
                    return f"{lx.NUMERALS[value.count]} {name}"  # the number alone: "the two white beds" is rare
            said = [k for k in value.adjectives if k in self.adjectives]
            if not said or rng.random() >= self.adjective_rate:
                return name
            options = [(w, c) for k in said for w, c in zip(*self.adjectives[k])]
            counts = np.array([c for _, c in options], dtype=np.float64)
            return f"{self._draw(rng, [w for w, _ in options], counts)} {name}"
        if slot == "room" and getattr(value, "size", None) in self.sizes:  # "the large bedroom"
            name = self.word(rng, slot, str(value))
            if rng.random() >= self.size_rate:
                return name
            return f"{self._draw(rng, *self.sizes[value.size])} {name}"
        if slot == "floor":  # the keys of lexicon.FLOOR_SYNONYMS true of the floor reached
            options = [wc for key in value for wc in lx.FLOOR_SYNONYMS[key]]
            return self._draw(rng, [w for w, _ in options], np.array([c for _, c in options], dtype=np.float64))
        if slot in self.synonyms and value in self.synonyms[slot]:
            words, counts = self.synonyms[slot][value]
            return self._draw(rng, words, counts)
        # a room type or category the shipped table predates: the lexicon's words, drawn evenly
        fallback = {"room": lx.room_words, "obj": lx.object_words}.get(slot)
        if fallback is not None:
            words = fallback(value)
            return words[int(rng.integers(len(words)))]
        return str(value)

    def say(self, rng: np.random.Generator, kind: str, fill: dict[tuple[str, str], object], where=None):
        """(clause, the (slot, role) pairs it used) for an event, or None when no pattern fits
        (among the patterns ``where`` keeps, when given)."""
        have = set(fill)
        options = [p for p in self.patterns.get(kind, ()) if p.needs <= have and (where is None or where(p))]
        if not options:
            return None
        pat = self._draw(rng, options, np.array([p.weight for p in options]))
        role = dict(pat.needs)
        text = _SLOT.sub(lambda m: self.word(rng, m.group(1), fill[(m.group(1), role[m.group(1)])]), pat.text)
        return _articles(text), pat.needs

    def join(self, rng: np.random.Generator, clauses: list[str]) -> str:
        """Clauses joined by R2R connectives (", " " and " ". " ", then " ...), as sentences."""
        if not clauses:
            return ""
        words, counts = self.joins
        out = [clauses[0]]
        for c in clauses[1:]:
            out += self._draw(rng, words, counts).split() + [c]
        text, sentence_start = "", True
        for piece in out:
            if piece in lx.PUNCTUATION:
                text += piece
                sentence_start = sentence_start or piece == "."
                continue
            text += (" " if text else "") + (piece[0].upper() + piece[1:] if sentence_start else piece)
            sentence_start = False
        return text + "."


def _articles(text: str) -> str:
    return re.sub(r"\ba (?=[aeiou])", "an ", text)


@lru_cache(maxsize=1)
def default() -> Phrasebook:
    """The shipped phrase table (a file of the repository: the default run needs no R2R)."""
    return Phrasebook(json.loads(PHRASES.read_text()))
