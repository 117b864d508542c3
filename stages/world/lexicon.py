"""The words of instructions, by what they refer to: one table for the miner and the realiser.

``scripts/derive_r2r_language.py`` reads Room-to-Room's training instructions through this
table: every phrase that names something a procedural house has (a room, an object, a door, a
side) becomes a slot, every other word must be one of ``FRAME_WORDS`` (motion verbs,
prepositions, determiners: words that are true of any path), and each slot gets the role its
preposition gives it ("past the {obj}" passes an object, "into the {room}" enters a room). The
seed-instruction realiser (``stages/world/instructions.py``) fills the same slots from a path's
ground truth with the synonyms below, drawn by their R2R frequencies.
"""
from __future__ import annotations

import re

# Room type (stages.world.catalog.ROOM_TYPES) -> the words R2R uses for such a room.
ROOM_SYNONYMS: dict[str, tuple[str, ...]] = {
    "living room": ("living room", "lounge", "sitting room"),
    "kitchen": ("kitchen",),
    "dining room": ("dining room", "dining area"),
    "bedroom": ("bedroom", "bed room"),
    "bathroom": ("bathroom", "restroom", "washroom"),
    "hallway": ("hallway", "hall", "corridor"),
    "office": ("office", "study"),
    "laundry room": ("laundry room", "laundry"),
    "entryway": ("entryway", "foyer", "entrance hall"),
    "closet": ("closet",),
    "family room": ("family room", "tv room", "den"),
}

# Object category (stages.world.catalog.CATEGORIES) -> the words R2R uses for it. Only the
# catalogue's landmarks are named in instructions; the first word is the catalogue's own.
OBJECT_SYNONYMS: dict[str, tuple[str, ...]] = {
    "bed": ("bed",),
    "dresser": ("dresser", "chest of drawers"),
    "wardrobe": ("wardrobe", "armoire"),
    "sofa": ("couch", "sofa"),
    "armchair": ("armchair", "chair"),
    "coffee_table": ("coffee table", "table"),
    "tv": ("television", "tv"),
    "bookshelf": ("bookshelf", "bookcase", "shelves"),
    "floor_lamp": ("floor lamp", "lamp"),
    "plant": ("plant", "potted plant"),
    "dining_table": ("dining table", "table"),
    "counter": ("counter", "kitchen counter"),
    "kitchen_island": ("kitchen island", "island"),
    "refrigerator": ("fridge", "refrigerator"),
    "stove": ("stove", "oven"),
    "toilet": ("toilet",),
    "bathtub": ("bathtub", "tub"),
    "shower": ("shower",),
    "vanity": ("sink", "vanity"),
    "mirror": ("mirror",),
    "desk": ("desk",),
    "washer": ("washing machine", "washer"),
    "dryer": ("dryer",),
    "bench": ("bench",),
    "fireplace": ("fireplace",),
    "picture": ("picture", "painting"),
    "whiteboard": ("whiteboard",),
    "exercise_bike": ("exercise bike", "bike"),
    "front_door": ("front door",),
    "coat_rack": ("coat rack",),
    "rug": ("rug", "carpet"),
}

# Adjectives R2R puts before an object's name that a procedural house can make true: a colour
# (of the material covering most of the object) or what it is made of (its material slot,
# stages.world.materials.OBJECT_SLOTS). Key -> the words for it; the miner counts how often R2R
# says each, and how often an object's name has one at all.
COLOUR_SYNONYMS: dict[str, tuple[str, ...]] = {
    "white": ("white",), "black": ("black",), "grey": ("grey", "gray"), "brown": ("brown",),
    "beige": ("beige",), "red": ("red",), "orange": ("orange",), "yellow": ("yellow",),
    "green": ("green",), "blue": ("blue",), "purple": ("purple",), "pink": ("pink",),
}
MATERIAL_SYNONYMS: dict[str, tuple[str, ...]] = {
    "wood": ("wooden", "wood"), "wood_dark": ("wooden", "wood"), "glass": ("glass",),
    "metal": ("metal",), "countertop": ("marble", "stone"),
}
ADJECTIVES: frozenset[str] = frozenset(w for table in (COLOUR_SYNONYMS, MATERIAL_SYNONYMS)
                                       for ws in table.values() for w in ws)

# Door kind (stages.world.layout.Door.kind) -> the words for it.
DOOR_SYNONYMS: dict[str, tuple[str, ...]] = {
    "door": ("doorway", "door", "open door"),
    "opening": ("doorway", "archway", "opening"),
    "front": ("front door", "door"),
}

