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

from stages.world.outdoor import OUTDOOR_TYPES

# Room type (stages.world.catalog.ROOM_TYPES) -> the words R2R uses for such a room.
ROOM_SYNONYMS: dict[str, tuple[str, ...]] = {
    "living room": ("living room", "sitting room"),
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
    # Matterport3D's other region types (catalog.ROOM_TYPES); R2R's words for them, or the type's
    # own name where R2R has none ("rec room", "reading room": kept so the type is nameable)
    "library": ("library", "reading room"),
    "lounge": ("lounge", "sitting area", "sitting room"),
    "rec room": ("game room", "recreation room", "rec room", "billiards room"),
    # "toilet" is left to the object: R2R's "toilet" is mostly the fixture
    "half bath": ("bathroom", "half bath", "powder room", "restroom"),
    "utility room": ("utility room", "storage room", "mechanical room"),
    "tv room": ("tv room", "media room", "den"),
    "gym": ("gym", "exercise room", "workout room", "fitness room"),
    "bar": ("bar", "wet bar"),
    "spa": ("spa", "sauna", "massage room"),
    # outdoor places (reached through a door in the outer wall); "outside" is said by the
    # "outside" and "inside" events, not as a room's name
    "porch": ("porch", "front porch", "veranda"),
    "patio": ("patio", "deck", "terrace"),
    "balcony": ("balcony",),
    "garage": ("garage",),
    "yard": ("yard", "backyard", "garden", "lawn"),
}
OUTDOOR: frozenset[str] = OUTDOOR_TYPES
"""Room types that are outside the house: going into one is going outside (the garage, also of
catalog's outdoor places, is entered like a room)."""
ON_PLACES: frozenset[str] = frozenset({"porch", "patio", "balcony"})
"""Outdoor places one is *on*, not in: "stop on the patio", "step out onto the balcony"."""

