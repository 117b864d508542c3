"""Ground-truth swaps: house A's geometry rendered with the materials of house B.

A procedural house is a function of its seed (``houses/<scan>.json`` records ``seed`` and
``source``) and of the world settings of the run (``manifest.json``): ``procedural_house`` gives
its geometry, materials and lights, and with the same generator its viewpoints,
down to their ids, which are checked against the record, so the rebuild is known to be the
house the world stage rendered.

The dreamer dresses a whole panorama of A with the texture code of one view of B (Algorithm 1
picks that view per room of A). Its right answer is the same panorama rendered with every wall,
floor and ceiling of A taking the wall, floor and ceiling materials of the room of B that view
stands in, and every object the material B's house gives its slot ("obj-wood", "obj-fabric",
...). Geometry, lights and camera stay A's, so depth and semantics are A's exactly; texture
coordinates are rescaled to B's tile sizes, so B's planks keep their width in metres.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.errors import DataError, read_json
from schemas.layout import Dataset
from stages.world.catalog import MPCAT40_INDEX
from stages.world.house import House, generate_house
from stages.world.materials import MaterialBank
from stages.world.levels import procedural_house
from stages.world.navgraph import NavGraph
from stages.world.render import Frame, Renderer

SURFACES = {MPCAT40_INDEX["floor"]: "floor", MPCAT40_INDEX["wall"]: "wall", MPCAT40_INDEX["ceiling"]: "ceiling"}
"""Class of a wall, floor or ceiling triangle (instance 0) -> its key in ``House.room_materials``."""
STRUCTURE = {**SURFACES, MPCAT40_INDEX["stairs"]: "floor", MPCAT40_INDEX["railing"]: "wall"}
"""Every structural class -> the room material it takes in a swap: a stair hall's treads take the
floor's (the world stage makes them of a floor material), its railings the wall's."""
GRAPH_SETTINGS = ("viewpoint_spacing", "max_edge_length", "prune_beta")


@dataclass
class RebuiltHouse:
    scan: str
    house: House
    positions: dict[str, np.ndarray]
    """Camera position of every viewpoint, exactly as the world stage rendered it."""
    rooms: dict[str, int]
    """The house room each viewpoint stands in."""
    size: tuple[int, int]
    """(H, W) of the house's panoramas."""


def world_settings(ds: Dataset) -> dict:
    """The world section of the run's resolved config, which the rebuild needs besides the seed."""
    path = ds.manifest_path
    if not path.is_file():
        raise DataError(path, "-", None, "ground-truth swaps rebuild houses with the run's world settings; manifest.json is missing")
    world = read_json(path).get("config", {}).get("world")
    missing = [k for k in ("min_rooms", "max_rooms", *GRAPH_SETTINGS) if not isinstance(world, dict) or k not in world]
    if missing:
        raise DataError(path, "config.world", missing[0], "missing (needed to rebuild procedural houses)")
    return world


def is_procedural(ds: Dataset, scan: str) -> bool:
    return ds.house(scan).source == "procedural"


def rebuild_procedural(ds: Dataset, scan: str, world: dict, threads: int = 0,
                       with_graph: bool = True) -> tuple[House, NavGraph | None]:
    """(House, NavGraph or None) of procedural house ``scan``, regenerated from its seed and the
    run's world settings as the world stage made it (``stages.world.levels.procedural_house``); a
    rebuild whose viewpoints differ from the record stops. Without ``with_graph`` a one-level
    house is drawn alone: its graph comes after it from the same generator, so it need not be built."""
    record = ds.house(scan)
    path = ds.house_path(scan)
    if record.source != "procedural":
        raise DataError(path, scan, "source", f"{record.source!r} houses cannot be rebuilt (only procedural ones)")
    rng = np.random.default_rng(record.seed)
    if not with_graph and int(world.get("max_levels", 1)) <= 1:
        return generate_house(rng, int(world["min_rooms"]), int(world["max_rooms"]), outdoor=bool(world.get("outdoor", False)),
                              raised=float(world.get("raised_rooms", 0.0) or 0.0)), None
    house, _, graph = procedural_house(rng, world, threads=threads)
    if graph.ids != [vp.id for vp in record.viewpoints]:
        raise DataError(path, scan, "seed", "the house rebuilt from its seed and the run's world settings has other "
                        "viewpoints than the record (was it made by another version of the world stage?)")
    return house, graph if with_graph else None