SIDES = ("left", "right")
STEP_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}
"""Paces for "walk forward {steps} steps": a segment of d metres is about d / STEP_M paces."""
STEP_M = 0.75

# Words that say nothing about a particular house: a phrase made of these and slots is true of
# any path whose slots are filled truthfully. Nouns of things the houses lack (stairs, pool),
# vague positions that cannot be checked (end, corner, middle) and words that need a context
# the realiser does not track ("again") are left out on purpose.
FRAME_WORDS = frozenset("""
walk go turn stop wait head move continue exit leave enter pass take make keep proceed step stand
veer bear follow cross travel get reach face walking going turning passing passed heading moving
continuing entering exiting stopping waiting standing enters exits walks goes turns stops waits
a an the your you yourself it this that there here
to into in on at of through past by towards toward down up across along around out from with
near next front beside inside outside onto until before after once when then just immediately
straight forward forwards ahead slight slightly sharp hard quick immediate way all room
left right few steps is are be see reach reached and so
""".split())

PUNCTUATION = frozenset(".,;:!?")


def phrase_pattern(phrases: dict[str, tuple[str, ...]]) -> re.Pattern:
    """A regex matching any of the phrases (longest first, whole words, optional plural s)."""
    words = sorted({w for ws in phrases.values() for w in ws}, key=lambda w: (-len(w), w))
    return re.compile(r"\b(" + "|".join(re.escape(w) for w in words) + r")s?\b")


ROOM_RE = phrase_pattern(ROOM_SYNONYMS)
OBJECT_RE = phrase_pattern(OBJECT_SYNONYMS)
DOOR_RE = phrase_pattern(DOOR_SYNONYMS)

# Slot roles: what the words just before a slot say the path does with what it names. The
# cue is the longest match among the (up to three) words before the slot, determiners skipped.
ROLE_CUES: dict[str, tuple[tuple[str, tuple[str, ...]], ...]] = {
    "room": (("exit", ("exit", "leave", "out of", "exiting", "leaving", "from")),
             ("enter", ("into", "enter", "in to", "entering", "onto")),
             ("along", ("down", "along", "through", "across")),
             ("in", ("in", "inside"))),
    "obj": (("pass", ("past", "passing", "passed", "pass", "by", "around")),
            ("approach", ("towards", "toward", "to", "reach", "reached", "up to")),
            ("at", ("at", "next to", "in front of", "beside", "near"))),
    "door": (("through", ("through", "out", "into", "pass", "exit", "enter", "out of")),
             ("at", ("at", "in", "near", "to", "of", "in front of", "next to", "reach"))),
}
DETERMINERS = frozenset({"the", "a", "an", "your"})
TURN_VERBS = frozenset({"turn", "turning", "make", "take", "veer", "bear", "go", "head", "walk", "slight", "slightly"})


def slot_role(kind: str, before: list[str]) -> str | None:
    """The role of a slot of ``kind`` given the clause's words before it, or None (no cue).

    A side names where something is ("on your {dir}", "to the {dir}" after an object); any
    other direction is a turn ("turn {dir}", "make a {dir}", "go {dir}").
    """
    words = [w for w in before if w not in DETERMINERS]
    if kind == "dir":
        if words and words[-1] in ("on", "to") and not any(w in TURN_VERBS for w in words[:-1][-2:]):
            return "side"
        return "turn"
    for n in (3, 2, 1):
        if len(words) < n:
            continue
        tail = " ".join(words[-n:])
        for role, cues in ROLE_CUES[kind]:
            if tail in cues:
                return role
    return None


# What each kind of event can say, as slot -> roles. The realiser offers a subset of these from
# a path's ground truth; the miner keeps only patterns whose slots one of them can fill.
EVENT_ROLES: dict[str, dict[str, tuple[str, ...]]] = {
    "turn": {"dir": ("turn",), "obj": ("at",), "room": ("in", "enter"), "door": ("through",)},
    "around": {"room": ("in",)},
    "straight": {"room": ("in", "along"), "obj": ("approach",), "steps": ("count",)},
    "pass": {"obj": ("pass",), "dir": ("side",), "room": ("in",)},
    "door": {"door": ("through",), "room": ("enter", "exit")},
    "exit": {"room": ("exit",), "door": ("through",)},
    "enter": {"room": ("enter",), "door": ("through",)},
    "along": {"room": ("along",)},
    "approach": {"obj": ("approach",), "room": ("in",)},
    "stop": {"obj": ("at", "approach"), "room": ("in", "enter"), "door": ("at",), "dir": ("side",)},
}
STOP_VERBS = frozenset({"stop", "wait", "stand", "stopping", "waiting", "standing", "stops", "waits"})

