"""Object shapes built from boxes, cylinders and spheres.

Each builder returns parts in the object's own frame: footprint centred on the origin, bottom at
z = 0, front facing +y (the back goes against a wall). A part is (sub-category, mesh, material
slot); a sub-category other than None makes the part its own object instance (a pillow on a bed).
"""
from __future__ import annotations

import numpy as np
import trimesh

Part = tuple[str | None, trimesh.Trimesh, str]


def box(cx, cy, cz, sx, sy, sz) -> trimesh.Trimesh:
    """A box centred on (cx, cy, cz) with extents (sx, sy, sz)."""
    return trimesh.creation.box((sx, sy, sz), trimesh.transformations.translation_matrix((cx, cy, cz)))


def cyl(cx, cy, cz, r, h, axis="z", sections=12) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=r, height=h, sections=sections)
    if axis == "y":
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    elif axis == "x":
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    m.apply_translation((cx, cy, cz))
    return m


def ball(cx, cy, cz, r) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=1, radius=r)
    m.apply_translation((cx, cy, cz))
    return m


def legs(w, d, h, r=0.025, inset=0.05, slot="wood") -> list[Part]:
    xs, ys = w / 2 - inset, d / 2 - inset
    return [(None, box(sx * xs, sy * ys, h / 2, 2 * r, 2 * r, h), slot) for sx in (-1, 1) for sy in (-1, 1)]


def table_shape(w, d, h, top="wood", leg="wood") -> list[Part]:
    return [(None, box(0, 0, h - 0.02, w, d, 0.04), top)] + legs(w, d, h - 0.04, slot=leg)


def chair(rng) -> list[Part]:
    s, h = 0.45, 0.45
    slot = "wood" if rng.random() < 0.6 else "black"
    return [(None, box(0, 0, h, s, s, 0.05), slot), (None, box(0, -s / 2 + 0.025, h + 0.25, s, 0.05, 0.45), slot)] + legs(s, s, h - 0.02, r=0.02, inset=0.03, slot=slot)


def sofa(rng, w=None) -> list[Part]:
    w = w or float(rng.uniform(1.8, 2.4))
    d = 0.9
    parts = [(None, box(0, 0.05, 0.22, w, d - 0.1, 0.36), "fabric"),
             (None, box(0, -d / 2 + 0.1, 0.55, w, 0.2, 0.7), "fabric")]
    parts += [(None, box(sx * (w / 2 - 0.1), 0.0, 0.32, 0.2, d, 0.56), "fabric") for sx in (-1, 1)]
    n = 2 if w < 2.1 else 3
    cw = (w - 0.4) / n
    parts += [("cushion", box(-w / 2 + 0.2 + cw * (k + 0.5), 0.1, 0.46, cw - 0.03, d - 0.35, 0.12), "fabric_accent") for k in range(n)]
    return parts + legs(w, d, 0.05, r=0.03, slot="wood_dark")


def armchair(rng) -> list[Part]:
    w, d = 0.9, 0.85
    return [(None, box(0, 0.05, 0.22, w, d - 0.1, 0.36), "fabric_accent"),
            (None, box(0, -d / 2 + 0.1, 0.55, w, 0.2, 0.7), "fabric_accent"),
            (None, box(-w / 2 + 0.1, 0, 0.32, 0.2, d, 0.56), "fabric_accent"),
            (None, box(w / 2 - 0.1, 0, 0.32, 0.2, d, 0.56), "fabric_accent"),
            ("cushion", box(0, 0.1, 0.46, w - 0.45, d - 0.35, 0.12), "fabric")]


def bed(rng) -> list[Part]:
    w = float(rng.choice([1.0, 1.4, 1.6, 1.8]))
    d = 2.05
    parts = [(None, box(0, 0, 0.18, w, d, 0.26), "wood"),
             (None, box(0, 0.03, 0.41, w - 0.06, d - 0.1, 0.2), "white"),
             (None, box(0, 0.3, 0.52, w - 0.02, d * 0.62, 0.04), "fabric_accent"),
             (None, box(0, -d / 2 + 0.04, 0.55, w + 0.04, 0.08, 1.1), "wood_dark")]
    n = 1 if w < 1.2 else 2
    pw = (w - 0.2) / n
    parts += [("cushion", box(-w / 2 + 0.1 + pw * (k + 0.5), -d / 2 + 0.32, 0.57, pw - 0.06, 0.4, 0.14), "white") for k in range(n)]
    return parts


def drawers(w, d, h, n, body="wood", front="wood_dark") -> list[Part]:
    parts = [(None, box(0, 0, h / 2, w, d, h), body)]
    dh = (h - 0.1) / n
    for k in range(n):
        z = 0.07 + dh * (k + 0.5)
        parts.append((None, box(0, d / 2 + 0.005, z, w - 0.06, 0.012, dh - 0.03), front))
        parts.append((None, box(0, d / 2 + 0.02, z, 0.12, 0.02, 0.02), "metal"))
    return parts


def nightstand(rng) -> list[Part]:
    return drawers(0.45, 0.4, 0.55, 2)


def dresser(rng) -> list[Part]:
    return drawers(float(rng.uniform(1.0, 1.4)), 0.5, 0.85, 3)


def wardrobe(rng) -> list[Part]:
    w, d, h = float(rng.uniform(1.0, 1.6)), 0.6, 2.0
    return [(None, box(0, 0, h / 2, w, d, h), "cabinet"),
            (None, box(0, d / 2 + 0.004, h / 2, 0.01, 0.01, h - 0.1), "black"),
            (None, box(-0.06, d / 2 + 0.02, 1.05, 0.02, 0.02, 0.3), "metal"),
            (None, box(0.06, d / 2 + 0.02, 1.05, 0.02, 0.02, 0.3), "metal")]


def coffee_table(rng) -> list[Part]:
    return table_shape(float(rng.uniform(0.9, 1.2)), 0.55, 0.42)


def tv_stand(rng) -> list[Part]:
    return drawers(float(rng.uniform(1.3, 1.8)), 0.42, 0.5, 1, body="cabinet", front="wood")


def tv(rng) -> list[Part]:
    w = float(rng.uniform(0.9, 1.4))
    return [(None, box(0, 0, 0.06, 0.3, 0.2, 0.04), "black"), (None, box(0, 0, 0.12, 0.05, 0.03, 0.12), "black"),
            (None, box(0, 0, 0.18 + w * 0.28, w, 0.05, w * 0.56), "black")]


def bookshelf(rng) -> list[Part]:
    w, d, h = float(rng.uniform(0.8, 1.2)), 0.35, float(rng.uniform(1.7, 2.0))
    parts = [(None, box(sx * (w / 2 - 0.015), 0, h / 2, 0.03, d, h), "wood") for sx in (-1, 1)]
    parts.append((None, box(0, -d / 2 + 0.01, h / 2, w, 0.02, h), "wood_dark"))
    n = 5
    for k in range(n + 1):
        z = 0.02 + k * (h - 0.04) / n
        parts.append((None, box(0, 0, z, w - 0.06, d, 0.03), "wood"))
        if k < n:
            x = -w / 2 + 0.05
            while x < w / 2 - 0.12:
                bw, bh = float(rng.uniform(0.03, 0.08)), float(rng.uniform(0.18, 0.3))
                parts.append((None, box(x + bw / 2, 0.02, z + 0.015 + bh / 2, bw, d - 0.1, bh),
                              ("book", "fabric_accent", "fabric", "wood_dark")[int(rng.integers(4))]))
                x += bw + 0.005
    return parts


def floor_lamp(rng) -> list[Part]:
    return [(None, cyl(0, 0, 0.015, 0.15, 0.03), "metal"), (None, cyl(0, 0, 0.78, 0.015, 1.5, sections=6), "metal"),
            (None, cyl(0, 0, 1.55, 0.2, 0.3), "lampshade")]


def table_lamp(rng) -> list[Part]:
    return [(None, cyl(0, 0, 0.15, 0.06, 0.3), "ceramic"), (None, cyl(0, 0, 0.4, 0.13, 0.2), "lampshade")]


def ceiling_light(rng) -> list[Part]:
    return [(None, cyl(0, 0, 0.03, 0.22, 0.06), "bright")]


def plant(rng) -> list[Part]:
    s = float(rng.uniform(0.7, 1.3))
    parts = [(None, cyl(0, 0, 0.18 * s, 0.17 * s, 0.36 * s), "terracotta")]
    for k in range(3):
        a = k * 2.1 + float(rng.uniform(0, 1))
        parts.append((None, ball(0.08 * s * np.cos(a), 0.08 * s * np.sin(a), (0.55 + 0.18 * k) * s, (0.26 - 0.04 * k) * s), "leaf"))
    return parts