# Object category (stages.world.catalog.CATEGORIES) -> the words R2R uses for it. Only the
# catalogue's landmarks are named in instructions; the first word is the catalogue's own.
OBJECT_SYNONYMS: dict[str, tuple[str, ...]] = {
    "bed": ("bed",),
    "dresser": ("dresser", "chest of drawers"),
    "wardrobe": ("wardrobe", "armoire", "cabinet"),
    "sofa": ("couch", "sofa"),
    "armchair": ("armchair", "chair", "arm chair"),
    "coffee_table": ("coffee table", "table"),
    "tv": ("television", "tv"),
    "bookshelf": ("bookshelf", "bookcase", "shelves", "book shelf"),
    "floor_lamp": ("floor lamp", "lamp"),
    "plant": ("plant", "potted plant", "houseplant"),
    "dining_table": ("dining table", "table", "dining room table", "dinner table"),
    "counter": ("counter", "kitchen counter", "countertop"),
    "kitchen_island": ("kitchen island", "island"),
    "refrigerator": ("fridge", "refrigerator"),
    "stove": ("stove", "oven"),
    "toilet": ("toilet",),
    "bathtub": ("bathtub", "tub", "bath"),
    "shower": ("shower",),
    "vanity": ("sink", "vanity", "bathroom sink"),
    "mirror": ("mirror",),
    "desk": ("desk",),
    "washer": ("washing machine", "washer"),
    "dryer": ("dryer",),
    "bench": ("bench",),
    "fireplace": ("fireplace",),
    "picture": ("picture", "painting", "artwork", "art"),
    "whiteboard": ("whiteboard",),
    "exercise_bike": ("exercise bike", "bike", "stationary bike"),
    "front_door": ("front door", "main door", "entrance door"),
    "coat_rack": ("coat rack",),
    "rug": ("rug", "carpet"),
    # categories of the larger catalogue and the outdoor places (R2R's words for them); a
    # category missing here is named by its catalogue words (``object_words``)
    "piano": ("piano",),
    "pool_table": ("pool table", "billiards table", "billiard table"),
    "pool": ("pool", "swimming pool"),
    "hot_tub": ("hot tub", "jacuzzi"),
    "grill": ("grill", "barbecue", "bbq"),
    "patio_table": ("patio table", "table"),
    "car": ("car",),
    "tree": ("tree",),
    "bush": ("bush", "shrub"),
    "treadmill": ("treadmill",),
    "massage_table": ("massage table",),
    "wet_bar": ("bar", "bar counter"),
    "chest_of_drawers": ("chest of drawers", "dresser"),
    "chest": ("chest", "trunk"),
    "dishwasher": ("dishwasher",),
    "ceiling_fan": ("ceiling fan", "fan"),
    "painting": ("painting", "picture", "artwork", "art"),
    "poster": ("poster", "picture"),
    "vase": ("vase",),
    "display_case": ("display case", "cabinet"),
    "hutch": ("hutch", "cabinet"),
    "shelving_unit": ("shelving unit", "shelves", "shelf"),
    "drums": ("drum set", "drums"),
    "carpet": ("carpet", "rug"),
    "statue": ("statue", "sculpture"),
    "sculpture": ("sculpture", "statue"),
    "loveseat": ("loveseat", "love seat", "couch", "sofa"),
    "corner_sofa": ("sectional", "couch", "sofa"),
    "sofa_chair": ("armchair", "chair"),
    "recliner": ("recliner", "chair"),
    "rocking_chair": ("rocking chair", "chair"),
    "lounge_chair": ("lounge chair", "chair"),
    "sun_lounger": ("lounge chair", "chaise", "chair"),
    "bar_stool": ("bar stool", "stool"),
    "side_table": ("side table", "end table", "table"),
    "end_table": ("end table", "table"),
    "round_table": ("round table", "table"),
    "reading_table": ("table",),
    "folding_table": ("table",),
    "ping_pong_table": ("ping pong table", "table"),
    "foosball_table": ("foosball table", "table"),
    "fish_tank": ("fish tank", "aquarium"),
    "aquarium": ("aquarium", "fish tank"),
    "arcade_game": ("arcade game", "arcade machine"),
    "theater_seats": ("theater seats", "seats"),
    "grandfather_clock": ("grandfather clock", "clock"),
    "elliptical": ("elliptical", "exercise machine"),
    "weight_machine": ("weight machine", "exercise machine"),
    "planter": ("planter", "plant"),
    "oven": ("oven", "stove"),
    "china_cabinet": ("china cabinet", "cabinet"),
    "storage_cabinet": ("cabinet",),
    "wine_cabinet": ("wine cabinet", "cabinet"),
    "file_cabinet": ("filing cabinet", "cabinet"),
    "sideboard": ("sideboard", "buffet"),
}

# Adjectives R2R puts before an object's name that a procedural house can make true: a colour
# (of the material covering most of the object) or what it is made of (its material slot,
# stages.world.materials.OBJECT_SLOTS). Key -> the words for it; the miner counts how often R2R
# says each, and how often an object's name has one at all.
COLOUR_SYNONYMS: dict[str, tuple[str, ...]] = {
    "white": ("white",), "black": ("black",), "grey": ("grey", "gray"), "brown": ("brown",),
    "beige": ("beige", "tan", "cream"), "red": ("red",), "orange": ("orange",), "yellow": ("yellow",),
    "green": ("green",), "blue": ("blue",), "purple": ("purple",), "pink": ("pink",),
}
MATERIAL_SYNONYMS: dict[str, tuple[str, ...]] = {
    "wood": ("wooden", "wood"), "wood_dark": ("wooden", "wood", "dark wood"), "glass": ("glass",),
    "metal": ("metal",), "countertop": ("marble", "stone"), "ceramic": ("ceramic", "porcelain"),
}
ADJECTIVES: frozenset[str] = frozenset(w for table in (COLOUR_SYNONYMS, MATERIAL_SYNONYMS)
                                       for ws in table.values() for w in ws)
