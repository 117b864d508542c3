"""REVERIE's object boxes and Matterport's ``category_mapping.tsv``, as the twin source reads them.

Boxes come in two layouts, both read here:

- the REVERIE repository's ``BBox/<scan>_<viewpoint>.json``, one file per viewpoint:
  ``{viewpoint: {objId: {"name", "visible_pos", "bbox2d"}}}``;
- one file per scan, ``<scan>.json``: ``{viewpoint: {objId: {...}}}`` (the repackaging in
  ``../shared/data/reverie/bbox_by_scan/``).

``visible_pos`` lists view indices 0-35 (R2R's: ``12 * row + k``, rows at elevation -30/0/+30
degrees, heading ``30 k`` degrees), ``bbox2d`` one ``[x, y, w, h]`` box in pixels of the 640x480
view per entry of ``visible_pos``. Names use ``#`` for spaces (``bath#cabinet``).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from schemas.errors import DataError, read_json

VIEW_W, VIEW_H = 640, 480
VIEW_VFOV_DEG = 60.0


@dataclass(frozen=True)
class Sighting:
    """One object seen from one viewpoint: its boxes in the views that show it."""

    viewpoint: str
    views: tuple[int, ...]
    boxes: tuple[tuple[float, float, float, float], ...]  # (x, y, w, h) per view


@dataclass
class ReverieObject:
    obj_id: str
    name: str  # as REVERIE writes it, '#' turned to ' '
    sightings: list[Sighting]


def _objects_of(raw: object, file: Path, only_vp: str | None, out: dict[str, ReverieObject]) -> None:
    if not isinstance(raw, dict):
        raise DataError(file, "-", None, f"expected an object of viewpoints, got {type(raw).__name__}")
    for vp, objs in raw.items():
        if only_vp is not None and vp != only_vp:
            raise DataError(file, vp, None, f"a file named for viewpoint {only_vp} holds viewpoint {vp}")
        if not isinstance(objs, dict):
            raise DataError(file, vp, None, "expected an object of objIds")
        for obj_id, rec in objs.items():
            where = f"{vp}/{obj_id}"
            if not isinstance(rec, dict):
                raise DataError(file, where, None, "expected an object with name, visible_pos, bbox2d")
            for key in ("name", "visible_pos", "bbox2d"):
                if key not in rec:
                    raise DataError(file, where, key, "missing field")
            name, views, boxes = rec["name"], rec["visible_pos"], rec["bbox2d"]
            if not isinstance(name, str) or not name.strip():
                raise DataError(file, where, "name", "expected a non-empty string")
            if not isinstance(views, list) or not all(isinstance(v, int) and 0 <= v < 36 for v in views):
                raise DataError(file, where, "visible_pos", "expected a list of view indices 0-35")
            if not isinstance(boxes, list) or len(boxes) != len(views):
                raise DataError(file, where, "bbox2d", f"expected {len(views)} boxes, one per visible_pos entry")
            for k, b in enumerate(boxes):
                if not (isinstance(b, list) and len(b) == 4 and all(isinstance(x, (int, float)) for x in b)
                        and b[2] >= 0 and b[3] >= 0):
                    raise DataError(file, where, f"bbox2d[{k}]", "expected [x, y, w, h] with w, h >= 0")
            obj = out.setdefault(str(obj_id), ReverieObject(str(obj_id), name.replace("#", " ").strip(), []))
            obj.sightings.append(Sighting(vp, tuple(views), tuple(tuple(float(x) for x in b) for b in boxes)))


def load_scan_boxes(folder: str | Path, scan: str) -> tuple[dict[str, ReverieObject], list[Path]]:
    """(objId -> object with every sighting, the files read) of one scan, from either layout:
    ``<folder>/<scan>.json`` if present, else ``<folder>/<scan>_<viewpoint>.json`` files (the
    REVERIE repository's ``BBox/``). A scan with neither has no objects."""
    folder = Path(folder)
    out: dict[str, ReverieObject] = {}
    one = folder / f"{scan}.json"
    if one.is_file():
        _objects_of(read_json(one), one, None, out)
        return out, [one]
    files = sorted(folder.glob(f"{scan}_*.json"))
    for f in files:
        _objects_of(read_json(f), f, f.stem[len(scan) + 1:], out)
    return out, files


def load_category_mapping(path: str | Path) -> dict[str, tuple[str, int]]:
    """Raw label (lower case, '#' as a space) -> (mpcat40 name, mpcat40 index), from Matterport's
    ``category_mapping.tsv`` (columns ``raw_category``, ``mpcat40``, ``mpcat40index``)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "-", None, "missing category mapping file (world.category_mapping)")
    out: dict[str, tuple[str, int]] = {}
    with path.open(encoding="utf-8", newline="") as f:
        reader = csv.DictReader(f, delimiter="\t")
        for key in ("raw_category", "mpcat40", "mpcat40index"):
            if key not in (reader.fieldnames or []):
                raise DataError(path, "header", key, "missing column")
        for i, row in enumerate(reader, start=2):
            raw = (row["raw_category"] or "").replace("#", " ").strip().lower()
            try:
                index = int(row["mpcat40index"])
            except (TypeError, ValueError):
                raise DataError(path, f"line {i}", "mpcat40index", f"not an integer: {row['mpcat40index']!r}") from None
            if raw:
                out[raw] = (row["mpcat40"].strip(), index)
    return out
