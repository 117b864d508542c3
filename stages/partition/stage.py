"""The partition stage: rooms of a house from the betweenness centrality of its graph.

KED (section 3.4) takes the nodes of highest betweenness as "key nodes" -- the doorways and
corridors every route passes -- and the connected blocks left between them as rooms.
"""
from __future__ import annotations

import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.files import atomic_write_bytes
from pipeline.stage import Stage, TaskContext
from schemas.connectivity import SUFFIX, dataset_scans
from schemas.errors import DataError
from schemas.layout import LAYOUT, Dataset
from schemas.rooms import RoomsFile, dump_rooms, key_node_count
from stages.lib.graphlib import Graph, betweenness_centrality, read_graph

TIE_DECIMALS = 12
"""Betweenness is compared at this many decimals, so that nodes whose values differ only by
float summation order (symmetric houses) are ordered by image_id, not by rounding noise."""


class PartitionConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    key_node_fraction: float = Field(0.1, ge=0.0, le=1.0,
                                     description="Fraction of nodes (rounded up) taken as key nodes.")
    weighted: bool = Field(True, description="Betweenness over metric shortest paths (else hop counts).")


def partition_graph(scan: str, graph: Graph, key_node_fraction: float = 0.1,
                    weighted: bool = True, betweenness: np.ndarray | None = None) -> RoomsFile:
    """Key nodes and rooms of one house; ``betweenness`` may be given if already computed."""
    bc = graph.betweenness(weighted) if betweenness is None else np.asarray(betweenness)
    ids, values = graph.ids, [float(b) for b in bc]
    order = sorted(zip((-round(b, TIE_DECIMALS) for b in values), ids))
    key = [vp for _, vp in order[:key_node_count(key_node_fraction, graph.n)]]
    rest = set(ids) - set(key)
    return RoomsFile(
        scan=scan,
        key_node_fraction=key_node_fraction,
        betweenness=dict(sorted(zip(ids, values))),
        key_nodes=key,
        rooms=graph.subgraph(rest).components(),
    )


def summary(rooms: RoomsFile) -> dict:
    return {"scan": rooms.scan, "nodes": len(rooms.betweenness),
            "key_nodes": len(rooms.key_nodes), "rooms": len(rooms.rooms)}


def house_file(house_dir: Path, scan: str) -> Path | None:
    """``<scan>.house`` in a folder of them, or in a Matterport3D download (either level)."""
    from schemas.mp3d_download import Mp3dDownload

    house_dir = Path(house_dir)
    for path in (house_dir / f"{scan}.house", house_dir / scan / "house_segmentations" / f"{scan}.house",
                 Mp3dDownload(house_dir).house_file(scan)):
        if path.is_file():
            return path
    return None


def region_purity(rooms: RoomsFile, house_path: Path) -> dict:
    """Purity and adjusted Rand index of a partition against the ``.house`` regions of its
    viewpoints (those whose panorama has a region)."""
    from schemas.mp3d_house import load_house
    from stages.lib.clustering import adjusted_rand_index, purity

    region = load_house(house_path).panorama_regions()
    label = {vp: k for k, room in enumerate(rooms.rooms) for vp in room}
    common = [vp for vp in label if region.get(vp, -1) >= 0]
    truth, pred = [region[vp] for vp in common], [label[vp] for vp in common]
    return {"regions": len(set(truth)), "viewpoints_with_region": len(common),
            "purity": purity(truth, pred) if common else None,
            "adjusted_rand_index": adjusted_rand_index(truth, pred) if common else None}


def _partition_files(paths: list[Path], key_node_fraction: float, weighted: bool,
                     threads: int | None) -> list[RoomsFile]:
    houses = [read_graph(p) for p in paths]
    bcs = betweenness_centrality([g for _, g in houses], weighted, threads=threads)
    return [partition_graph(scan, g, key_node_fraction, weighted, bc) for (scan, g), bc in zip(houses, bcs)]