# Several of a kind together ("walk past the armchairs", "stop at the two beds") and a table with
# its chairs ("the table and chairs"). Counted in R2R_train.json over "the X" for 16 furniture
# nouns (chair, couch, sofa, stool, armchair, bed, bench, plant, lamp, table, picture, painting,
# sink, desk, bar stool, cabinet) and their plurals: 715 of 4,642 are plural, 117 of the plural
# ones with "two" or "three"; "table(s) and chairs" is 334 of 2,758 mentions of a table.
GROUP_M = 2.0
"""Metres: landmarks of one category in one room this close to the one named are a group."""
PLURAL_RATE = 0.5
"""How often a group is named in the plural (a choice: how big R2R's groups were is not known)."""
NUMERAL_SHARE = 117 / 715
"""Of the plural names of a group of two or three, the share with its number ("the two beds")."""
TABLE_CHAIRS_RATE = 334 / 2758
"""How often a table with two or more chairs round it is "the table and chairs"."""
NUMERALS = {2: "two", 3: "three"}


IRREGULAR_PLURALS = {"shelf": "shelves", "bookshelf": "bookshelves", "person": "people", "mouse": "mice", "foot": "feet"}


def plural(name: str) -> str:
    """English plural of an object's name: its head noun's (the word before "of", else the last)."""
    words = name.split()
    k = words.index("of") - 1 if "of" in words[1:] else len(words) - 1
    w = words[k]
    if w in IRREGULAR_PLURALS:
        w = IRREGULAR_PLURALS[w]
    elif w.endswith("s") and not w.endswith(("ss", "us")):  # "theater seats": plural already
        pass
    elif w.endswith(("s", "sh", "ch", "x", "z")):
        w += "es"
    elif w.endswith("y") and w[-2:-1] not in "aeiou":
        w = w[:-1] + "ies"
    else:
        w += "s"
    return " ".join(words[:k] + [w] + words[k + 1:])


# Size words R2R puts before a room's name ("the large bedroom", "a small bathroom"), said of a
# room whose floor area is at least ROOM_LARGE_M2 or at most ROOM_SMALL_M2.
SIZE_SYNONYMS: dict[str, tuple[str, ...]] = {"large": ("large", "big"), "small": ("small", "little")}
ROOM_LARGE_M2, ROOM_SMALL_M2 = 25.0, 7.0

# Door kind (stages.world.layout.Door.kind) -> the words for it.
DOOR_SYNONYMS: dict[str, tuple[str, ...]] = {
    "door": ("doorway", "door", "open door"),
    "opening": ("doorway", "archway", "opening"),
    "front": ("front door", "door"),
}



def room_words(room_type: str) -> tuple[str, ...]:
    """The words for a room type: its R2R synonyms, else the type's own name."""
    return ROOM_SYNONYMS.get(room_type, (room_type,))


def object_words(category: str) -> tuple[str, ...]:
    """The words for an object category: its R2R synonyms, else the catalogue's words for it
    (a category added to ``catalog.CATEGORIES`` is nameable before anyone writes its synonyms)."""
    if category in OBJECT_SYNONYMS:
        return OBJECT_SYNONYMS[category]
    from stages.world.catalog import spoken_name

    return (spoken_name(category),)


def object_table() -> dict[str, tuple[str, ...]]:
    """Every landmark category's words: the hand-written synonyms and the catalogue's fallbacks."""
    from stages.world.catalog import LANDMARKS

    return {**OBJECT_SYNONYMS, **{c: object_words(c) for c in sorted(LANDMARKS) if c not in OBJECT_SYNONYMS}}


SIDES = ("left", "right")
STEP_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}
"""Paces for "walk forward {steps} steps": a segment of d metres is about d / STEP_M paces."""
STEP_M = 0.75

