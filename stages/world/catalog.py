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
    "library", "lounge", "rec room", "half bath", "utility room", "tv room", "gym", "bar", "spa",
    # ... and outdoor or semi-outdoor places (stages/world/outdoor.py)
    "porch", "patio", "balcony", "garage", "yard",
)
"""Appended only, so the index of a type (KIM-Net's entity embedding) stays what it was. Matterport's
"toilet" region is the "half bath" here: "toilet" is an mpcat40 class, and one name for a room and
an object would join them into one node of the seed agents' knowledge graph."""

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

# More fine categories, each a raw object name of Matterport3D (category_mapping.tsv of
# niessner/Matterport's metadata, the column raw_category; the class is the mpcat40 that file
# gives the name): category -> (raw name, mpcat40 class, the words an instruction uses).
# scripts/build_object_catalog.py checks them against the TSV and writes their counts to
# data/knowledge/object_catalog.json. Appended to CATEGORIES after the first 50, whose order
# (viewstats' and KIM-Net's category index) stays as it was.
MATTERPORT_CATEGORIES: dict[str, tuple[str, str, str]] = {
    # seating and tables
    "side_table": ("side table", "table", "side table"),
    "end_table": ("end table", "table", "end table"),
    "round_table": ("round table", "table", "round table"),
    "reading_table": ("reading table", "table", "reading table"),
    "folding_table": ("folding table", "table", "folding table"),
    "ottoman": ("ottoman", "stool", "ottoman"),
    "footstool": ("footstool", "stool", "footstool"),
    "step_stool": ("step stool", "stool", "step stool"),
    "pouffe": ("pouffe", "seating", "pouf"),
    "recliner": ("recliner", "chair", "recliner"),
    "rocking_chair": ("rocking chair", "chair", "rocking chair"),
    "lounge_chair": ("lounge chair", "chair", "lounge chair"),
    "sofa_chair": ("sofa chair", "chair", "sofa chair"),
    "desk_chair": ("desk chair", "chair", "desk chair"),
    "high_chair": ("highchair", "chair", "high chair"),
    "bar_stool": ("bar chair", "chair", "bar stool"),
    "bean_bag": ("bean bag chair", "chair", "bean bag"),
    "loveseat": ("loveseat", "sofa", "loveseat"),
    "corner_sofa": ("l shape sofa", "sofa", "corner sofa"),
    "theater_seats": ("row of theater seats", "misc", "theater seats"),
    "dining_bench": ("dining bench", "seating", "dining bench"),
    "piano_bench": ("piano bench", "seating", "piano bench"),
    # storage
    "chest": ("chest", "misc", "chest"),
    "chest_of_drawers": ("chest of drawers", "chest_of_drawers", "chest of drawers"),
    "dressing_table": ("dressing table", "table", "dressing table"),
    "china_cabinet": ("china cabinet", "cabinet", "china cabinet"),
    "display_case": ("display case", "objects", "display case"),
    "sideboard": ("sideboard", "misc", "sideboard"),
    "buffet": ("buffet", "counter", "buffet"),
    "hutch": ("hutch", "misc", "hutch"),
    "media_console": ("media console", "misc", "media console"),
    "storage_cabinet": ("storage cabinet", "cabinet", "storage cabinet"),
    "wall_cabinet": ("wall cabinet", "cabinet", "wall cabinet"),
    "medicine_cabinet": ("medicine cabinet", "cabinet", "medicine cabinet"),
    "file_cabinet": ("file cabinet", "cabinet", "filing cabinet"),
    "pantry": ("pantry", "misc", "pantry"),
    "shelving_unit": ("storage shelving", "shelving", "shelving unit"),
    "shoe_rack": ("shoe shelves", "shelving", "shoe rack"),
    "spice_rack": ("spice rack", "shelving", "spice rack"),
    "clothes_rack": ("clothes rack", "misc", "clothes rack"),
    "storage_bin": ("storage bin", "misc", "storage bin"),
    "basket": ("basket", "objects", "basket"),
    "hamper": ("hamper", "objects", "hamper"),
    "suitcase": ("suitcase", "objects", "suitcase"),
    "safe": ("safe", "objects", "safe"),
    # lights, clocks, decoration
    "chandelier": ("chandelier", "lighting", "chandelier"),
    "ceiling_fan": ("ceiling fan", "objects", "ceiling fan"),
    "sconce": ("sconce", "lighting", "sconce"),
    "desk_lamp": ("desk lamp", "lighting", "desk lamp"),
    "wall_clock": ("wall clock", "objects", "clock"),
    "grandfather_clock": ("grandfather clock", "objects", "grandfather clock"),
    "vase": ("vase", "objects", "vase"),
    "flower_vase": ("flower vase", "objects", "flowers"),
    "statue": ("statue", "objects", "statue"),
    "sculpture": ("sculpture", "objects", "sculpture"),
    "bust": ("bust", "objects", "bust"),
    "globe": ("globe", "misc", "globe"),
    "telescope": ("telescope", "objects", "telescope"),
    "trophy": ("trophy", "misc", "trophy"),
    "candelabra": ("candelabra", "objects", "candelabra"),
    "fruit_bowl": ("fruit bowl", "objects", "fruit bowl"),
    "books": ("books", "objects", "books"),
    "photo": ("photo", "picture", "photo"),
    "painting": ("painting", "picture", "painting"),
    "poster": ("poster", "picture", "poster"),
    "calendar": ("calendar", "misc", "calendar"),
    "carpet": ("carpet", "floor", "carpet"),
    "planter": ("planter", "objects", "planter"),
    "flowerpot": ("flowerpot", "objects", "flower pot"),
    "bonsai": ("bonsai tree", "misc", "bonsai"),
    "fish_tank": ("fish tank", "misc", "fish tank"),
    "aquarium": ("aquarium", "misc", "aquarium"),
    "firewood": ("firewood", "misc", "firewood"),
    "dog_bed": ("dog bed", "bed", "dog bed"),
    # music, media, games
    "piano": ("piano", "objects", "piano"),
    "guitar": ("guitar", "objects", "guitar"),
    "drums": ("drums", "objects", "drum set"),
    "speaker": ("speaker", "objects", "speaker"),
    "record_player": ("record player", "objects", "record player"),
    "telephone": ("telephone", "objects", "telephone"),
    "laptop": ("laptop", "objects", "laptop"),
    "printer": ("printer", "objects", "printer"),
    "projector": ("projector", "objects", "projector"),
    "projector_screen": ("projector screen", "misc", "projector screen"),
    "blackboard": ("blackboard", "objects", "blackboard"),
    "easel": ("easel", "shelving", "easel"),
    "pool_table": ("pool table", "table", "pool table"),
    "ping_pong_table": ("ping pong table", "table", "ping pong table"),
    "foosball_table": ("foosball table", "table", "foosball table"),
    "arcade_game": ("arcade game", "misc", "arcade machine"),
    "dartboard": ("dartboard", "objects", "dartboard"),
    "cue_rack": ("rack with pool cues", "shelving", "cue rack"),
    "stuffed_animal": ("stuffed animal", "objects", "teddy bear"),
    # exercise and spa
    "treadmill": ("treadmill", "gym_equipment", "treadmill"),
    "elliptical": ("elliptical", "gym_equipment", "elliptical"),
    "weight_bench": ("weight bench", "gym_equipment", "weight bench"),
    "weight_machine": ("weight machine", "gym_equipment", "weight machine"),
    "weights": ("weights", "gym_equipment", "weights"),
    "exercise_ball": ("exercise ball", "gym_equipment", "exercise ball"),
    "exercise_mat": ("exercise mat", "gym_equipment", "exercise mat"),
    "yoga_mat": ("yoga mat", "misc", "yoga mat"),
    "hot_tub": ("hot tub", "bathtub", "hot tub"),
    "sauna_bench": ("sauna bench", "seating", "sauna bench"),
    "sauna_heater": ("sauna heater", "misc", "sauna heater"),
    "massage_table": ("massage table", "table", "massage table"),
    "tanning_bed": ("tanning bed", "bed", "tanning bed"),
    "water_cooler": ("water cooler", "objects", "water cooler"),
    # bathroom
    "bidet": ("bidet", "toilet", "bidet"),
    "towel_rack": ("towel rack", "misc", "towel rack"),
    "towel_basket": ("towel basket", "objects", "towel basket"),
    "bathrobe": ("bathrobe", "clothes", "bathrobe"),
    "bath_mat": ("bath mat", "floor", "bath mat"),
    "toilet_paper": ("toilet paper", "objects", "toilet paper"),
    "tissue_box": ("tissue box", "objects", "tissue box"),
    "scale": ("scale", "objects", "scale"),
    "trash_can": ("trash can", "objects", "trash can"),
    # kitchen and bar
    "microwave": ("microwave", "appliances", "microwave"),
    "dishwasher": ("dishwasher", "appliances", "dishwasher"),
    "oven": ("oven", "appliances", "oven"),
    "range_hood": ("range hood", "objects", "range hood"),
    "coffee_maker": ("coffee maker", "appliances", "coffee maker"),
    "toaster": ("toaster", "appliances", "toaster"),
    "kettle": ("kettle", "objects", "kettle"),
    "freezer": ("freezer", "appliances", "freezer"),
    "mini_fridge": ("mini fridge", "appliances", "mini fridge"),
    "wine_cabinet": ("wine cabinet", "cabinet", "wine cabinet"),
    "wine_rack": ("shelves with wine", "shelving", "wine rack"),
    "bar_cabinet": ("bar cabinet", "cabinet", "bar cabinet"),
    "wet_bar": ("wet bar", "counter", "bar counter"),
    # utility
    "water_heater": ("water heater", "objects", "water heater"),
    "furnace": ("furnace", "misc", "furnace"),
    "boiler": ("boiler", "misc", "boiler"),
    "breaker_box": ("power breaker box", "misc", "breaker box"),
    "radiator": ("radiator", "objects", "radiator"),
    "heater": ("heater", "objects", "heater"),
    "fan": ("fan", "objects", "fan"),
    "air_conditioner": ("air conditioner", "objects", "air conditioner"),
    "workbench": ("work bench", "table", "workbench"),
    "toolbox": ("toolbox", "objects", "toolbox"),
    "ironing_board": ("ironing board", "objects", "ironing board"),
    "sewing_machine": ("sewing machine", "appliances", "sewing machine"),
    "vacuum_cleaner": ("vacuum cleaner", "appliances", "vacuum cleaner"),
    "bucket": ("bucket", "objects", "bucket"),
    "broom": ("push broom", "objects", "broom"),
    "bicycle": ("bicycle", "objects", "bicycle"),
    "cart": ("cart", "objects", "cart"),
    "umbrella": ("umbrella", "objects", "umbrella"),
}
CATEGORIES.update({c: (cls, words) for c, (_, cls, words) in MATTERPORT_CATEGORIES.items()})