def dining_table(rng) -> list[Part]:
    return table_shape(float(rng.uniform(1.4, 1.8)), 0.9, 0.75)


def counter(rng, length=2.4) -> list[Part]:
    parts = [(None, box(0, -0.02, 0.05, length, 0.56, 0.1), "black"),
             (None, box(0, 0, 0.5, length, 0.58, 0.8), "cabinet"),
             (None, box(0, 0.01, 0.92, length, 0.62, 0.04), "countertop")]
    n = max(1, int(length / 0.6))
    for k in range(1, n):
        parts.append((None, box(-length / 2 + k * length / n, 0.292, 0.5, 0.01, 0.01, 0.76), "black"))
    return parts


def kitchen_island(rng) -> list[Part]:
    w = float(rng.uniform(1.4, 2.0))
    return [(None, box(0, 0, 0.45, w, 0.8, 0.9), "cabinet"), (None, box(0, 0, 0.92, w + 0.1, 0.95, 0.04), "countertop")]


def upper_cabinet(rng, length=2.4) -> list[Part]:
    parts = [(None, box(0, 0, 0.35, length, 0.35, 0.7), "cabinet")]
    n = max(1, int(length / 0.6))
    for k in range(1, n):
        parts.append((None, box(-length / 2 + k * length / n, 0.18, 0.35, 0.01, 0.01, 0.66), "black"))
    return parts


def refrigerator(rng) -> list[Part]:
    slot = "metal" if rng.random() < 0.5 else "white"
    return [(None, box(0, 0, 0.92, 0.8, 0.7, 1.84), slot), (None, box(0, 0.355, 1.2, 0.78, 0.01, 0.01), "black"),
            (None, box(0.3, 0.37, 1.45, 0.03, 0.03, 0.4), "black"), (None, box(0.3, 0.37, 0.85, 0.03, 0.03, 0.4), "black")]


def stove(rng) -> list[Part]:
    parts = [(None, box(0, 0, 0.45, 0.76, 0.62, 0.9), "white"), (None, box(0, 0, 0.91, 0.76, 0.62, 0.02), "black"),
             (None, box(0, 0.312, 0.45, 0.6, 0.01, 0.4), "black")]
    parts += [(None, cyl(sx * 0.17, sy * 0.14, 0.925, 0.08, 0.01), "metal") for sx in (-1, 1) for sy in (-1, 1)]
    return parts


def sink(rng) -> list[Part]:
    return [(None, box(0, 0, 0.005, 0.6, 0.42, 0.01), "metal"), (None, cyl(0, -0.25, 0.15, 0.015, 0.3, sections=6), "metal"),
            (None, box(0, -0.18, 0.29, 0.02, 0.16, 0.02), "metal")]


def stool(rng) -> list[Part]:
    return [(None, cyl(0, 0, 0.66, 0.18, 0.04), "wood")] + legs(0.26, 0.26, 0.64, r=0.015, inset=0.0, slot="metal")


def toilet(rng) -> list[Part]:
    return [(None, box(0, 0.05, 0.18, 0.3, 0.4, 0.36), "ceramic"), (None, cyl(0, 0.1, 0.33, 0.2, 0.12), "ceramic"),
            (None, cyl(0, 0.1, 0.4, 0.2, 0.02), "white"), (None, box(0, -0.22, 0.6, 0.45, 0.18, 0.4), "ceramic")]


def bathtub(rng) -> list[Part]:
    L, W, H, t = 1.7, 0.75, 0.55, 0.08
    return [(None, box(0, 0, 0.06, L, W, 0.12), "ceramic"),
            (None, box(0, -W / 2 + t / 2, H / 2, L, t, H), "ceramic"), (None, box(0, W / 2 - t / 2, H / 2, L, t, H), "ceramic"),
            (None, box(-L / 2 + t / 2, 0, H / 2, t, W, H), "ceramic"), (None, box(L / 2 - t / 2, 0, H / 2, t, W, H), "ceramic"),
            (None, cyl(-L / 2 + 0.15, -W / 2 + 0.06, H + 0.1, 0.015, 0.2, sections=6), "metal")]


def shower(rng) -> list[Part]:
    s = 0.9
    return [(None, box(0, 0, 0.04, s, s, 0.08), "ceramic"),
            (None, box(0, s / 2 - 0.01, 1.05, s, 0.02, 1.9), "glass"),
            (None, box(s / 2 - 0.01, 0, 1.05, 0.02, s, 1.9), "glass"),
            (None, cyl(0, -s / 2 + 0.1, 2.0, 0.08, 0.03), "metal")]


def vanity(rng) -> list[Part]:
    w = float(rng.uniform(0.6, 1.0))
    return [(None, box(0, 0, 0.4, w, 0.48, 0.8), "cabinet"), (None, box(0, 0, 0.83, w + 0.02, 0.5, 0.06), "ceramic"),
            (None, box(0, 0.04, 0.865, w * 0.55, 0.3, 0.01), "white"), (None, cyl(0, -0.17, 0.95, 0.015, 0.2, sections=6), "metal")]


def mirror(rng) -> list[Part]:
    w, h = float(rng.uniform(0.5, 0.9)), float(rng.uniform(0.6, 0.9))
    return [(None, box(0, 0, h / 2, w + 0.06, 0.02, h + 0.06), "metal"), (None, box(0, 0.012, h / 2, w, 0.01, h), "mirror")]


def towel(rng) -> list[Part]:
    return [(None, box(0, 0.03, 0.6, 0.6, 0.02, 0.02), "metal"), (None, box(0, 0.03, 0.32, 0.45, 0.03, 0.55), "fabric_accent")]


def desk(rng) -> list[Part]:
    w, d, h = float(rng.uniform(1.1, 1.5)), 0.65, 0.74
    return [(None, box(0, 0, h - 0.02, w, d, 0.04), "wood"), (None, box(-w / 2 + 0.02, 0, (h - 0.04) / 2, 0.04, d, h - 0.04), "wood"),
            (None, box(w / 2 - 0.22, 0, (h - 0.04) / 2, 0.4, d - 0.04, h - 0.04), "wood_dark")]


def office_chair(rng) -> list[Part]:
    return [(None, box(0, 0, 0.03, 0.6, 0.06, 0.04), "black"), (None, box(0, 0, 0.03, 0.06, 0.6, 0.04), "black"),
            (None, cyl(0, 0, 0.25, 0.025, 0.4, sections=6), "metal"), (None, box(0, 0, 0.48, 0.5, 0.48, 0.08), "black"),
            (None, box(0, -0.22, 0.8, 0.46, 0.05, 0.5), "black")]


def monitor(rng) -> list[Part]:
    return [(None, box(0, -0.1, 0.01, 0.22, 0.18, 0.02), "black"), (None, box(0, -0.12, 0.15, 0.04, 0.03, 0.26), "black"),
            (None, box(0, -0.08, 0.28, 0.6, 0.03, 0.36), "black")]


def washer(rng) -> list[Part]:
    return [(None, box(0, 0, 0.43, 0.6, 0.6, 0.86), "white"), (None, cyl(0, 0.3, 0.42, 0.19, 0.02, axis="y", sections=16), "black"),
            (None, box(0, 0.3, 0.78, 0.5, 0.01, 0.08), "metal")]


def laundry_basket(rng) -> list[Part]:
    return [(None, cyl(0, 0, 0.25, 0.22, 0.5), "fabric")]


def wall_shelf(rng) -> list[Part]:
    w = float(rng.uniform(0.7, 1.2))
    parts = [(None, box(0, 0, 0.015, w, 0.25, 0.03), "wood")]
    for k in range(int(rng.integers(2, 4))):
        x = -w / 2 + (k + 0.5) * w / 3.2
        parts.append((None, box(x, 0, 0.03 + 0.1, 0.18, 0.18, 0.2), ("book", "fabric_accent", "terracotta")[k % 3]))
    return parts


def bench(rng) -> list[Part]:
    w = float(rng.uniform(1.0, 1.4))
    return [(None, box(0, 0, 0.45, w, 0.4, 0.05), "wood"), (None, box(-w / 2 + 0.05, 0, 0.21, 0.05, 0.36, 0.42), "wood_dark"),
            (None, box(w / 2 - 0.05, 0, 0.21, 0.05, 0.36, 0.42), "wood_dark")]


def coat_rack(rng) -> list[Part]:
    parts = [(None, cyl(0, 0, 0.02, 0.2, 0.04), "wood_dark"), (None, cyl(0, 0, 0.9, 0.02, 1.8, sections=6), "wood_dark")]
    parts += [(None, box(0.09 * np.cos(a), 0.09 * np.sin(a), 1.7, 0.18, 0.02, 0.02), "wood_dark") for a in (0.0, 1.6)]
    parts.append((None, box(0.12, 0.0, 1.35, 0.2, 0.12, 0.6), "fabric_accent"))
    return parts


