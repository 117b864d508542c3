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


def footprint(parts: list[Part]) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) corners of the parts' bounding box in the object frame."""
    lo = np.min([m.bounds[0] for _, m, _ in parts], axis=0)
    hi = np.max([m.bounds[1] for _, m, _ in parts], axis=0)
    return lo, hi
