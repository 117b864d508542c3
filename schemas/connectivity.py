"""Matterport3D connectivity files: ``connectivity/<scan>_connectivity.json``.

A JSON list, one entry per viewpoint. ``visible`` and ``unobstructed`` are indexed by position
in the same list; ``pose`` is a row-major 4x4 camera-to-world matrix (z up, metres).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from itertools import chain
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

from schemas.errors import DataError, from_validation_error, read_json
from schemas.ids import check_plain_id, is_plain_id

SUFFIX = "_connectivity.json"

# EnvDrop, Recurrent-VLN-BERT, HAMT and DUET compute their angle features by opening this one
# Matterport3D viewpoint before anything else, so the export writes a one-viewpoint graph of it
# (stages/export/trainer_files.py). It is no house of the dataset: ``dataset_scans`` leaves it out.
PROBE_SCAN = "ZMojNkEp431"
PROBE_VIEWPOINT = "2f4d90acd4024c269fb0efe49a8ac540"


def is_probe_graph(path: Path) -> bool:
    """Whether ``path`` is the export's one-viewpoint probe graph (a real ZMojNkEp431 is not)."""
    path = Path(path)
    if path.name != f"{PROBE_SCAN}{SUFFIX}" or not path.is_file():
        return False
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(raw, list) and len(raw) == 1 and isinstance(raw[0], dict) \
        and raw[0].get("image_id") == PROBE_VIEWPOINT


def dataset_scans(connectivity_dir: Path) -> list[str]:
    """The scans of a connectivity folder, sorted, without the export's probe graph."""
    paths = sorted(Path(connectivity_dir).glob(f"*{SUFFIX}"))
    return [p.name[: -len(SUFFIX)] for p in paths if not is_probe_graph(p)]


class ConnectivityEntry(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)  # real files may carry extra keys; we keep them

    image_id: str
    pose: list[float]
    included: bool
    visible: list[bool]
    unobstructed: list[bool]
    height: float

    @field_validator("image_id")
    @classmethod
    def _plain_id(cls, v: str) -> str:
        return check_plain_id(v, "image_id")

    @field_validator("pose")
    @classmethod
    def _pose(cls, v: list[float]) -> list[float]:
        if len(v) != 16:
            raise ValueError(f"pose has {len(v)} numbers, expected 16")
        if not all(math.isfinite(x) for x in v):
            raise ValueError("pose has a NaN or infinite value")
        # The rotation block is checked for the whole file at once (check_rotations): per entry,
        # numpy's overhead made it most of the time of reading the 90 Matterport3D graphs.
        return v

    @field_validator("height")
    @classmethod
    def _height(cls, v: float) -> float:
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"height {v} is not a positive finite number (the camera's height above the floor)")
        return v

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.pose[3], self.pose[7], self.pose[11])


def scan_from_path(path: Path) -> str:
    name = Path(path).name
    if not name.endswith(SUFFIX):
        raise DataError(path, "-", None, f"file name must end with {SUFFIX}")
    scan = name[: -len(SUFFIX)]
    try:
        return check_plain_id(scan, "scan id")
    except ValueError as exc:
        raise DataError(path, "-", "scan", str(exc)) from None


_FIELDS = ("image_id", "pose", "included", "visible", "unobstructed", "height")


@dataclass
class ConnectivityArrays:
    """A validated connectivity file as columns: N viewpoints, included or not, in file order.
    ``visible`` is validated but not kept: nothing reads it as an array."""

    ids: list[str]
    pose: np.ndarray  # (N, 16) row-major camera-to-world
    included: np.ndarray  # (N,) bool
    unobstructed: np.ndarray  # (N, N) bool, symmetric
    height: np.ndarray  # (N,)

    @property
    def positions(self) -> np.ndarray:
        return self.pose[:, [3, 7, 11]]


def validate_arrays(raw: object, path: Path) -> ConnectivityArrays:
    """Every check of the file, made on whole columns at once; a file that fails one is read
    again record by record, so that the error names the record and the field. (Validating the
    90 Matterport3D graphs' 10K viewpoints one model at a time was most of what
    ``envdream partition`` cost.)"""
    if not isinstance(raw, list) or not raw:
        raise DataError(path, "-", None, "expected a non-empty JSON list of viewpoints")
    arrays = _columns(raw)
    if arrays is None:
        arrays = _arrays_of(_validate_each(raw, path))
    if len(set(arrays.ids)) != len(arrays.ids):
        seen: dict[str, int] = {}
        for i, x in enumerate(arrays.ids):
            if x in seen:
                raise DataError(path, i, "image_id", f"duplicate image_id {x!r} (also record {seen[x]})")
            seen[x] = i
    check_rotations(arrays.pose.reshape(-1, 4, 4), path)
    check_unobstructed(arrays.unobstructed, path)
    return arrays