def rug(rng, w=2.0, d=1.4) -> list[Part]:
    return [(None, box(0, 0, 0.005, w, d, 0.01), "fabric_accent")]


def picture(rng) -> list[Part]:
    w, h = float(rng.uniform(0.5, 1.1)), float(rng.uniform(0.4, 0.8))
    canvas = ("fabric_accent", "leaf", "book", "countertop")[int(rng.integers(4))]
    return [(None, box(0, 0.01, h / 2, w + 0.06, 0.02, h + 0.06), "wood_dark"), (None, box(0, 0.022, h / 2, w, 0.01, h), canvas)]


def window(rng, w=1.2, h=1.2) -> list[Part]:
    f = 0.05
    return [(None, box(0, 0.01, h / 2, w, 0.02, h), "bright"),
            (None, box(0, 0.03, f / 2, w + 0.1, 0.06, f), "white"), (None, box(0, 0.03, h - f / 2, w + 0.1, 0.06, f), "white"),
            (None, box(-w / 2, 0.03, h / 2, f, 0.06, h), "white"), (None, box(w / 2, 0.03, h / 2, f, 0.06, h), "white"),
            (None, box(0, 0.03, h / 2, 0.03, 0.04, h), "white")]


def curtain(rng, h=2.2) -> list[Part]:
    return [(None, box(0, 0.05, h / 2, 0.35, 0.06, h), "fabric")]


def front_door(rng, w=1.0, h=2.1) -> list[Part]:
    # fills the whole opening, or rays would leak out of the house above it
    return [(None, box(0, 0.0, h / 2, w, 0.05, h), "wood_dark"), (None, cyl(w / 2 - 0.1, 0.04, 1.0, 0.03, 0.04, axis="y"), "metal")]


def fireplace(rng) -> list[Part]:
    return [(None, box(0, 0, 0.55, 1.4, 0.4, 1.1), "countertop"), (None, box(0, 0.201, 0.35, 0.7, 0.01, 0.55), "black"),
            (None, box(0, 0.03, 1.13, 1.6, 0.5, 0.06), "wood_dark")]


def cardboard_box(rng) -> list[Part]:
    s = float(rng.uniform(0.3, 0.5))
    return [(None, box(0, 0, s / 2, s, s * 0.8, s), "wood")]


def clothes(rng, w=1.4) -> list[Part]:
    parts = [(None, box(0, 0, 1.75, w, 0.03, 0.03), "metal")]
    x = -w / 2 + 0.08
    while x < w / 2 - 0.08:
        parts.append((None, box(x, 0, 1.35, 0.05, 0.45, float(rng.uniform(0.6, 0.9))), ("fabric", "fabric_accent")[int(rng.integers(2))]))
        x += 0.11
    return parts


def whiteboard(rng) -> list[Part]:
    return [(None, box(0, 0.01, 0.45, 1.3, 0.02, 0.9), "metal"), (None, box(0, 0.022, 0.45, 1.24, 0.01, 0.84), "white")]


def exercise_bike(rng) -> list[Part]:
    return [(None, box(0, 0, 0.04, 0.5, 1.1, 0.08), "black"), (None, box(0, 0.3, 0.45, 0.08, 0.08, 0.8), "black"),
            (None, box(0, -0.25, 0.4, 0.08, 0.08, 0.7), "black"), (None, box(0, -0.25, 0.8, 0.25, 0.3, 0.06), "fabric"),
            (None, box(0, 0.3, 0.9, 0.5, 0.05, 0.05), "metal"), (None, cyl(0, 0.1, 0.3, 0.22, 0.04, axis="y"), "metal")]


BUILDERS = {
    "bed": bed, "nightstand": nightstand, "dresser": dresser, "wardrobe": wardrobe, "sofa": sofa,
    "armchair": armchair, "coffee_table": coffee_table, "tv": tv, "tv_stand": tv_stand,
    "bookshelf": bookshelf, "floor_lamp": floor_lamp, "table_lamp": table_lamp,
    "ceiling_light": ceiling_light, "plant": plant, "dining_table": dining_table,
    "dining_chair": chair, "counter": counter, "kitchen_island": kitchen_island,
    "upper_cabinet": upper_cabinet, "refrigerator": refrigerator, "stove": stove, "sink": sink,
    "stool": stool, "toilet": toilet, "bathtub": bathtub, "shower": shower, "vanity": vanity,
    "mirror": mirror, "towel": towel, "desk": desk, "office_chair": office_chair, "monitor": monitor,
    "washer": washer, "dryer": washer, "laundry_basket": laundry_basket, "wall_shelf": wall_shelf,
    "bench": bench, "coat_rack": coat_rack, "rug": rug, "picture": picture, "window": window,
    "curtain": curtain, "front_door": front_door, "fireplace": fireplace, "box": cardboard_box,
    "clothes": clothes, "whiteboard": whiteboard, "exercise_bike": exercise_bike,
}



# -- generic forms: the Matterport3D categories (catalog.MATTERPORT_CATEGORIES) share these,
# each with its own sizes, so that silhouettes differ without a builder of its own per category.

def _jit(rng, *v) -> list[float]:
    """Sizes scaled by one random factor, so two objects of a category are not identical."""
    k = float(rng.uniform(0.9, 1.1))
    return [x * k for x in v]


def _pick(rng, *slots) -> str:
    return slots[int(rng.integers(len(slots)))]


def cabinet(w, d, h, body="cabinet", front="wood_dark", doors=2, plinth=0.06) -> list[Part]:
    parts = [(None, box(0, 0, plinth / 2, w - 0.04, d - 0.04, plinth), "black"),
             (None, box(0, 0, plinth + (h - plinth) / 2, w, d, h - plinth), body)]
    dw = w / doors
    for k in range(doors):
        x = -w / 2 + dw * (k + 0.5)
        parts.append((None, box(x, d / 2 + 0.006, plinth + (h - plinth) / 2, dw - 0.03, 0.012, h - plinth - 0.04), front))
        hx = x + (dw / 2 - 0.06) * (1 if k % 2 == 0 else -1)
        parts.append((None, box(hx, d / 2 + 0.02, plinth + (h - plinth) * 0.55, 0.02, 0.02, min(0.2, h * 0.2)), "metal"))
    return parts


def glass_cabinet(w, d, h, frame="wood_dark", base=0.8) -> list[Part]:
    parts = cabinet(w, d, base, body=frame, front="wood")
    parts += [(None, box(sx * (w / 2 - 0.025), 0, base + (h - base) / 2, 0.05, d, h - base), frame) for sx in (-1, 1)]
    parts.append((None, box(0, 0, h - 0.025, w, d, 0.05), frame))
    parts.append((None, box(0, d / 2 - 0.01, base + (h - base) / 2, w - 0.1, 0.01, h - base - 0.05), "glass"))
    for z in np.linspace(base + 0.3, h - 0.3, max(1, int((h - base) / 0.4))):
        parts.append((None, box(0, 0, z, w - 0.1, d - 0.06, 0.02), "glass"))
        parts.append((None, box(0, -0.02, z + 0.08, w * 0.5, 0.1, 0.14), "ceramic"))
    return parts


def open_shelves(rng, w, d, h, n, frame="metal", items=("wood", "white", "fabric_accent")) -> list[Part]:
    parts = [(None, box(sx * (w / 2 - 0.02), sy * (d / 2 - 0.02), h / 2, 0.04, 0.04, h), frame) for sx in (-1, 1) for sy in (-1, 1)]
    for k in range(n):
        z = 0.1 + k * (h - 0.15) / max(n - 1, 1)
        parts.append((None, box(0, 0, z, w, d, 0.025), frame))
        if k < n - 1 or n == 1:
            x = -w / 2 + 0.08
            while x < w / 2 - 0.25:
                bw = float(rng.uniform(0.15, 0.3))
                bh = float(rng.uniform(0.12, 0.28))
                parts.append((None, box(x + bw / 2, 0, z + 0.0125 + bh / 2, bw, d * 0.7, bh), _pick(rng, *items)))
                x += bw + 0.05
    return parts


def padded(w, d, h, slot="fabric_accent", feet=True) -> list[Part]:
    parts = [(None, box(0, 0, (h + (0.06 if feet else 0)) / 2, w, d, h - (0.06 if feet else 0)), slot)]
    return parts + (legs(w, d, 0.06, r=0.02, inset=0.04, slot="wood_dark") if feet else [])