# Words that say nothing about a particular house: a phrase made of these and slots is true of
# any path whose slots are filled truthfully. Nouns of things only some paths have (stairs, the
# house seen from outside: said by the templates at the end of this file, where true), vague
# positions that cannot be checked (end, corner, middle), words that need a context the realiser
# does not track ("again", "another", "first") and "stay" ("stay left" keeps to a side, it is
# not a turn) are left out on purpose.
FRAME_WORDS = frozenset("""
walk go turn stop wait head move continue exit leave enter pass take make keep proceed step stand
veer bear follow cross travel get reach face walking going turning passing passed heading moving
continuing entering exiting stopping waiting standing enters exits walks goes turns stops waits
a an the your you yourself it this that there here
to into in on at of through past by towards toward down up across along around out from with
near next front beside inside outside onto until before after once when then just immediately
straight forward forwards ahead slight slightly sharp hard quick immediate way all room
left right few steps is are be see reach reached and so
will you'll you're should can need now directly as keep keeping taking stepping reaching
side little bit more please carefully slowly promptly arrive arriving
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
             ("onto", ("onto", "out onto")),
             ("enter", ("into", "enter", "in to", "entering")),
             ("along", ("down", "along", "through", "across")),
             ("in", ("in", "inside"))),
    "obj": (("pass", ("past", "passing", "passed", "pass", "by", "around", "with")),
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
    "outside": {"room": ("onto",)},  # out of the house onto a porch, patio or balcony
}
STOP_VERBS = frozenset({"stop", "wait", "stand", "stopping", "waiting", "standing", "stops", "waits"})

# ---------------------------------------------------------------- stairs (houses of several levels)
# The mined table (data/language/r2r_phrases.json) has no stairs: the one-level houses had none,
# so the miner leaves "stairs" out of FRAME_WORDS. Houses with levels (stages/world/levels.py)
# get these hand-written clause templates, R2R's common forms of going up and down and of
# stopping or turning at the top or bottom of a flight. Each count is the number of R2R
# training instructions (R2R_train.json, sha256 f640b790..., 14,039 instructions, lowercased)
# that contain the form with {stairs} any of stairs / steps / staircase / stairway / stairwell /
# flight of stairs, e.g. re.search(r"\bgo up the (stairs|steps|...)\b", instruction); "at the
# {end}" forms count "at the top" / "at the bottom" not followed by "of", and a form that ends in
# a verb ("go upstairs", "go outside") counts it where it ends its clause (before punctuation,
# "and", "then" or the end). The counts weigh the draws as the mined ones do
# (phrasebook.FLATTEN, SLOT_WEIGHT); forms seen fewer than 5 times are out.
# Slots: {stairs} (role up, down, top, bottom, on, pass: where the path is on the flight),
# {end} (role after: "top" or "bottom", the end of the flight just climbed or descended),
# {floor} (role to: the level a climb reaches, ``FLOOR_SYNONYMS``) and {dir}; a role with no slot
# in the text is a condition: ("flight", "full") the climb or descent covers the whole flight.
# 41.3% of R2R's training instructions mention stairs, steps, upstairs or downstairs.
STAIRS_SYNONYMS: dict[str, tuple[tuple[str, int], ...]] = {
    # "{up|down|of|on} the X" in R2R_train.json
    "stairs": (("stairs", 3667), ("steps", 418), ("staircase", 196), ("stairwell", 40), ("stairway", 38),
               ("flight of stairs", 21)),
}
FLOOR_SYNONYMS: dict[str, tuple[tuple[str, int], ...]] = {
    # "the X" in R2R_train.json; a climb's floor gets the words of every key true of it
    "next": (("next floor", 15), ("next level", 9)),  # one level up from where the climb began
    "second": (("second floor", 8),),  # the level above the lowest
    "top": (("upper level", 5), ("upper floor", 2), ("top floor", 1)),  # the house's highest level
}
_UP, _DOWN, _FULL = {"stairs": "up"}, {"stairs": "down"}, {"flight": "full"}
STAIRS_PATTERNS: dict[str, tuple[tuple[str, int, dict[str, str]], ...]] = {
    "up": (("go up the {stairs}", 698, _UP), ("walk up the {stairs}", 457, _UP),
           ("head up the {stairs}", 43, _UP), ("climb the {stairs}", 28, _UP), ("ascend the {stairs}", 15, _UP),
           ("climb up the {stairs}", 6, _UP),
           ("go upstairs", 43, _UP), ("walk upstairs", 20, _UP), ("head upstairs", 8, _UP),
           ("walk all the way up the {stairs}", 12, {**_UP, **_FULL}),
           ("go all the way up the {stairs}", 6, {**_UP, **_FULL}),
           ("walk up the {stairs} to the top", 13, {**_UP, **_FULL}),
           ("go up the {stairs} to the top", 8, {**_UP, **_FULL}),
           ("walk up the {stairs} to the {floor}", 5, {**_UP, "floor": "to"})),
    "down": (("go down the {stairs}", 631, _DOWN), ("walk down the {stairs}", 436, _DOWN),
             ("head down the {stairs}", 26, _DOWN), ("descend the {stairs}", 25, _DOWN),
             ("go downstairs", 53, _DOWN), ("walk downstairs", 17, _DOWN), ("head downstairs", 11, _DOWN),
             ("walk all the way down the {stairs}", 22, {**_DOWN, **_FULL}),
             ("go all the way down the {stairs}", 25, {**_DOWN, **_FULL}),
             ("walk down the {stairs} to the bottom", 10, {**_DOWN, **_FULL})),
    "turn": (("at the top of the {stairs} turn {dir}", 21, {"stairs": "top", "dir": "turn"}),
             ("turn {dir} at the top of the {stairs}", 19, {"stairs": "top", "dir": "turn"}),
             ("at the bottom of the {stairs} turn {dir}", 21, {"stairs": "bottom", "dir": "turn"}),
             ("turn {dir} at the bottom of the {stairs}", 21, {"stairs": "bottom", "dir": "turn"}),
             ("at the landing, turn {dir}", 5, {"stairs": "top", "dir": "turn"}),
             ("at the {end} turn {dir}", 58, {"end": "after", "dir": "turn"})),
    "stop_stairs": (("stop at the top of the {stairs}", 167, {"stairs": "top"}),
                    ("wait at the top of the {stairs}", 100, {"stairs": "top"}),
                    ("stand at the top of the {stairs}", 5, {"stairs": "top"}),
                    ("stop at the bottom of the {stairs}", 105, {"stairs": "bottom"}),
                    ("wait at the bottom of the {stairs}", 65, {"stairs": "bottom"}),
                    ("stand at the bottom of the {stairs}", 5, {"stairs": "bottom"}),
                    # the top of a flight is its landing on the upper floor
                    ("stop on the landing", 36, {"stairs": "top"}), ("wait on the landing", 22, {"stairs": "top"}),
                    ("wait at the landing", 12, {"stairs": "top"}), ("stop at the landing", 8, {"stairs": "top"}),
                    ("stop at the {end}", 72, {"end": "after"}), ("wait at the {end}", 41, {"end": "after"}),
                    ("stop on the {stairs}", 16, {"stairs": "on"}), ("wait on the {stairs}", 25, {"stairs": "on"})),
    "stairs_pass": (("walk past the {stairs}", 139, {"stairs": "pass"}), ("pass the {stairs}", 88, {"stairs": "pass"}),
                    ("go past the {stairs}", 40, {"stairs": "pass"})),
}
# A few steps (a raised room, stages/world/house.py RAISED_STEPS): a segment whose floor changes by
# more than FEW_STEPS_M and at most STAIR_CLIMB_M goes up or down them. Slot {few} (role up or down:
# which way), said with FEW_SYNONYMS. Counted in R2R_train.json as the stairs forms are, {few} any
# of steps / two steps / small steps / few steps / step; forms seen fewer than 5 times are out, as
# is "the step" (a raised room is two steps up).
FEW_STEPS_M = 0.25
"""Metres: a smaller change of floor is no step (the twins' ``STEPS_MIN_RISE``: camera heights vary)."""
FEW_SYNONYMS: dict[str, tuple[tuple[str, int], ...]] = {
    # "up the X" or "down the X" in R2R_train.json
    "steps": (("steps", 331), ("two steps", 25), ("small steps", 6)),
}
FEW_PATTERNS: dict[str, tuple[tuple[str, int, dict[str, str]], ...]] = {
    "up": (("go up the {few}", 115, {"few": "up"}), ("walk up the {few}", 76, {"few": "up"}),
           ("go up two steps", 11, {"few": "up"}), ("go up a few steps", 6, {"few": "up"})),
    "down": (("go down the {few}", 61, {"few": "down"}), ("walk down the {few}", 58, {"few": "down"}),
             ("head down the {few}", 5, {"few": "down"}), ("go down two steps", 12, {"few": "down"}),
             ("step down", 10, {"few": "down"})),
}

STAIRS_ROOM = "stairs"
"""The room type of a stair hall: never named as a room ("enter the stairs"); its flight is said
with the patterns above instead."""
STAIR_CLIMB_M = 0.5
"""A segment whose floor changes by more than this (metres) goes up or down stairs."""

# ---------------------------------------------------------------- outside (porch, patio, balcony, yard)
# Going out of the house into an ``OUTDOOR`` place is an "outside" event, coming back in an
# "inside" one; a goal outdoors may be "on the patio" or "outside". Hand-written like the stairs
# templates, with their counts in R2R_train.json counted the same way ({room} any of the
# ``ON_PLACES`` words: porch, front porch, veranda, patio, deck, terrace, balcony). Slots and
# conditions: ("out", "to") the path goes out to an outdoor place (the forms that name the place
# it steps onto, "walk out onto the {room}", are mined: ``ROLE_CUES``' "onto"), ("in", "from") it comes in from outdoors, ("room", "on")
# the on-place it is on, ("out", "at") its goal is outdoors.
OUTDOOR_PATTERNS: dict[str, tuple[tuple[str, int, dict[str, str]], ...]] = {
    "outside": (("go outside", 59, {"out": "to"}), ("walk outside", 45, {"out": "to"}),
                ("step outside", 12, {"out": "to"}), ("head outside", 8, {"out": "to"}),
),
    "inside": (("enter the house", 135, {"in": "from"}), ("go inside", 77, {"in": "from"}),
               ("walk into the house", 43, {"in": "from"}), ("go into the house", 28, {"in": "from"}),
               ("walk inside", 27, {"in": "from"}), ("go indoors", 26, {"in": "from"}),
               ("go inside the house", 15, {"in": "from"}), ("head inside", 9, {"in": "from"})),
    "straight": (("walk across the {room}", 16, {"room": "on"}),),
    "stop": (("stop on the {room}", 19, {"room": "on"}), ("wait on the {room}", 18, {"room": "on"}),
             ("wait outside", 10, {"out": "at"})),
}

# ---------------------------------------------------------------- the end of a hallway
# ("room", "end"): a hallway the path walks lengthwise to its far end (instructions.HALL_END_M).
# Hand-written like the templates above, counted with {room} any of hallway / hall / corridor.
HALLWAY_PATTERNS: dict[str, tuple[tuple[str, int, dict[str, str]], ...]] = {
    "along": (("walk to the end of the {room}", 57, {"room": "end"}), ("go to the end of the {room}", 17, {"room": "end"}),
              ("walk all the way down the {room}", 15, {"room": "end"}),
              ("go all the way down the {room}", 11, {"room": "end"})),
    "turn": (("turn {dir} at the end of the {room}", 19, {"dir": "turn", "room": "end"}),
             ("at the end of the {room} turn {dir}", 11, {"dir": "turn", "room": "end"}),
             ("at the end of the {room}, turn {dir}", 6, {"dir": "turn", "room": "end"})),
    "stop": (("stop at the end of the {room}", 17, {"room": "end"}), ("wait at the end of the {room}", 8, {"room": "end"})),
}

# ---------------------------------------------------------------- "until you get to the kitchen"
# A straight stretch or a walk along a hallway that ends where the next event reaches a doorway
# or enters a room, or that walks towards a landmark, may be said as one clause: "walk down the
# hallway until you get to the kitchen". The second half, after "until", is drawn from these (kind
# "until"), counted in R2R_train.json as the forms "until|till you <form> the|a|an [one colour,
# material or size word] X", X the lexicon's words for a room, an object or a doorway; "until you
# see the X" (19) is left out, since seeing a thing is not reaching it. 999 of R2R's 14,039
# training instructions (7.1%) say "until" or "till"; UNTIL_RATE, the chance that a stretch which
# can be said this way is, brings the seed pool of the default houses to that share (the "until"
# row of scripts/world_probe.py and of QA's realism section).
UNTIL_PATTERNS: dict[str, tuple[tuple[str, int, dict[str, str]], ...]] = {
    "until": (("you get to the {room}", 46, {"room": "enter"}), ("you reach the {room}", 33, {"room": "enter"}),
              ("you enter the {room}", 19, {"room": "enter"}),
              ("you get to the {obj}", 52, {"obj": "approach"}), ("you reach the {obj}", 31, {"obj": "approach"}),
              ("you reach the {door}", 33, {"door": "at"}), ("you get to the {door}", 25, {"door": "at"})),
}
UNTIL_RATE = 0.65
UNTIL_FIRST = re.compile(r"\b(into|enter|end of|all the way)\b|(?<!\{)\broom\b(?!\})")
"""A first half that already says where the stretch ends ("walk into the room") takes no "until"."""

# ---------------------------------------------------------------- "the second door on the left"
# A turn into a doorway after the walk before it passed others on the same side: {nth} (role door:
# the doorway's ordinal among the room's doorways on that side ahead of where the walk began,
# instructions._nth_door), {dir} (role side: that side), {door} (role through). Counted in
# R2R_train.json as "<form> the first|second|third|fourth|last|next X on|to the|your left|right",
# X door / doorway / open door / archway / opening: 356 instructions (2.5%); first 224, second 76,
# last 40, next 15, third 8. Forms seen fewer than 5 times are out. ORDINAL_RATE, the chance that
# a turn which can be said this way is, brings the seed pool of the default houses to R2R's share.
ORDINALS = ("first", "second", "third")
_NTH = {"nth": "door", "dir": "side", "door": "through"}
ORDINAL_PATTERNS: dict[str, tuple[tuple[str, int, dict[str, str]], ...]] = {
    "turn": (("enter the {nth} {door} on the {dir}", 42, _NTH), ("enter the {nth} {door} on your {dir}", 11, _NTH),
             ("enter the {nth} {door} to the {dir}", 6, _NTH),
             ("turn into the {nth} {door} on the {dir}", 21, _NTH), ("turn into the {nth} {door} on your {dir}", 6, _NTH),
             ("go through the {nth} {door} on the {dir}", 17, _NTH), ("go into the {nth} {door} on the {dir}", 15, _NTH),
             ("walk through the {nth} {door} on the {dir}", 13, _NTH),
             ("walk through the {nth} {door} on your {dir}", 7, _NTH),
             ("take the {nth} {door} on the {dir}", 11, _NTH), ("take the {nth} {door} on your {dir}", 5, _NTH),
             ("walk into the {nth} {door} on the {dir}", 10, _NTH)),
}
ORDINAL_RATE = 0.2