# outdoor places (stages/world/outdoor.py)
CATEGORIES.update({
    "patio_table": ("table", "patio table"),
    "patio_chair": ("chair", "patio chair"),
    "sun_lounger": ("chair", "lounge chair"),
    "grill": ("appliances", "grill"),
    "bush": ("plant", "bush"),
    "tree": ("plant", "tree"),
    "fence": ("railing", "fence"),
    "balcony_railing": ("railing", "railing"),
    "porch_post": ("column", "post"),
    "pool": ("misc", "pool"),
    "car": ("misc", "car"),
    "garage_door": ("door", "garage door"),
    "garage_shelf": ("shelving", "shelves"),
    "lawn_mower": ("objects", "lawn mower"),
    "porch_swing": ("seating", "porch swing"),
})

# Categories an instruction may name as a landmark: large, distinctive, seen from afar.
LANDMARKS: frozenset[str] = frozenset({
    "bed", "dresser", "wardrobe", "sofa", "armchair", "coffee_table", "tv", "bookshelf",
    "floor_lamp", "plant", "dining_table", "counter", "kitchen_island", "refrigerator", "stove",
    "toilet", "bathtub", "shower", "vanity", "mirror", "desk", "washer", "dryer", "bench",
    "fireplace", "picture", "whiteboard", "exercise_bike", "front_door", "coat_rack", "rug",
    # of MATTERPORT_CATEGORIES: furniture and appliances at least knee-high or a metre wide,
    # and what hangs where everyone sees it
    "side_table", "end_table", "round_table", "reading_table", "folding_table", "ottoman",
    "recliner", "rocking_chair", "lounge_chair", "sofa_chair", "high_chair", "bar_stool",
    "bean_bag", "loveseat", "corner_sofa", "theater_seats", "dining_bench", "chest",
    "chest_of_drawers", "dressing_table", "china_cabinet", "display_case", "sideboard", "buffet",
    "hutch", "media_console", "storage_cabinet", "file_cabinet", "pantry", "shelving_unit",
    "shoe_rack", "clothes_rack", "safe", "chandelier", "ceiling_fan", "grandfather_clock", "vase",
    "statue", "sculpture", "globe", "telescope", "painting", "poster", "carpet", "planter",
    "fish_tank", "aquarium", "dog_bed", "piano", "guitar", "drums", "speaker", "projector_screen",
    "blackboard", "easel", "pool_table", "ping_pong_table", "foosball_table", "arcade_game",
    "dartboard", "treadmill", "elliptical", "weight_bench",
    "weight_machine", "weights", "exercise_ball", "hot_tub", "sauna_bench", "sauna_heater",
    "massage_table", "tanning_bed", "water_cooler", "bidet", "towel_rack", "microwave",
    "dishwasher", "oven", "range_hood", "freezer", "mini_fridge", "wine_cabinet", "wine_rack",
    "bar_cabinet", "wet_bar", "water_heater", "furnace", "boiler", "radiator", "air_conditioner",
    "workbench", "ironing_board", "sewing_machine", "vacuum_cleaner", "bicycle", "cart",
})
# outdoor places (stages/world/outdoor.py)
LANDMARKS = LANDMARKS | frozenset({
    "patio_table", "sun_lounger", "grill", "tree", "fence", "pool", "car", "garage_door", "porch_swing",
    "umbrella", "lawn_mower",
})


def mpcat40_index(category: str) -> int:
    return MPCAT40_INDEX[CATEGORIES[category][0]]


def spoken_name(category: str) -> str:
    """The words for a category: the catalogue's, or a Matterport3D raw label as it is written."""
    entry = CATEGORIES.get(category)
    return entry[1] if entry is not None else category.replace("_", " ")