def seat(w, d, back_h=0.7, slot="fabric_accent", arms=True, seat_h=0.42) -> list[Part]:
    """An upholstered seat: base, back, arms, a cushion (its own object, as on a sofa)."""
    parts = [(None, box(0, 0.05, (seat_h - 0.06) / 2, w, d - 0.1, seat_h - 0.06), slot),
             (None, box(0, -d / 2 + 0.1, back_h / 2 + 0.2, w, 0.2, back_h), slot),
             ("cushion", box(0, 0.1, seat_h, w - (0.45 if arms else 0.1), d - 0.35, 0.1), "fabric")]
    if arms:
        parts += [(None, box(sx * (w / 2 - 0.1), 0, 0.32, 0.2, d, 0.56), slot) for sx in (-1, 1)]
    return parts


def appliance(w, d, h, slot="white", face="black", z_face=None) -> list[Part]:
    return [(None, box(0, 0, h / 2, w, d, h), slot),
            (None, box(0, d / 2 + 0.005, z_face if z_face is not None else h * 0.6, w * 0.7, 0.01, min(h * 0.3, 0.4)), face)]


def tall_cyl(r, h, slot="metal", cap="black") -> list[Part]:
    return [(None, cyl(0, 0, h / 2, r, h, sections=16), slot), (None, cyl(0, 0, h + 0.03, r * 0.3, 0.06), cap)]


def panel(w, h, face, frame=None, depth=0.03) -> list[Part]:
    """A wall-mounted flat thing, its back on the wall (y = 0)."""
    if frame is None:
        return [(None, box(0, depth / 2, h / 2, w, depth, h), face)]
    return [(None, box(0, depth / 2, h / 2 + 0.025, w + 0.05, depth, h + 0.05), frame),
            (None, box(0, depth + 0.005, h / 2 + 0.025, w, 0.01, h), face)]


HANGING = frozenset({"ceiling_fan", "chandelier", "projector"})
"""Categories built by ``hanging``: ``house.furnish`` runs their rod on up to the room's ceiling."""
HANG_TOP = 2.45


def hanging(body: list[Part], drop=0.45, top=HANG_TOP) -> list[Part]:
    """Parts made standing on z = 0, hung from a rod so that their top is ``drop`` below ``top``:
    ceiling-hung objects are placed like floor ones (at z = 0) but keep their geometry up where
    nothing walks into it (below the lowest ceiling, 2.5 m)."""
    hi = np.max([m.bounds[1] for _, m, _ in body], axis=0)
    z = top - drop - hi[2]
    out = []
    for sub, m, slot in body:
        m = m.copy()
        m.apply_translation((0, 0, z))
        out.append((sub, m, slot))
    return out + [(None, cyl(0, 0, top - drop / 2, 0.012, drop, sections=6), "metal")]


def on_pedestal(top: list[Part], h=0.9, s=0.4, slot="white") -> list[Part]:
    out = [(None, box(0, 0, h / 2, s, s, h), slot)]
    for sub, m, sl in top:
        m = m.copy()
        m.apply_translation((0, 0, h))
        out.append((sub, m, sl))
    return out


def basin(L, W, H, t=0.08, slot="ceramic") -> list[Part]:
    return [(None, box(0, 0, 0.06, L, W, 0.12), slot),
            (None, box(0, -W / 2 + t / 2, H / 2, L, t, H), slot), (None, box(0, W / 2 - t / 2, H / 2, L, t, H), slot),
            (None, box(-L / 2 + t / 2, 0, H / 2, t, W, H), slot), (None, box(L / 2 - t / 2, 0, H / 2, t, W, H), slot)]


def game_table(w, d, h, top, rim="wood_dark", leg="wood_dark", net=False) -> list[Part]:
    parts = [(None, box(0, 0, h - 0.06, w, d, 0.12), rim), (None, box(0, 0, h + 0.003, w - 0.12, d - 0.12, 0.01), top)]
    parts += [(None, box(sx * (w / 2 - 0.12), sy * (d / 2 - 0.12), (h - 0.12) / 2, 0.12, 0.12, h - 0.12), leg) for sx in (-1, 1) for sy in (-1, 1)]
    if net:
        parts.append((None, box(0, 0, h + 0.08, 0.02, d + 0.1, 0.15), "white"))
    return parts


def rocker(rng) -> list[Part]:
    parts = chair(rng)
    return parts + [(None, box(sx * 0.2, 0, 0.02, 0.03, 0.7, 0.04), "wood_dark") for sx in (-1, 1)]


def bar_stool(rng) -> list[Part]:
    return [(None, cyl(0, 0, 0.76, 0.19, 0.06), _pick(rng, "fabric", "black", "wood")), (None, cyl(0, 0, 0.38, 0.025, 0.74, sections=6), "metal"),
            (None, cyl(0, 0, 0.015, 0.2, 0.03), "metal"), (None, cyl(0, 0, 0.3, 0.16, 0.02), "metal")]


def treadmill(rng) -> list[Part]:
    return [(None, box(0, 0, 0.1, 0.8, 1.8, 0.2), "black"), (None, box(0, 0, 0.205, 0.55, 1.6, 0.01), "fabric"),
            (None, box(-0.37, 0.7, 0.65, 0.05, 0.05, 1.1), "metal"), (None, box(0.37, 0.7, 0.65, 0.05, 0.05, 1.1), "metal"),
            (None, box(0, 0.72, 1.2, 0.8, 0.25, 0.1), "black")]


def weight_bench(rng) -> list[Part]:
    return [(None, box(0, -0.1, 0.45, 0.3, 1.2, 0.08), "fabric"), (None, box(0, -0.1, 0.2, 0.1, 1.0, 0.4), "metal"),
            (None, box(-0.4, -0.55, 0.6, 0.05, 0.05, 1.2), "metal"), (None, box(0.4, -0.55, 0.6, 0.05, 0.05, 1.2), "metal"),
            (None, cyl(0, -0.55, 1.15, 0.015, 1.3, axis="y", sections=6).apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (0, -0.55, 1.15))), "metal"),
            (None, cyl(-0.55, -0.55, 1.15, 0.18, 0.05, axis="y").apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (-0.55, -0.55, 1.15))), "black"),
            (None, cyl(0.55, -0.55, 1.15, 0.18, 0.05, axis="y").apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (0.55, -0.55, 1.15))), "black")]


def weight_machine(rng) -> list[Part]:
    return [(None, box(0, 0, 0.03, 1.2, 1.4, 0.06), "black"), (None, box(0, -0.6, 1.05, 0.9, 0.1, 2.1), "metal"),
            (None, box(0, -0.45, 0.6, 0.4, 0.3, 1.1), "black"), (None, box(0, 0.1, 0.48, 0.4, 0.6, 0.1), "fabric"),
            (None, box(0, -0.2, 0.9, 0.4, 0.1, 0.6), "fabric"), (None, box(0, 0.3, 1.9, 1.0, 0.05, 0.05), "metal")]


def elliptical(rng) -> list[Part]:
    return [(None, box(0, 0, 0.05, 0.6, 1.6, 0.1), "black"), (None, cyl(0, -0.6, 0.3, 0.25, 0.12, axis="y"), "black"),
            (None, box(-0.15, 0.1, 0.35, 0.12, 0.4, 0.05), "black"), (None, box(0.15, -0.1, 0.3, 0.12, 0.4, 0.05), "black"),
            (None, box(0, 0.65, 0.8, 0.08, 0.08, 1.5), "metal"), (None, box(0, 0.62, 1.3, 0.6, 0.05, 0.05), "metal")]


def weights(rng) -> list[Part]:
    parts = [(None, box(0, 0, 0.35, 1.2, 0.4, 0.04), "metal"), (None, box(0, 0, 0.7, 1.2, 0.4, 0.04), "metal")]
    parts += legs(1.2, 0.4, 0.72, r=0.02, inset=0.02, slot="black")
    for z in (0.4, 0.75):
        for k in range(5):
            x = -0.48 + k * 0.24
            parts += [(None, cyl(x, 0, z, 0.06, 0.08, axis="y"), "black")]
    return parts


def hot_tub(rng) -> list[Part]:
    s = float(rng.uniform(1.7, 1.9))
    return basin(s, s, 0.85, t=0.15, slot=_pick(rng, "wood_dark", "white")) + [(None, box(0, 0, 0.5, s - 0.3, s - 0.3, 0.01), "glass")]


def sauna_bench(rng) -> list[Part]:
    w = float(rng.uniform(1.4, 1.9))
    return [(None, box(0, 0.15, 0.22, w, 0.45, 0.44), "wood"), (None, box(0, -0.2, 0.45, w, 0.4, 0.9), "wood")]


def massage_table(rng) -> list[Part]:
    parts = [(None, box(0, 0, 0.72, 0.7, 1.9, 0.1), "white"), (None, box(0, 1.02, 0.7, 0.3, 0.15, 0.08), "white")]
    return parts + legs(0.7, 1.9, 0.67, r=0.025, inset=0.08, slot="metal")


