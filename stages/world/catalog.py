"""The vocabulary of procedural houses: mpcat40 classes, room types and object categories.

The mpcat40 table is the Matterport3D 40-class set (index, name, display colour) copied here so
that the default run needs no external data.
"""
from __future__ import annotations

MPCAT40: tuple[tuple[str, str], ...] = (
    ("void", "#ffffff"), ("wall", "#aec7e8"), ("floor", "#708090"), ("chair", "#98df8a"),
    ("door", "#c5b0d5"), ("table", "#ff7f0e"), ("picture", "#d62728"), ("cabinet", "#1f77b4"),
    ("cushion", "#bcbd22"), ("window", "#ff9896"), ("sofa", "#2ca02c"), ("bed", "#e377c2"),
    ("curtain", "#de9ed6"), ("chest_of_drawers", "#9467bd"), ("plant", "#8ca252"),
    ("sink", "#843c39"), ("stairs", "#9edae5"), ("ceiling", "#9c9ede"), ("toilet", "#e7969c"),
    ("stool", "#637939"), ("towel", "#8c564b"), ("mirror", "#dbdb8d"), ("tv_monitor", "#d6616b"),
    ("shower", "#cedb9c"), ("column", "#e7ba52"), ("bathtub", "#393b79"), ("counter", "#a55194"),
    ("fireplace", "#ad494a"), ("lighting", "#b5cf6b"), ("beam", "#5254a3"), ("railing", "#bd9e39"),
    ("shelving", "#c49c94"), ("blinds", "#f7b6d2"), ("gym_equipment", "#6b6ecf"),
    ("seating", "#ffbb78"), ("board_panel", "#c7c7c7"), ("furniture", "#8c6d31"),
    ("appliances", "#e7cb94"), ("clothes", "#ce6dbd"), ("objects", "#17becf"), ("misc", "#7f7f7f"),
    ("unlabeled", "#000000"),
)
MPCAT40_INDEX: dict[str, int] = {name: i for i, (name, _) in enumerate(MPCAT40)}

ROOM_TYPES: tuple[str, ...] = (
    "living room", "kitchen", "dining room", "bedroom", "bathroom", "hallway", "office",
    "laundry room", "entryway", "closet", "family room",
    # stair halls of houses of several levels (stages/world/levels.py)
    "stairs",
    # more of Matterport3D's region types (knowledge/matterport_metadata/region_labels.json):
    # indoor rooms (furnish.RULES) ...
    "library", "lounge", "rec room", "toilet", "utility room", "tv room", "gym", "bar", "spa",
    # ... and outdoor or semi-outdoor places (stages/world/outdoor.py)
    "porch", "patio", "balcony", "garage", "yard",
)
"""Appended only, so the index of a type (KIM-Net's entity embedding) stays what it was."""

# Fine object category -> (mpcat40 class, the words an instruction uses for it).
CATEGORIES: dict[str, tuple[str, str]] = {
    "bed": ("bed", "bed"),
    "nightstand": ("chest_of_drawers", "nightstand"),
    "dresser": ("chest_of_drawers", "dresser"),
    "wardrobe": ("cabinet", "wardrobe"),
    "sofa": ("sofa", "couch"),
    "armchair": ("chair", "armchair"),
    "coffee_table": ("table", "coffee table"),
    "tv": ("tv_monitor", "television"),
    "tv_stand": ("cabinet", "tv stand"),
    "bookshelf": ("shelving", "bookshelf"),
    "floor_lamp": ("lighting", "floor lamp"),
    "table_lamp": ("lighting", "lamp"),
    "ceiling_light": ("lighting", "ceiling light"),
    "plant": ("plant", "plant"),
    "dining_table": ("table", "dining table"),
    "dining_chair": ("chair", "chair"),
    "counter": ("counter", "counter"),
    "kitchen_island": ("counter", "kitchen island"),
    "upper_cabinet": ("cabinet", "cabinets"),
    "refrigerator": ("appliances", "fridge"),
    "stove": ("appliances", "stove"),
    "sink": ("sink", "sink"),
    "stool": ("stool", "stool"),
    "toilet": ("toilet", "toilet"),
    "bathtub": ("bathtub", "bathtub"),
    "shower": ("shower", "shower"),
    "vanity": ("sink", "sink"),
    "mirror": ("mirror", "mirror"),
    "towel": ("towel", "towel"),
    "desk": ("table", "desk"),
    "office_chair": ("chair", "office chair"),
    "monitor": ("tv_monitor", "computer"),
    "washer": ("appliances", "washing machine"),
    "dryer": ("appliances", "dryer"),
    "laundry_basket": ("objects", "laundry basket"),
    "wall_shelf": ("shelving", "shelves"),
    "bench": ("seating", "bench"),
    "coat_rack": ("furniture", "coat rack"),
    "rug": ("floor", "rug"),
    "picture": ("picture", "picture"),
    "window": ("window", "window"),
    "curtain": ("curtain", "curtains"),
    "door": ("door", "doorway"),
    "front_door": ("door", "front door"),
    "fireplace": ("fireplace", "fireplace"),
    "cushion": ("cushion", "pillow"),
    "box": ("objects", "boxes"),
    "clothes": ("clothes", "clothes"),
    "whiteboard": ("board_panel", "whiteboard"),
    "exercise_bike": ("gym_equipment", "exercise bike"),
}

# Categories an instruction may name as a landmark: large, distinctive, seen from afar.
LANDMARKS: frozenset[str] = frozenset({
    "bed", "dresser", "wardrobe", "sofa", "armchair", "coffee_table", "tv", "bookshelf",
    "floor_lamp", "plant", "dining_table", "counter", "kitchen_island", "refrigerator", "stove",
    "toilet", "bathtub", "shower", "vanity", "mirror", "desk", "washer", "dryer", "bench",
    "fireplace", "picture", "whiteboard", "exercise_bike", "front_door", "coat_rack", "rug",
})


def mpcat40_index(category: str) -> int:
    return MPCAT40_INDEX[CATEGORIES[category][0]]


def spoken_name(category: str) -> str:
    """The words for a category: the catalogue's, or a Matterport3D raw label as it is written."""
    entry = CATEGORIES.get(category)
    return entry[1] if entry is not None else category.replace("_", " ")