def rebuild_house(ds: Dataset, scan: str, world: dict, threads: int = 0) -> RebuiltHouse:
    """House ``scan`` and its viewpoints from its seed (``rebuild_procedural``)."""
    record = ds.house(scan)
    house, graph = rebuild_procedural(ds, scan, world, threads)
    return RebuiltHouse(scan, house, {vp: graph.positions[i] for i, vp in enumerate(graph.ids)},
                        dict(zip(graph.ids, graph.rooms)), (record.pano.height, record.pano.width))


def swapped_house(a: House, b: House, b_room: int) -> House:
    """A's geometry and lights with room ``b_room`` of B's surface materials and B's object materials."""
    bank = MaterialBank()
    for mat in [*a.bank.materials, *b.bank.materials]:
        bank.materials.append(mat)  # by position: A's indices stay, B's are offset
    offset = len(a.bank.materials)
    soup = a.soup
    new = soup.material.copy()
    structural = soup.inst == 0
    for cls, key in STRUCTURE.items():
        new[structural & (soup.sem == cls)] = offset + b.room_materials[b_room][key]
    unknown = structural & ~np.isin(soup.sem, list(STRUCTURE))
    if unknown.any():
        raise ValueError(f"structural triangles of class {sorted(set(soup.sem[unknown].tolist()))} have no room material")
    for m in np.unique(soup.material[~structural]):
        sel = ~structural & (soup.material == m)
        new[sel] = offset + b.bank.index(a.bank.materials[int(m)].name)
    tile = np.array([mat.tile_m for mat in bank.materials], np.float32)
    # UVs are world metres / tile size: rescale to the new material's tile so its scale is B's.
    uvs = soup.uvs * (tile[soup.material] / tile[new])[:, None, None]
    return dataclasses.replace(a, bank=bank, soup=dataclasses.replace(soup, material=new.astype(np.int32), uvs=uvs))


class GroundTruth:
    """Renders ground-truth swaps of one dataset's procedural houses (rebuilt once each)."""

    def __init__(self, root: Path, threads: int = 0):
        self.ds = Dataset(root)
        self.threads = threads
        self._world: dict | None = None
        self._houses: dict[str, RebuiltHouse] = {}

    def house(self, scan: str) -> RebuiltHouse:
        if scan not in self._houses:
            if self._world is None:
                self._world = world_settings(self.ds)
            self._houses[scan] = rebuild_house(self.ds, scan, self._world, self.threads)
        return self._houses[scan]

    def available(self, scans) -> str | None:
        """None when every scan can be rebuilt, else why not (a sentence)."""
        if not self.ds.manifest_path.is_file():
            return "the dataset has no manifest.json with the world settings"
        other = [s for s in scans if not is_procedural(self.ds, s)]
        return f"{other[0]} is not a procedural house" if other else None

    def swaps(self, scan_a: str, scan_b: str, texture_source: dict[str, str]) -> dict[str, Frame]:
        """{viewpoint of A: A's panorama with the materials of the room of B its source view is in}
        at A's panorama size."""
        a, b = self.house(scan_a), self.house(scan_b)
        by_room: dict[int, list[str]] = {}
        for vp_a, vp_b in texture_source.items():
            room = b.rooms.get(vp_b)
            if room is None or room < 0:
                raise DataError(self.ds.house_path(scan_b), vp_b, "room", "the texture source stands in no room of B")
            by_room.setdefault(room, []).append(vp_a)
        h, w = a.size
        out = {}
        for room, vps in sorted(by_room.items()):
            renderer = Renderer(swapped_house(a.house, b.house, room), nthreads=self.threads)
            for vp in vps:
                out[vp] = renderer.pano(a.positions[vp], w, h)
        return out