def piano(rng) -> list[Part]:
    w = float(rng.uniform(1.4, 1.55))
    return [(None, box(0, -0.05, 0.62, w, 0.5, 1.24), "black"), (None, box(0, 0.3, 0.72, w, 0.2, 0.04), "black"),
            (None, box(0, 0.31, 0.745, w - 0.1, 0.16, 0.01), "white"), (None, box(-w / 2 + 0.05, 0.25, 0.35, 0.08, 0.1, 0.7), "black"),
            (None, box(w / 2 - 0.05, 0.25, 0.35, 0.08, 0.1, 0.7), "black")]


def guitar(rng) -> list[Part]:
    return [(None, box(0, 0, 0.015, 0.3, 0.3, 0.03), "black"), (None, cyl(0, 0.05, 0.35, 0.18, 0.1, axis="y", sections=16), "wood"),
            (None, box(0, 0.05, 0.85, 0.06, 0.04, 0.7), "wood_dark")]


def drums(rng) -> list[Part]:
    parts = [(None, cyl(0, 0, 0.28, 0.28, 0.4, axis="y", sections=16), "white")]
    for x, y, r, z in ((-0.45, 0.1, 0.18, 0.6), (0.45, 0.15, 0.18, 0.55), (-0.2, -0.15, 0.14, 0.75), (0.2, -0.15, 0.14, 0.75)):
        parts += [(None, cyl(x, y, z, r, 0.2, sections=16), "white"), (None, cyl(x, y, z / 2, 0.012, z, sections=6), "metal")]
    parts.append((None, cyl(0.6, -0.3, 1.0, 0.22, 0.01, sections=16), "countertop"))
    parts.append((None, cyl(0.6, -0.3, 0.5, 0.012, 1.0, sections=6), "metal"))
    return parts


def globe(rng) -> list[Part]:
    return [(None, cyl(0, 0, 0.02, 0.2, 0.04), "wood_dark"), (None, cyl(0, 0, 0.35, 0.025, 0.66, sections=6), "wood_dark"),
            (None, ball(0, 0, 0.85, 0.25), _pick(rng, "leaf", "countertop", "book"))]


def telescope(rng) -> list[Part]:
    parts = [(None, box(sx * 0.2 * np.cos(a), 0.2 * np.sin(a), 0.5, 0.03, 0.03, 1.0), "metal") for sx, a in ((1, 0.0), (1, 2.1), (1, 4.2))]
    return parts + [(None, cyl(0, 0, 1.1, 0.07, 1.1, axis="y").apply_transform(trimesh.transformations.rotation_matrix(0.4, (1, 0, 0), (0, 0, 1.1))), "white")]


def arcade_game(rng) -> list[Part]:
    return [(None, box(0, 0, 0.85, 0.65, 0.7, 1.7), _pick(rng, "black", "fabric_accent")), (None, box(0, 0.355, 1.3, 0.5, 0.01, 0.4), "bright"),
            (None, box(0, 0.4, 0.95, 0.6, 0.2, 0.08), "black"), (None, box(0, 0.05, 1.78, 0.65, 0.6, 0.16), "bright")]


def grandfather_clock(rng) -> list[Part]:
    return [(None, box(0, 0, 0.95, 0.5, 0.3, 1.9), "wood_dark"), (None, cyl(0, 0.16, 1.6, 0.15, 0.02, axis="y", sections=16), "white"),
            (None, box(0, 0.152, 0.8, 0.25, 0.01, 0.8), "glass"), (None, box(0, 0, 1.97, 0.56, 0.34, 0.14), "wood_dark")]


def fish_tank(rng, w=1.0, h=0.5) -> list[Part]:
    return cabinet(w, 0.45, 0.75, body="black", front="black") + [(None, box(0, 0, 0.75 + h / 2, w, 0.45, h), "glass"),
                                                                  (None, box(0, 0, 0.8, w - 0.04, 0.41, 0.06), "terracotta"),
                                                                  (None, box(0, 0, 0.78 + h, w, 0.45, 0.04), "black")]


def theater_seats(rng) -> list[Part]:
    n, w = int(rng.integers(2, 4)), 0.75
    parts = []
    for k in range(n):
        x = (k - (n - 1) / 2) * w
        parts += [(sub, m.apply_translation((x, 0, 0)), slot) for sub, m, slot in seat(w, 0.9, back_h=0.8, slot="fabric", arms=False)]
        parts.append((None, box(x + w / 2, 0, 0.35, 0.08, 0.9, 0.7), "black"))
    parts.append((None, box(-n * w / 2, 0, 0.35, 0.08, 0.9, 0.7), "black"))
    return parts


def wet_bar(rng) -> list[Part]:
    w = float(rng.uniform(1.8, 2.6))
    return counter(rng, w) + [(None, box(0, 0.31, 1.05, w, 0.25, 0.3), "wood_dark"), (None, box(0, 0.36, 1.22, w + 0.05, 0.35, 0.04), "countertop")]


def wine_rack(rng) -> list[Part]:
    w, h = float(rng.uniform(0.8, 1.2)), 1.8
    parts = [(None, box(sx * (w / 2 - 0.02), 0, h / 2, 0.04, 0.35, h), "wood") for sx in (-1, 1)]
    for z in np.arange(0.2, h - 0.1, 0.3):
        parts.append((None, box(0, 0, z - 0.06, w, 0.35, 0.02), "wood"))
        parts += [(None, cyl(x, 0, z, 0.04, 0.3, axis="y", sections=8), _pick(rng, "leaf", "black", "fabric_accent"))
                  for x in np.arange(-w / 2 + 0.12, w / 2 - 0.08, 0.15)]
    return parts


def bicycle(rng) -> list[Part]:
    return [(None, cyl(0, -0.5, 0.34, 0.34, 0.04, axis="y", sections=16).apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (0, -0.5, 0.34))), "black"),
            (None, cyl(0, 0.5, 0.34, 0.34, 0.04, axis="y", sections=16).apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (0, 0.5, 0.34))), "black"),
            (None, box(0, 0, 0.6, 0.04, 0.9, 0.05), "fabric_accent"), (None, box(0, -0.3, 0.75, 0.15, 0.25, 0.05), "black"),
            (None, box(0, 0.45, 0.95, 0.5, 0.04, 0.04), "metal")]


def water_heater(rng) -> list[Part]:
    return tall_cyl(float(rng.uniform(0.25, 0.32)), float(rng.uniform(1.3, 1.6)), slot="white", cap="metal")


def ironing_board(rng) -> list[Part]:
    return [(None, box(0, 0, 0.88, 0.38, 1.3, 0.03), "fabric_accent"), (None, box(0, 0.2, 0.44, 0.04, 0.04, 0.88), "metal"),
            (None, box(0, -0.2, 0.44, 0.04, 0.04, 0.88), "metal")]


def vacuum_cleaner(rng) -> list[Part]:
    return [(None, box(0, 0.1, 0.05, 0.3, 0.25, 0.1), _pick(rng, "fabric_accent", "black")), (None, box(0, 0, 0.4, 0.2, 0.15, 0.5), "fabric_accent"),
            (None, cyl(0, -0.02, 0.85, 0.015, 0.5, sections=6), "metal")]


def umbrella_stand(rng) -> list[Part]:
    parts = [(None, cyl(0, 0, 0.25, 0.13, 0.5), _pick(rng, "ceramic", "metal"))]
    return parts + [(None, cyl(0.04 * np.cos(a), 0.04 * np.sin(a), 0.55, 0.02, 0.6, sections=6), _pick(rng, "black", "fabric_accent")) for a in (0.0, 2.5, 4.4)]


def ceiling_fan(rng) -> list[Part]:
    body = [(None, cyl(0, 0, 0.08, 0.12, 0.16), "metal")]
    body += [(None, box(0.35 * np.cos(a), 0.35 * np.sin(a), 0.12, 0.55, 0.12, 0.015).apply_transform(
        trimesh.transformations.rotation_matrix(a, (0, 0, 1), (0.35 * np.cos(a), 0.35 * np.sin(a), 0.12))), "wood") for a in (0.3, 2.4, 4.5)]
    return hanging(body, drop=0.25)


def chandelier(rng) -> list[Part]:
    body = [(None, cyl(0, 0, 0.15, 0.05, 0.3), "metal"), (None, cyl(0, 0, 0.05, 0.35, 0.03), "metal")]
    body += [(None, ball(0.35 * np.cos(a), 0.35 * np.sin(a), 0.12, 0.07), "bright") for a in np.arange(6) * np.pi / 3]
    return hanging(body, drop=0.35)


def projector(rng) -> list[Part]:
    return hanging([(None, box(0, 0, 0.06, 0.35, 0.3, 0.12), "white"), (None, cyl(0, 0.16, 0.06, 0.04, 0.04, axis="y"), "black")], drop=0.3)