def validate_entries(raw: object, path: Path) -> list[ConnectivityEntry]:
    arrays = validate_arrays(raw, path)
    # Validated: constructed without the model's per-field checks, numbers as floats as it makes them.
    return [ConnectivityEntry.model_construct(**{**rec, "pose": p, "height": h})
            for rec, p, h in zip(raw, arrays.pose.tolist(), arrays.height.tolist())]


def _validate_each(raw: list, path: Path) -> list[ConnectivityEntry]:
    entries = []
    for i, rec in enumerate(raw):
        if not isinstance(rec, dict):
            raise DataError(path, i, None, "entry is not an object")
        try:
            entries.append(ConnectivityEntry.model_validate(rec))
        except ValidationError as exc:
            raise from_validation_error(path, i, exc) from None
    n = len(entries)
    for i, e in enumerate(entries):
        for field in ("visible", "unobstructed"):
            if len(getattr(e, field)) != n:
                raise DataError(path, i, field, f"has {len(getattr(e, field))} values, expected {n}")
    return entries


def _arrays_of(entries: list[ConnectivityEntry]) -> ConnectivityArrays:
    return ConnectivityArrays([e.image_id for e in entries], np.array([e.pose for e in entries], dtype=np.float64),
                              np.array([e.included for e in entries], dtype=bool),
                              np.array([e.unobstructed for e in entries], dtype=bool),
                              np.array([e.height for e in entries], dtype=np.float64))


def _types(values) -> set[type]:
    return set(map(type, values))


_NUMBER = {int, float}  # what the strict model takes for a float (bool is not one)


def _columns(raw: list) -> ConnectivityArrays | None:
    """The file as columns when every record passes the model's checks; None when one does not.

    The type checks map ``type`` over whole columns (C loops): a generator per pose number was
    a fifth of what ``envdream partition`` spent on the 90 Matterport3D graphs.
    """
    n = len(raw)
    if _types(raw) != {dict}:
        return None
    try:
        cols = {f: [r[f] for r in raw] for f in _FIELDS}
    except KeyError:  # a record lacks a field
        return None
    poses = cols["pose"]
    if not (_types(cols["image_id"]) == {str} and _types(cols["included"]) == {bool}
            and _types(cols["height"]) <= _NUMBER
            and _types(poses) == {list} and set(map(len, poses)) == {16}
            and _types(chain.from_iterable(poses)) <= _NUMBER
            and all(_types(cols[f]) == {list} and set(map(len, cols[f])) == {n}
                    for f in ("visible", "unobstructed"))
            and all(map(is_plain_id, cols["image_id"]))):
        return None
    try:
        pose = np.array(poses, dtype=np.float64)
        height = np.array(cols["height"], dtype=np.float64)
    except OverflowError:  # an integer too large for a float
        return None
    unobstructed = np.array(cols["unobstructed"])  # its dtype is bool only if every value is one
    if unobstructed.dtype != bool or _types(chain.from_iterable(cols["visible"])) != {bool} \
            or not np.isfinite(pose).all() or not (np.isfinite(height) & (height > 0)).all():
        return None
    return ConnectivityArrays(cols["image_id"], pose, np.array(cols["included"], dtype=bool), unobstructed, height)


def check_rotations(poses: np.ndarray, path: str | Path) -> None:
    """Every (4, 4) pose's upper-left block must be a rotation. Real files carry rotations
    estimated to about 1e-3; zeros, scaling or a mirror are errors."""
    rot = poses[:, :3, :3]
    err = np.abs(rot @ rot.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((err > 2e-2) | (np.linalg.det(rot) <= 0))
    if len(bad):
        raise DataError(path, int(bad[0]), "pose", "pose rotation block is not a rotation")


def check_unobstructed(unob: np.ndarray, path: str | Path) -> None:
    """An (N, N) boolean matrix must be symmetric and false on the diagonal."""
    if unob.diagonal().any():
        i = int(np.flatnonzero(unob.diagonal())[0])
        raise DataError(path, i, "unobstructed", "a viewpoint is marked unobstructed from itself")
    asym = np.argwhere(unob != unob.T)
    if len(asym):
        i, j = (int(x) for x in asym[0])
        raise DataError(path, i, f"unobstructed[{j}]", f"not symmetric: record {j} disagrees")


def load_connectivity(path: str | Path) -> tuple[str, list[ConnectivityEntry]]:
    """(scan id, validated entries) of one connectivity file."""
    path = Path(path)
    scan = scan_from_path(path)
    return scan, validate_entries(read_json(path), path)


def load_connectivity_arrays(path: str | Path) -> tuple[str, ConnectivityArrays]:
    """(scan id, validated columns) of one connectivity file."""
    path = Path(path)
    scan = scan_from_path(path)
    return scan, validate_arrays(read_json(path), path)


def dump_connectivity(entries: list[ConnectivityEntry]) -> str:
    return json.dumps([e.model_dump(mode="json") for e in entries])