# ---------------------------------------------------------------- stairs (houses of several levels)
# The mined table (data/language/r2r_phrases.json) has no stairs: the one-level houses had none,
# so the miner leaves "stairs" out of FRAME_WORDS. Houses with levels (stages/world/levels.py)
# get these hand-written clause templates, R2R's common forms of going up and down and of
# stopping or turning at the top or bottom of a flight. Each count is the number of R2R
# training instructions (R2R_train.json, sha256 f640b790..., 14,039 instructions, lowercased)
# that contain the form with {stairs} any of stairs / steps / staircase / stairway, e.g.
# re.search(r"\bgo up the (stairs|steps|staircase|stairway)\b", instruction); "at the {end}"
# forms count "at the top" / "at the bottom" not followed by "of". The counts weigh the draws
# as the mined ones do (phrasebook.FLATTEN, SLOT_WEIGHT); forms seen fewer than 5 times are out.
# Slots: {stairs} (role up, down, top, bottom, on, pass: where the path is on the flight),
# {end} (role after: "top" or "bottom", the end of the flight just climbed or descended) and
# {dir}. 41.3% of R2R's training instructions mention stairs, steps, upstairs or downstairs.
STAIRS_SYNONYMS: dict[str, tuple[tuple[str, int], ...]] = {
    # "{up|down|of|on} the X" in R2R_train.json
    "stairs": (("stairs", 3667), ("steps", 418), ("staircase", 196), ("stairway", 38)),
}
STAIRS_PATTERNS: dict[str, tuple[tuple[str, int, dict[str, str]], ...]] = {
    "up": (("go up the {stairs}", 698, {"stairs": "up"}), ("walk up the {stairs}", 457, {"stairs": "up"}),
           ("head up the {stairs}", 43, {"stairs": "up"}), ("climb the {stairs}", 28, {"stairs": "up"}),
           ("go upstairs", 43, {"stairs": "up"}), ("walk upstairs", 20, {"stairs": "up"}),
           ("head upstairs", 8, {"stairs": "up"})),
    "down": (("go down the {stairs}", 631, {"stairs": "down"}), ("walk down the {stairs}", 436, {"stairs": "down"}),
             ("head down the {stairs}", 26, {"stairs": "down"}), ("descend the {stairs}", 25, {"stairs": "down"}),
             ("go downstairs", 53, {"stairs": "down"}), ("walk downstairs", 17, {"stairs": "down"}),
             ("head downstairs", 11, {"stairs": "down"})),
    "turn": (("at the top of the {stairs} turn {dir}", 21, {"stairs": "top", "dir": "turn"}),
             ("turn {dir} at the top of the {stairs}", 19, {"stairs": "top", "dir": "turn"}),
             ("at the bottom of the {stairs} turn {dir}", 21, {"stairs": "bottom", "dir": "turn"}),
             ("turn {dir} at the bottom of the {stairs}", 21, {"stairs": "bottom", "dir": "turn"}),
             ("at the {end} turn {dir}", 58, {"end": "after", "dir": "turn"})),
    "stop_stairs": (("stop at the top of the {stairs}", 167, {"stairs": "top"}),
                    ("wait at the top of the {stairs}", 100, {"stairs": "top"}),
                    ("stand at the top of the {stairs}", 5, {"stairs": "top"}),
                    ("stop at the bottom of the {stairs}", 105, {"stairs": "bottom"}),
                    ("wait at the bottom of the {stairs}", 65, {"stairs": "bottom"}),
                    ("stand at the bottom of the {stairs}", 5, {"stairs": "bottom"}),
                    ("stop at the {end}", 72, {"end": "after"}), ("wait at the {end}", 41, {"end": "after"}),
                    ("stop on the {stairs}", 16, {"stairs": "on"}), ("wait on the {stairs}", 25, {"stairs": "on"})),
    "stairs_pass": (("walk past the {stairs}", 139, {"stairs": "pass"}), ("go past the {stairs}", 40, {"stairs": "pass"})),
}
STAIRS_ROOM = "stairs"
"""The room type of a stair hall: never named as a room ("enter the stairs"); its flight is said
with the patterns above instead."""
STAIR_CLIMB_M = 0.5
"""A segment whose floor changes by more than this (metres) goes up or down stairs."""