def plant_pot(rng, r, h, slot="terracotta", leaves=1) -> list[Part]:
    parts = [(None, cyl(0, 0, h / 2, r, h), slot)]
    return parts + [(None, ball(0.05 * k, 0.03 * k, h + r * (0.8 + 0.6 * k), r * (1.2 - 0.25 * k)), "leaf") for k in range(leaves)]


def flat(w, d, slot) -> list[Part]:
    return [(None, box(0, 0, 0.005, w, d, 0.01), slot)]


def small(w, d, h, slot, top=None) -> list[Part]:
    """A small box, standing on its parent (a table, a counter)."""
    parts = [(None, box(0, 0, h / 2, w, d, h), slot)]
    return parts + ([(None, box(0, d / 2 + 0.003, h * 0.55, w * 0.7, 0.006, h * 0.4), top)] if top else [])


MATTERPORT_BUILDERS = {
    # seating and tables
    "side_table": lambda rng: table_shape(*_jit(rng, 0.5, 0.5, 0.58), top=_pick(rng, "wood", "wood_dark", "glass")),
    "end_table": lambda rng: drawers(*_jit(rng, 0.55, 0.5), 0.6, 1, body="wood", front="wood_dark"),
    "round_table": lambda rng: [(None, cyl(0, 0, 0.73, float(rng.uniform(0.45, 0.6)), 0.04, sections=20), "wood"),
                                (None, cyl(0, 0, 0.37, 0.05, 0.7, sections=8), "wood_dark"), (None, cyl(0, 0, 0.02, 0.3, 0.04), "wood_dark")],
    "reading_table": lambda rng: table_shape(*_jit(rng, 1.3, 0.8), 0.76, top="wood_dark", leg="wood_dark"),
    "folding_table": lambda rng: table_shape(*_jit(rng, 1.5, 0.7, 0.72), top="white", leg="metal"),
    "ottoman": lambda rng: padded(*_jit(rng, 0.7, 0.6, 0.42)),
    "footstool": lambda rng: padded(*_jit(rng, 0.45, 0.4, 0.38), slot="fabric"),
    "step_stool": lambda rng: [(None, box(0, 0.1, 0.12, 0.45, 0.2, 0.24), "white"), (None, box(0, -0.1, 0.24, 0.45, 0.2, 0.48), "white")],
    "pouffe": lambda rng: [(None, cyl(0, 0, 0.2, float(rng.uniform(0.25, 0.32)), 0.4, sections=16), "fabric_accent")],
    "recliner": lambda rng: seat(*_jit(rng, 0.95, 1.0), back_h=0.85, slot=_pick(rng, "fabric", "black")) + [(None, box(0, 0.55, 0.25, 0.6, 0.15, 0.3), "fabric")],
    "rocking_chair": rocker,
    "lounge_chair": lambda rng: seat(*_jit(rng, 0.8, 1.1), back_h=0.6, slot="fabric", arms=False, seat_h=0.35),
    "sofa_chair": lambda rng: seat(*_jit(rng, 0.85, 0.85), back_h=0.55, slot="fabric"),
    "desk_chair": lambda rng: office_chair(rng),
    "high_chair": lambda rng: [(None, box(0, 0, 0.75, 0.4, 0.4, 0.05), "white"), (None, box(0, -0.18, 0.98, 0.4, 0.04, 0.45), "white"),
                               (None, box(0, 0.22, 0.92, 0.45, 0.3, 0.03), "white")] + legs(0.5, 0.5, 0.73, r=0.02, inset=0.02, slot="metal"),
    "bar_stool": bar_stool,
    "bean_bag": lambda rng: [(None, ball(0, 0, 0.4, 0.4).apply_scale((1.0, 1.0, 0.8)), _pick(rng, "fabric", "fabric_accent"))],
    "loveseat": lambda rng: sofa(rng, float(rng.uniform(1.3, 1.6))),
    "corner_sofa": lambda rng: sofa(rng, float(rng.uniform(2.3, 2.6))) + [(None, box(float(rng.choice([-1, 1])) * 0.9, 0.85, 0.22, 0.8, 0.9, 0.36), "fabric")],
    "theater_seats": theater_seats,
    "dining_bench": lambda rng: bench(rng),
    "piano_bench": lambda rng: [(None, box(0, 0, 0.48, 0.8, 0.35, 0.06), "black")] + legs(0.8, 0.35, 0.45, slot="black"),
    # storage
    "chest": lambda rng: [(None, box(0, 0, 0.25, *_jit(rng, 1.0, 0.5), 0.5), "wood_dark"), (None, box(0, 0, 0.5, 1.04, 0.54, 0.06), "wood"),
                          (None, box(0, 0.27, 0.4, 0.1, 0.02, 0.08), "metal")],
    "chest_of_drawers": lambda rng: drawers(*_jit(rng, 0.8, 0.5), 1.2, 5),
    "dressing_table": lambda rng: desk(rng) + [(None, box(0, -0.3, 1.15, 0.7, 0.03, 0.75), "mirror")],
    "china_cabinet": lambda rng: glass_cabinet(*_jit(rng, 1.1, 0.45), 2.0),
    "display_case": lambda rng: glass_cabinet(*_jit(rng, 0.9, 0.45), 1.8, frame="metal", base=0.4),
    "sideboard": lambda rng: cabinet(*_jit(rng, 1.6, 0.45), 0.85, body="wood_dark", front="wood", doors=3),
    "buffet": lambda rng: cabinet(*_jit(rng, 1.8, 0.5), 0.9, body="wood", front="wood_dark", doors=4) + [(None, box(0, 0, 0.92, 1.85, 0.52, 0.04), "countertop")],
    "hutch": lambda rng: cabinet(*_jit(rng, 1.3, 0.5), 0.85, body="wood", front="wood_dark") + open_shelves(rng, 1.2, 0.3, 1.0, 3, frame="wood", items=("ceramic", "white"))[4:],
    "media_console": lambda rng: cabinet(*_jit(rng, 1.6, 0.45), 0.55, body="black", front="wood_dark", doors=3),
    "storage_cabinet": lambda rng: cabinet(*_jit(rng, 0.9, 0.5), 1.9, body="white", front="white"),
    "wall_cabinet": lambda rng: cabinet(*_jit(rng, 0.9, 0.35), 0.7, plinth=0.01),
    "medicine_cabinet": lambda rng: cabinet(0.5, 0.14, 0.65, body="white", front="mirror", doors=1, plinth=0.01),
    "file_cabinet": lambda rng: drawers(0.5, 0.6, float(rng.choice([0.75, 1.3])), 3, body="metal", front="metal"),
    "pantry": lambda rng: cabinet(*_jit(rng, 0.9, 0.6), 2.1, body="cabinet", front="cabinet"),
    "shelving_unit": lambda rng: open_shelves(rng, *_jit(rng, 1.2, 0.45), 1.8, 5, items=("wood", "white", "fabric_accent", "black")),
    "shoe_rack": lambda rng: open_shelves(rng, *_jit(rng, 0.8, 0.32), 0.6, 3, frame="wood", items=("black", "fabric_accent", "white")),
    "spice_rack": lambda rng: open_shelves(rng, 0.6, 0.12, 0.45, 3, frame="wood", items=("terracotta", "leaf", "white")),
    "clothes_rack": lambda rng: clothes(rng, float(rng.uniform(1.0, 1.4))) + [(None, box(sx * 0.7, 0, 0.88, 0.04, 0.4, 1.76), "metal") for sx in (-1, 1)],
    "storage_bin": lambda rng: [(None, box(0, 0, 0.18, *_jit(rng, 0.6, 0.4), 0.36), _pick(rng, "white", "fabric_accent", "black"))],
    "basket": lambda rng: [(None, cyl(0, 0, 0.15, float(rng.uniform(0.15, 0.22)), 0.3), "wood")],
    "hamper": lambda rng: [(None, box(0, 0, 0.3, *_jit(rng, 0.45, 0.35), 0.6), "fabric"), (None, box(0, 0, 0.61, 0.47, 0.37, 0.03), "wood")],
    "suitcase": lambda rng: [(None, box(0, 0, 0.325, *_jit(rng, 0.45, 0.25), 0.65), _pick(rng, "black", "fabric_accent")), (None, box(0, 0, 0.72, 0.2, 0.03, 0.1), "metal")],
    "safe": lambda rng: appliance(*_jit(rng, 0.5, 0.5, 0.6), slot="black", face="metal"),
    # lights, clocks, decoration
    "chandelier": chandelier,
    "ceiling_fan": ceiling_fan,
    "sconce": lambda rng: [(None, box(0, 0.02, 0.1, 0.1, 0.04, 0.2), "metal"), (None, cyl(0, 0.12, 0.2, 0.08, 0.16), "lampshade")],
    "desk_lamp": lambda rng: [(None, cyl(0, 0, 0.01, 0.08, 0.02), "metal"), (None, cyl(0, 0, 0.2, 0.01, 0.38, sections=6), "metal"), (None, cyl(0, 0.05, 0.4, 0.07, 0.1), _pick(rng, "black", "lampshade"))],
    "wall_clock": lambda rng: [(None, cyl(0, 0.02, 0.21, float(rng.uniform(0.14, 0.2)), 0.04, axis="y", sections=20), "white"), (None, box(0, 0.045, 0.2, 0.01, 0.01, 0.12), "black")],
    "grandfather_clock": grandfather_clock,
    "vase": lambda rng: [(None, cyl(0, 0, 0.3, 0.12, 0.6, sections=14), _pick(rng, "ceramic", "terracotta", "glass")), (None, cyl(0, 0, 0.65, 0.07, 0.1), "ceramic")],
    "flower_vase": lambda rng: [(None, cyl(0, 0, 0.12, 0.07, 0.24), "glass"), (None, ball(0, 0, 0.33, 0.13), "fabric_accent")],
    "statue": lambda rng: on_pedestal([(None, cyl(0, 0, 0.35, 0.12, 0.7), "white"), (None, ball(0, 0, 0.8, 0.11), "white")], h=0.8),
    "sculpture": lambda rng: on_pedestal([(None, ball(0, 0, 0.2, 0.2).apply_scale((1.0, 0.6, 1.4)), _pick(rng, "metal", "countertop", "terracotta"))], h=0.9, slot="black"),
    "bust": lambda rng: on_pedestal([(None, box(0, 0, 0.1, 0.3, 0.18, 0.2), "white"), (None, ball(0, 0, 0.32, 0.12), "white")], h=1.0, s=0.35, slot="countertop"),
    "globe": globe,
    "telescope": telescope,
    "trophy": lambda rng: [(None, box(0, 0, 0.04, 0.12, 0.12, 0.08), "black"), (None, cyl(0, 0, 0.16, 0.02, 0.16, sections=6), "metal"), (None, cyl(0, 0, 0.29, 0.07, 0.1), "metal")],
    "candelabra": lambda rng: [(None, cyl(0, 0, 0.02, 0.08, 0.04), "metal"), (None, cyl(0, 0, 0.17, 0.015, 0.3, sections=6), "metal"),
                               (None, box(0, 0, 0.3, 0.35, 0.02, 0.02), "metal")] + [(None, cyl(x, 0, 0.38, 0.015, 0.14, sections=6), "white") for x in (-0.16, 0.0, 0.16)],
    "fruit_bowl": lambda rng: [(None, cyl(0, 0, 0.04, 0.16, 0.08, sections=16), "ceramic")] + [(None, ball(x, y, 0.1, 0.05), _pick(rng, "fabric_accent", "leaf", "terracotta")) for x, y in ((0.05, 0), (-0.05, 0.03), (0, -0.05))],
    "books": lambda rng: [(None, box(0, 0, 0.03 + 0.05 * k, 0.25 - 0.02 * k, 0.18, 0.05), _pick(rng, "book", "fabric_accent", "wood_dark")) for k in range(int(rng.integers(2, 5)))],
    "photo": lambda rng: [(None, box(0, 0.01, 0.14, 0.22, 0.02, 0.28), "wood_dark"), (None, box(0, 0.022, 0.14, 0.17, 0.01, 0.22), "countertop")],
    "painting": lambda rng: panel(*_jit(rng, 1.2, 0.85), face=_pick(rng, "fabric_accent", "leaf", "book"), frame="wood"),
    "poster": lambda rng: panel(*_jit(rng, 0.6, 0.85), face=_pick(rng, "fabric_accent", "leaf", "white"), depth=0.01),
    "calendar": lambda rng: panel(0.3, 0.45, face="white", depth=0.01),
    "carpet": lambda rng: flat(*_jit(rng, 2.4, 1.7), "fabric"),
    "planter": lambda rng: [(None, box(0, 0, 0.25, *_jit(rng, 0.9, 0.35), 0.5), _pick(rng, "wood", "countertop"))] + [(None, ball(x, 0, 0.6, 0.22), "leaf") for x in (-0.25, 0.0, 0.25)],
    "flowerpot": lambda rng: plant_pot(rng, 0.1, 0.18) + [(None, ball(0, 0, 0.42, 0.07), "fabric_accent")],
    "bonsai": lambda rng: [(None, box(0, 0, 0.04, 0.3, 0.2, 0.08), "ceramic"), (None, cyl(0, 0, 0.15, 0.02, 0.2, sections=6), "wood_dark"), (None, ball(0, 0, 0.3, 0.12).apply_scale((1.4, 1.0, 0.6)), "leaf")],
    "fish_tank": lambda rng: fish_tank(rng, float(rng.uniform(0.8, 1.0)), 0.45),
    "aquarium": lambda rng: fish_tank(rng, float(rng.uniform(1.3, 1.6)), 0.65),
    "firewood": lambda rng: [(None, cyl(0, 0.0, 0.07 + 0.12 * k, 0.06, 0.5, axis="y").apply_transform(
        trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (0, 0, 0.07 + 0.12 * k))), "wood_dark") for k in range(3)],
    "dog_bed": lambda rng: basin(*_jit(rng, 0.8, 0.6), 0.2, t=0.1, slot="fabric_accent") + [("cushion", box(0, 0, 0.13, 0.6, 0.4, 0.06), "fabric")],
    # music, media, games
    "piano": piano,
    "guitar": guitar,
    "drums": drums,
    "speaker": lambda rng: appliance(0.3, 0.3, float(rng.uniform(0.9, 1.1)), slot="black", face="fabric", z_face=0.75),
    "record_player": lambda rng: [(None, box(0, 0, 0.05, 0.45, 0.35, 0.1), "wood_dark"), (None, cyl(0, 0, 0.105, 0.15, 0.01, sections=20), "black")],
    "telephone": lambda rng: small(0.2, 0.18, 0.08, "black"),
    "laptop": lambda rng: [(None, box(0, 0, 0.01, 0.35, 0.25, 0.02), "metal"), (None, box(0, -0.12, 0.13, 0.35, 0.01, 0.24), "black")],
    "printer": lambda rng: small(0.45, 0.4, 0.25, "white", top="black"),
    "projector": projector,
    "projector_screen": lambda rng: panel(*_jit(rng, 2.0, 1.2), face="white", frame="black"),
    "blackboard": lambda rng: panel(*_jit(rng, 1.2, 0.9), face="black", frame="wood"),
    "easel": lambda rng: [(None, box(sx * 0.25, 0, 0.8, 0.04, 0.04, 1.6), "wood") for sx in (-1, 1)] + [(None, box(0, -0.35, 0.75, 0.04, 0.04, 1.5), "wood"),
                          (None, box(0, 0.05, 0.75, 0.6, 0.04, 0.04), "wood"), (None, box(0, 0.05, 1.1, 0.55, 0.02, 0.7), _pick(rng, "white", "fabric_accent"))],
    "pool_table": lambda rng: game_table(*_jit(rng, 2.1, 1.2), 0.8, top="leaf"),  # a 7-foot table
    "ping_pong_table": lambda rng: game_table(2.7, 1.5, 0.76, top=_pick(rng, "leaf", "fabric_accent"), rim="black", leg="metal", net=True),
    "foosball_table": lambda rng: game_table(1.4, 0.75, 0.9, top="leaf", rim="wood") + [(None, cyl(x, 0, 0.95, 0.012, 1.0, axis="y", sections=6), "metal") for x in (-0.45, -0.15, 0.15, 0.45)],
    "arcade_game": arcade_game,
    "dartboard": lambda rng: [(None, cyl(0, 0.02, 0.25, 0.23, 0.04, axis="y", sections=20), "black"), (None, cyl(0, 0.045, 0.25, 0.15, 0.01, axis="y", sections=20), "fabric_accent")],
    "cue_rack": lambda rng: [(None, box(0, 0.03, 0.05, 0.6, 0.06, 0.1), "wood_dark"), (None, box(0, 0.03, 1.0, 0.6, 0.06, 0.1), "wood_dark")] +
                            [(None, cyl(x, 0.05, 0.6, 0.012, 1.1, sections=6), "wood") for x in (-0.2, -0.07, 0.07, 0.2)],
    "stuffed_animal": lambda rng: [(None, ball(0, 0, 0.12, 0.12), "fabric_accent"), (None, ball(0, 0.02, 0.3, 0.08), "fabric_accent")],
    # exercise and spa
    "treadmill": treadmill,
    "elliptical": elliptical,
    "weight_bench": weight_bench,
    "weight_machine": weight_machine,
    "weights": weights,
    "exercise_ball": lambda rng: [(None, ball(0, 0, 0.32, 0.32), _pick(rng, "fabric_accent", "white", "black"))],
    "exercise_mat": lambda rng: flat(0.7, 1.8, _pick(rng, "black", "fabric_accent")),
    "yoga_mat": lambda rng: flat(0.6, 1.75, "fabric_accent"),
    "hot_tub": hot_tub,
    "sauna_bench": sauna_bench,
    "sauna_heater": lambda rng: [(None, box(0, 0, 0.35, 0.45, 0.4, 0.7), "metal"), (None, box(0, 0, 0.75, 0.45, 0.4, 0.1), "countertop")],
    "massage_table": massage_table,
    "tanning_bed": lambda rng: [(None, box(0, 0, 0.3, 0.9, 2.0, 0.6), "white"), (None, box(0, 0, 0.62, 0.8, 1.9, 0.03), "glass"), (None, box(0, -0.05, 0.9, 0.9, 1.9, 0.3), "white")],
    "water_cooler": lambda rng: [(None, box(0, 0, 0.5, 0.32, 0.32, 1.0), "white"), (None, cyl(0, 0, 1.2, 0.14, 0.4), "glass")],
    # bathroom
    "bidet": lambda rng: [(None, box(0, 0.05, 0.18, 0.3, 0.45, 0.36), "ceramic"), (None, cyl(0, 0.08, 0.38, 0.19, 0.04), "ceramic"), (None, cyl(0, -0.12, 0.45, 0.015, 0.1, sections=6), "metal")],
    "towel_rack": lambda rng: [(None, box(sx * 0.3, 0.03, 0.35, 0.03, 0.06, 0.7), "metal") for sx in (-1, 1)] + [(None, box(0, 0.06, 0.2 * k + 0.1, 0.6, 0.02, 0.02), "metal") for k in range(3)]
                              + [(None, box(0, 0.08, 0.35, 0.45, 0.03, 0.45), _pick(rng, "white", "fabric_accent"))],
    "towel_basket": lambda rng: [(None, cyl(0, 0, 0.15, 0.2, 0.3), "wood")] + [(None, cyl(0, 0, 0.33 + 0.08 * k, 0.07, 0.3, axis="y").apply_transform(
        trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (0, 0, 0.33 + 0.08 * k))), "white") for k in range(2)],
    "bathrobe": lambda rng: [(None, box(0, 0.03, 0.55, 0.08, 0.06, 0.05), "metal"), (None, box(0, 0.08, 0.02 + 0.45, 0.45, 0.08, 0.9), _pick(rng, "white", "fabric_accent"))],
    "bath_mat": lambda rng: flat(0.8, 0.5, _pick(rng, "white", "fabric_accent")),
    "toilet_paper": lambda rng: [(None, box(0, 0.02, 0.06, 0.16, 0.04, 0.02), "metal"), (None, cyl(0, 0.08, 0.06, 0.055, 0.11, axis="y").apply_transform(
        trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1), (0, 0.08, 0.06))), "white")],
    "tissue_box": lambda rng: small(0.24, 0.12, 0.1, _pick(rng, "white", "fabric_accent")),
    "scale": lambda rng: [(None, box(0, 0, 0.025, 0.32, 0.32, 0.05), _pick(rng, "white", "glass", "black"))],
    "trash_can": lambda rng: [(None, cyl(0, 0, 0.25, float(rng.uniform(0.13, 0.18)), 0.5), _pick(rng, "metal", "white", "black"))],
    # kitchen and bar
    "microwave": lambda rng: appliance(0.5, 0.38, 0.3, slot=_pick(rng, "metal", "white", "black"), z_face=0.15),
    "dishwasher": lambda rng: appliance(0.6, 0.6, 0.86, slot=_pick(rng, "metal", "white"), face="metal", z_face=0.78),
    "oven": lambda rng: appliance(0.7, 0.62, 1.6, slot="cabinet", face="black", z_face=1.0) + [(None, box(0, 0.31, 0.5, 0.6, 0.01, 0.3), "black")],
    "range_hood": lambda rng: [(None, box(0, 0.25, 0.06, 0.76, 0.5, 0.12), "metal"), (None, box(0, 0.12, 0.45, 0.3, 0.24, 0.7), "metal")],
    "coffee_maker": lambda rng: small(0.2, 0.25, 0.35, _pick(rng, "black", "metal"), top="glass"),
    "toaster": lambda rng: small(0.28, 0.16, 0.19, _pick(rng, "metal", "white")),
    "kettle": lambda rng: [(None, cyl(0, 0, 0.1, 0.09, 0.2, sections=14), _pick(rng, "metal", "white", "black")), (None, box(0, -0.1, 0.14, 0.03, 0.04, 0.12), "black")],
    "freezer": lambda rng: appliance(*_jit(rng, 1.1, 0.7), 0.85, slot="white", face="metal", z_face=0.78),
    "mini_fridge": lambda rng: appliance(0.5, 0.5, 0.85, slot=_pick(rng, "black", "metal"), face="glass", z_face=0.45),
    "wine_cabinet": lambda rng: glass_cabinet(*_jit(rng, 0.6, 0.55), 1.75, frame="black", base=0.15),
    "wine_rack": wine_rack,
    "bar_cabinet": lambda rng: cabinet(*_jit(rng, 1.2, 0.5), 1.1, body="wood_dark", front="wood") + [(None, cyl(x, 0, 1.2, 0.04, 0.2), "glass") for x in (-0.3, 0.0, 0.3)],
    "wet_bar": wet_bar,
    # utility
    "water_heater": water_heater,
    "furnace": lambda rng: appliance(*_jit(rng, 0.7, 0.75, 1.5), slot="metal", face="white", z_face=0.4) + [(None, box(0, -0.1, 1.7, 0.35, 0.35, 0.4), "metal")],
    "boiler": lambda rng: appliance(0.6, 0.45, 0.85, slot="white", face="black", z_face=0.7),
    "breaker_box": lambda rng: panel(0.4, 0.6, face="metal", frame="white", depth=0.1),
    "radiator": lambda rng: [(None, box(x, 0.07, 0.3, 0.04, 0.1, 0.6), "white") for x in np.arange(-0.5, 0.52, 0.08)] + [(None, box(0, 0.07, 0.04, 1.05, 0.06, 0.03), "white")],
    "heater": lambda rng: appliance(0.5, 0.22, 0.6, slot="white", face="black", z_face=0.45),
    "fan": lambda rng: [(None, cyl(0, 0, 0.02, 0.18, 0.04), "white"), (None, cyl(0, 0, 0.55, 0.02, 1.0, sections=6), "metal"),
                        (None, cyl(0, 0.05, 1.1, 0.22, 0.1, axis="y", sections=16), "white")],
    "air_conditioner": lambda rng: [(None, box(0, 0.11, 0.15, 0.9, 0.22, 0.3), "white"), (None, box(0, 0.225, 0.05, 0.75, 0.01, 0.05), "black")],
    "workbench": lambda rng: table_shape(*_jit(rng, 1.6, 0.7, 0.9), top="wood", leg="metal") + [(None, box(0, 0, 0.2, 1.5, 0.6, 0.03), "wood"),
                                                                                               (None, box(0, -0.34, 1.3, 1.6, 0.03, 0.8), "wood_dark")],
    "toolbox": lambda rng: [(None, box(0, 0, 0.1, 0.5, 0.22, 0.2), _pick(rng, "fabric_accent", "black")), (None, box(0, 0, 0.23, 0.2, 0.03, 0.06), "black")],
    "ironing_board": ironing_board,
    "sewing_machine": lambda rng: table_shape(1.0, 0.55, 0.74, top="wood") + [(None, box(0, 0, 0.84, 0.4, 0.2, 0.2), "white"), (None, box(0.15, 0, 0.98, 0.1, 0.2, 0.1), "white")],
    "vacuum_cleaner": vacuum_cleaner,
    "bucket": lambda rng: [(None, cyl(0, 0, 0.15, 0.14, 0.3), _pick(rng, "fabric_accent", "metal", "white"))],
    "broom": lambda rng: [(None, box(0, 0, 0.05, 0.45, 0.08, 0.1), "black"), (None, cyl(0, 0, 0.7, 0.015, 1.3, sections=6), "wood")],
    "bicycle": bicycle,
    "cart": lambda rng: open_shelves(rng, *_jit(rng, 0.7, 0.45), 0.9, 3, frame="metal", items=("white", "terracotta", "black")),
    "umbrella": umbrella_stand,
}
BUILDERS.update(MATTERPORT_BUILDERS)

def footprint(parts: list[Part]) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) corners of the parts' bounding box in the object frame."""
    lo = np.min([m.bounds[0] for _, m, _ in parts], axis=0)
    hi = np.max([m.bounds[1] for _, m, _ in parts], axis=0)
    return lo, hi