def _split_by_size(paths: list[Path], parts: int) -> list[list[Path]]:
    """``paths`` in ``parts`` groups of about equal bytes (largest first, each to the lightest
    group): reading, validating and betweenness all grow with a file's n^2 booleans."""
    size = {p: p.stat().st_size for p in paths}
    groups: list[list[Path]] = [[] for _ in range(parts)]
    load = [0] * parts
    for path in sorted(paths, key=lambda p: -size[p]):
        k = load.index(min(load))
        groups[k].append(path)
        load[k] += size[path]
    return groups


def partition_folder(connectivity_dir: Path, out: Path, key_node_fraction: float = 0.1,
                     weighted: bool = True, regions: Path | None = None,
                     workers: int | None = None) -> list[dict]:
    """Partition every ``<scan>_connectivity.json`` of a folder into ``out/rooms/<scan>.json``.

    Every file is read and validated before anything is written, so a bad file leaves no
    partial output; each output is renamed into place whole (not fsynced: a rerun remakes them
    in seconds). Returns one summary row per house; with ``regions`` (a folder of
    ``<scan>.house`` files or a Matterport3D download) each row also has the partition's purity
    against the house's regions, and ``out/partition_purity.json`` has them.

    The files are split over ``workers`` processes (default: the usable cores): this process
    and forked children, which start with its imports, so a child costs milliseconds. Reading
    JSON holds the GIL, so threads could not share it. On 2 cores, reading, validating and
    partitioning the 90 Matterport3D houses take 0.27 s instead of 0.52-0.56 s. Results do not
    depend on the split.
    """
    connectivity_dir = Path(connectivity_dir)
    paths = [connectivity_dir / f"{s}{SUFFIX}" for s in dataset_scans(connectivity_dir)]
    if not paths:
        raise DataError(connectivity_dir, "-", None, f"no *{SUFFIX} files in this folder")
    parts = max(1, min(workers or len(os.sched_getaffinity(0)), len(paths)))
    if parts == 1:
        results = _partition_files(paths, key_node_fraction, weighted, threads=None)
    else:
        mine, *theirs = _split_by_size(paths, parts)
        with ProcessPoolExecutor(parts - 1, mp_context=multiprocessing.get_context("fork")) as pool:
            futures = [pool.submit(_partition_files, g, key_node_fraction, weighted, 1) for g in theirs]
            done = dict(zip(mine, _partition_files(mine, key_node_fraction, weighted, threads=1)))
            for group, future in zip(theirs, futures):
                done.update(zip(group, future.result()))
        results = [done[p] for p in paths]
    truth = {}
    if regions is not None:
        truth = {r.scan: path for r in results if (path := house_file(regions, r.scan)) is not None}
        if not truth:
            raise DataError(regions, "-", None, f"no <scan>.house file for any of the {len(results)} scans")
    rows = [summary(r) for r in results]
    if regions is not None:
        for row, rooms in zip(rows, results):
            row.update(region_purity(rooms, truth[rooms.scan]) if rooms.scan in truth else {"purity": None})
    for rooms in results:
        atomic_write_bytes(Dataset(out).rooms_path(rooms.scan), dump_rooms(rooms).encode(), durable=False)
    if regions is not None:
        atomic_write_bytes(Dataset(out).partition_purity_path, json.dumps(rows, indent=1).encode(), durable=False)
    return rows


class PartitionStage(Stage):
    name = "partition"
    needs = ("world",)
    config_key = "partition"
    reads = f"{LAYOUT.connectivity_path('<scan>')}"
    writes = f"{LAYOUT.rooms_path('<scan>')}"

    def tasks(self, root: Path) -> list[str]:
        data = Dataset(root)
        # A generated house keeps its source house's rooms: the dream stage writes them, mapped
        # to the new viewpoint ids, since Algorithm 1 dresses exactly those rooms.
        return [s for s in data.scans()
                if not data.house_path(s).is_file() or data.split_of(s) != "generated"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        return [Dataset(root).connectivity_path(task)]

    def run(self, ctx: TaskContext) -> dict[str, float]:
        scan, graph = read_graph(self.inputs(ctx.root, ctx.task)[0])
        rooms = partition_graph(scan, graph, self.params.key_node_fraction, self.params.weighted)
        ctx.write_text(ctx.out.rooms_path(scan), dump_rooms(rooms))
        row = summary(rooms)
        return {k: float(v) for k, v in row.items() if k != "scan"}
