"""Matterport3D ``house_segmentations/<scan>.house``: a house's levels, regions, objects and panoramas.

An ASCII file, one record a line, fields separated by white space (Matterport's
``data_organization.md``; the reference reader is ``MPHouse::ReadAsciiFile`` of its mpview
tool). The first line is ``ASCII 1.1``, then one header line ``H`` whose counts say how many
records of each kind follow, in this order:

    H name label #images #panoramas #vertices #surfaces #segments #objects #categories #regions #portals #levels 0x5 bbox(6) 0x5
    L level_index #regions label  position(3)  bbox(6)  0x5
    R region_index level_index 0 0 label  position(3)  bbox(6)  height  0x4
    P portal_index region0_index region1_index label  corner0(3)  corner1(3)  0x4
    S surface_index region_index 0 label  position(3)  normal(3)  bbox(6)  0x5
    V vertex_index surface_index label  position(3)  normal(3)  0x3
    P name panorama_index region_index 0  position(3)  0x5
    I image_index panorama_index name camera_index yaw_index  extrinsics(16)  intrinsics(9)  width height  position(3)  0x5
    C category_index label_id label_name mpcat40_id mpcat40_name  0x5
    O object_index region_index category_index  centre(3)  axis0(3)  axis1(3)  radii(3)  0x8
    E segment_index object_index id area  position(3)  bbox(6)  0x5

Indices count from 0 in the order of their kind; references (a region's level, an object's region
and category, ...) are such indices, -1 for none. ``label`` is ``-`` when there is none; category
names write spaces as ``#``. A region's floor outline is the polygon of the vertices of its
surfaces; an object's box is centred at ``centre`` with half-extents ``radii`` along ``axis0``,
``axis1`` and their cross product. Coordinates are in metres, z up, in the same world frame as the
connectivity poses.

A bad line raises ``DataError(file, "line N", field, message)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from schemas.errors import DataError

VERSION = "1.1"
# Region labels and the room type each names (data_organization.md's list, in the words our
# procedural rooms use where the two share a room type).
REGION_TYPES: dict[str, str] = {
    "a": "bathroom", "b": "bedroom", "c": "closet", "d": "dining room", "e": "entryway", "f": "family room",
    "g": "garage", "h": "hallway", "i": "library", "j": "laundry room", "k": "kitchen", "l": "living room",
    "m": "meeting room", "n": "lounge", "o": "office", "p": "porch", "r": "rec room", "s": "stairs",
    "t": "toilet", "u": "utility room", "v": "tv room", "w": "gym", "x": "outdoor", "y": "balcony",
    "z": "other room", "B": "bar", "C": "classroom", "D": "dining booth", "S": "spa", "Z": "junk",
    "-": "unlabeled",
}
Vec3 = tuple[float, float, float]
Box = tuple[float, float, float, float, float, float]  # xlo, ylo, zlo, xhi, yhi, zhi


@dataclass(frozen=True)
class Level:
    index: int
    n_regions: int
    label: str
    position: Vec3
    bbox: Box


@dataclass(frozen=True)
class Region:
    index: int
    level: int
    label: str
    position: Vec3
    bbox: Box
    height: float


@dataclass(frozen=True)
class Portal:
    index: int
    region0: int
    region1: int
    label: str
    corner0: Vec3
    corner1: Vec3


@dataclass(frozen=True)
class Surface:
    index: int
    region: int
    label: str
    position: Vec3
    normal: Vec3
    bbox: Box


@dataclass(frozen=True)
class Vertex:
    index: int
    surface: int
    label: str
    position: Vec3
    normal: Vec3


@dataclass(frozen=True)
class Panorama:
    name: str
    index: int
    region: int
    position: Vec3


@dataclass(frozen=True)
class Image:
    index: int
    panorama: int
    name: str
    camera: int
    yaw: int
    extrinsics: tuple[float, ...]  # 16, row-major
    intrinsics: tuple[float, ...]  # 9, row-major
    width: int
    height: int
    position: Vec3


@dataclass(frozen=True)
class Category:
    index: int
    label_id: int
    label_name: str  # spaces restored from '#'
    mpcat40_id: int
    mpcat40_name: str


@dataclass(frozen=True)
class Object:
    index: int
    region: int
    category: int
    centre: Vec3
    axis0: Vec3
    axis1: Vec3
    radii: Vec3


@dataclass(frozen=True)
class Segment:
    index: int
    object: int
    id: int
    area: float
    position: Vec3
    bbox: Box


@dataclass
class HouseSegmentation:
    """Every record of one ``.house`` file, each kind in file order."""

    name: str
    label: str
    bbox: Box
    levels: list[Level] = field(default_factory=list)
    regions: list[Region] = field(default_factory=list)
    portals: list[Portal] = field(default_factory=list)
    surfaces: list[Surface] = field(default_factory=list)
    vertices: list[Vertex] = field(default_factory=list)
    panoramas: list[Panorama] = field(default_factory=list)
    images: list[Image] = field(default_factory=list)
    categories: list[Category] = field(default_factory=list)
    objects: list[Object] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)

    def region_outline(self, region: int) -> list[tuple[float, float]]:
        """The (x, y) floor outline of a region: the vertices of its first surface that has three."""
        by_surface: dict[int, list[tuple[float, float]]] = {}
        for v in self.vertices:
            by_surface.setdefault(v.surface, []).append((v.position[0], v.position[1]))
        for s in self.surfaces:
            if s.region == region and len(by_surface.get(s.index, [])) >= 3:
                return by_surface[s.index]
        return []

    def panorama_regions(self) -> dict[str, int]:
        """Panorama name (the connectivity ``image_id``) -> its region index (-1: none)."""
        return {p.name: p.region for p in self.panoramas}


# ---------------------------------------------------------------- the line layouts

# Per record kind: its fields as (name, kind, count); kinds: "i" int, "f" float, "s" string,
# "0" an ignored value (written as 0). Field names are those of the dataclasses above.
Layout = tuple[tuple[str, str, int], ...]
HEADER: Layout = (("name", "s", 1), ("label", "s", 1),
                  ("n_images", "i", 1), ("n_panoramas", "i", 1), ("n_vertices", "i", 1), ("n_surfaces", "i", 1),
                  ("n_segments", "i", 1), ("n_objects", "i", 1), ("n_categories", "i", 1), ("n_regions", "i", 1),
                  ("n_portals", "i", 1), ("n_levels", "i", 1), ("-", "0", 5), ("bbox", "f", 6), ("-", "0", 5))
LAYOUTS: dict[type, tuple[str, Layout]] = {
    Level: ("L", (("index", "i", 1), ("n_regions", "i", 1), ("label", "s", 1), ("position", "f", 3),
                  ("bbox", "f", 6), ("-", "0", 5))),
    Region: ("R", (("index", "i", 1), ("level", "i", 1), ("-", "0", 2), ("label", "s", 1), ("position", "f", 3),
                   ("bbox", "f", 6), ("height", "f", 1), ("-", "0", 4))),
    Portal: ("P", (("index", "i", 1), ("region0", "i", 1), ("region1", "i", 1), ("label", "s", 1),
                   ("corner0", "f", 3), ("corner1", "f", 3), ("-", "0", 4))),
    Surface: ("S", (("index", "i", 1), ("region", "i", 1), ("-", "0", 1), ("label", "s", 1), ("position", "f", 3),
                    ("normal", "f", 3), ("bbox", "f", 6), ("-", "0", 5))),
    Vertex: ("V", (("index", "i", 1), ("surface", "i", 1), ("label", "s", 1), ("position", "f", 3),
                   ("normal", "f", 3), ("-", "0", 3))),
    Panorama: ("P", (("name", "s", 1), ("index", "i", 1), ("region", "i", 1), ("-", "0", 1), ("position", "f", 3),
                     ("-", "0", 5))),
    Image: ("I", (("index", "i", 1), ("panorama", "i", 1), ("name", "s", 1), ("camera", "i", 1), ("yaw", "i", 1),
                  ("extrinsics", "f", 16), ("intrinsics", "f", 9), ("width", "i", 1), ("height", "i", 1),
                  ("position", "f", 3), ("-", "0", 5))),
    Category: ("C", (("index", "i", 1), ("label_id", "i", 1), ("label_name", "s", 1), ("mpcat40_id", "i", 1),
                     ("mpcat40_name", "s", 1), ("-", "0", 5))),
    Object: ("O", (("index", "i", 1), ("region", "i", 1), ("category", "i", 1), ("centre", "f", 3),
                   ("axis0", "f", 3), ("axis1", "f", 3), ("radii", "f", 3), ("-", "0", 8))),
    Segment: ("E", (("index", "i", 1), ("object", "i", 1), ("id", "i", 1), ("area", "f", 1), ("position", "f", 3),
                    ("bbox", "f", 6), ("-", "0", 5))),
}
# File order of the record kinds, with the header count and HouseSegmentation list of each.
SECTIONS: tuple[tuple[type, str, str], ...] = (
    (Level, "n_levels", "levels"), (Region, "n_regions", "regions"), (Portal, "n_portals", "portals"),
    (Surface, "n_surfaces", "surfaces"), (Vertex, "n_vertices", "vertices"), (Panorama, "n_panoramas", "panoramas"),
    (Image, "n_images", "images"), (Category, "n_categories", "categories"), (Object, "n_objects", "objects"),
    (Segment, "n_segments", "segments"),
)
# (kind, field) -> the list it indexes (-1 allowed: none).
REFERENCES: dict[tuple[type, str], str] = {
    (Region, "level"): "levels", (Portal, "region0"): "regions", (Portal, "region1"): "regions",
    (Surface, "region"): "regions", (Vertex, "surface"): "surfaces", (Panorama, "region"): "regions",
    (Image, "panorama"): "panoramas", (Object, "region"): "regions", (Object, "category"): "categories",
    (Segment, "object"): "objects",
}


def _width(layout: Layout) -> int:
    return 1 + sum(n for _, _, n in layout)


def _parse_fields(tokens: list[str], layout: Layout, path: Path, where: str) -> dict:
    out: dict = {}
    k = 1
    for name, kind, n in layout:
        raw = tokens[k:k + n]
        k += n
        if kind == "0":
            continue
        values = []
        for tok in raw:
            try:
                values.append(int(tok) if kind == "i" else float(tok) if kind == "f" else tok)
            except ValueError:
                raise DataError(path, where, name, f"{tok!r} is not {'an integer' if kind == 'i' else 'a number'}") from None
        if kind == "f" and not all(math.isfinite(v) for v in values):
            raise DataError(path, where, name, "has a NaN or infinite value")
        out[name] = values[0] if n == 1 else tuple(values)
    return out


def parse_house(text: str, path: str | Path = "<house>") -> HouseSegmentation:
    """Every record of a ``.house`` file's text, checked: counts, order, indices and references."""
    path = Path(path)
    lines = [(n, line.split()) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not lines or lines[0][1][:1] != ["ASCII"]:
        raise DataError(path, "line 1", None, "not a Matterport3D .house file (it must start with 'ASCII 1.1')")
    n, first = lines[0]
    if first != ["ASCII", VERSION]:
        raise DataError(path, f"line {n}", "version", f"version {' '.join(first[1:]) or '(none)'}; "
                        f"Matterport3D's files are ASCII {VERSION}")
    if len(lines) < 2 or lines[1][1][0] != "H":
        raise DataError(path, f"line {lines[1][0] if len(lines) > 1 else 2}", None, "expected the header line 'H ...'")
    n, tokens = lines[1]
    if len(tokens) != _width(HEADER):
        raise DataError(path, f"line {n}", None, f"header has {len(tokens)} fields, expected {_width(HEADER)}")
    head = _parse_fields(tokens, HEADER, path, f"line {n}")
    for key, value in head.items():
        if key.startswith("n_") and value < 0:
            raise DataError(path, f"line {n}", key, "is negative")
    house = HouseSegmentation(name=head["name"], label=head["label"], bbox=head["bbox"])
    cursor = 2
    for kind, count_key, attr in SECTIONS:
        tag, layout = LAYOUTS[kind]
        records = getattr(house, attr)
        for i in range(head[count_key]):
            if cursor >= len(lines):
                raise DataError(path, f"line {lines[-1][0] + 1}", None,
                                f"file ends after {i} of the {head[count_key]} {attr} the header announces")
            n, tokens = lines[cursor]
            cursor += 1
            where = f"line {n}"
            if tokens[0] != tag:
                raise DataError(path, where, None, f"expected {attr} record {i} ('{tag} ...'), found {tokens[0]!r}")
            if len(tokens) != _width(layout):
                raise DataError(path, where, None, f"'{tag}' line has {len(tokens)} fields, expected {_width(layout)}")
            values = _parse_fields(tokens, layout, path, where)
            if values["index"] != i:
                raise DataError(path, where, "index", f"is {values['index']}, but this is {attr} record {i}")
            if kind is Category:
                values["label_name"] = values["label_name"].replace("#", " ")
                values["mpcat40_name"] = values["mpcat40_name"].replace("#", " ")
            if kind is Region and values["label"] not in REGION_TYPES:
                raise DataError(path, where, "label", f"unknown region label {values['label']!r} "
                                f"(Matterport3D's are {' '.join(REGION_TYPES)})")
            records.append(kind(**values))
    if cursor < len(lines):
        n, tokens = lines[cursor]
        raise DataError(path, f"line {n}", None, f"unexpected '{tokens[0]}' line after the records the header announces")
    _check_references(house, path, lines)
    return house


def _check_references(house: HouseSegmentation, path: Path, lines: list) -> None:
    line_of = iter(n for n, _ in lines[2:])
    for kind, _, attr in SECTIONS:
        for rec in getattr(house, attr):
            n = next(line_of)
            for (k, name), target in REFERENCES.items():
                if k is kind:
                    ref = getattr(rec, name)
                    if not -1 <= ref < len(getattr(house, target)):
                        raise DataError(path, f"line {n}", name, f"{ref} is not one of the {len(getattr(house, target))} {target}")


def load_house(path: str | Path) -> HouseSegmentation:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataError(path, "-", None, f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise DataError(path, "-", None, "not a text file") from None
    return parse_house(text, path)


# ---------------------------------------------------------------- writing


def _token(value, kind: str) -> str:
    if kind == "f":
        return repr(float(value))  # shortest text that reads back to the same float
    return str(value)


def _line(tag: str, layout: Layout, rec) -> str:
    parts = [tag]
    for name, kind, n in layout:
        if kind == "0":
            parts += ["0"] * n
            continue
        value = rec[name] if isinstance(rec, dict) else getattr(rec, name)
        if kind == "s":
            value = str(value).replace(" ", "#") or "-"
        parts += [_token(v, kind) for v in (value if n > 1 else [value])]
    return " ".join(parts)


def dump_house(house: HouseSegmentation) -> str:
    """The text of a ``.house`` file; ``parse_house(dump_house(h))`` gives ``h`` back."""
    head = {"name": house.name, "label": house.label, "bbox": house.bbox}
    for _, count_key, attr in SECTIONS:
        head[count_key] = len(getattr(house, attr))
    out = [f"ASCII {VERSION}", _line("H", HEADER, head)]
    for kind, _, attr in SECTIONS:
        tag, layout = LAYOUTS[kind]
        out += [_line(tag, layout, rec) for rec in getattr(house, attr)]
    return "\n".join(out) + "\n"

