"""The partition stage: rooms of a house from the betweenness centrality of its graph.

KED (section 3.4) takes the nodes of highest betweenness as "key nodes" -- the doorways and
corridors every route passes -- and the connected blocks left between them as rooms.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.files import atomic_write_bytes
from pipeline.stage import Stage, TaskContext
from schemas.connectivity import SUFFIX, dataset_scans
from schemas.errors import DataError
from schemas.house import house_split
from schemas.rooms import RoomsFile, dump_rooms, key_node_count
from stages.graphlib import Graph, betweenness_centrality, read_graph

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
    ids = graph.ids
    rank = sorted(range(graph.n), key=lambda i: (-round(float(bc[i]), TIE_DECIMALS), ids[i]))
    key = [ids[i] for i in rank[:key_node_count(key_node_fraction, graph.n)]]
    rest = set(ids) - set(key)
    return RoomsFile(
        scan=scan,
        key_node_fraction=key_node_fraction,
        betweenness={ids[i]: float(bc[i]) for i in sorted(range(graph.n), key=ids.__getitem__)},
        key_nodes=key,
        rooms=graph.subgraph(rest).components(),
    )


def summary(rooms: RoomsFile) -> dict:
    return {"scan": rooms.scan, "nodes": len(rooms.betweenness),
            "key_nodes": len(rooms.key_nodes), "rooms": len(rooms.rooms)}


def partition_folder(connectivity_dir: Path, out: Path, key_node_fraction: float = 0.1,
                     weighted: bool = True) -> list[dict]:
    """Partition every ``<scan>_connectivity.json`` of a folder into ``out/rooms/<scan>.json``.

    Every file is read and validated before anything is written, so a bad file leaves no
    partial output; each output is written atomically. Returns one summary row per house.
    """
    connectivity_dir = Path(connectivity_dir)
    paths = [connectivity_dir / f"{s}{SUFFIX}" for s in dataset_scans(connectivity_dir)]
    if not paths:
        raise DataError(connectivity_dir, "-", None, f"no *{SUFFIX} files in this folder")
    houses = [read_graph(p) for p in paths]
    bcs = betweenness_centrality([g for _, g in houses], weighted)
    results = [partition_graph(scan, g, key_node_fraction, weighted, bc)
               for (scan, g), bc in zip(houses, bcs)]
    for rooms in results:
        atomic_write_bytes(Path(out) / "rooms" / f"{rooms.scan}.json", dump_rooms(rooms).encode())
    return [summary(r) for r in results]


class PartitionStage(Stage):
    name = "partition"
    config_key = "partition"
    reads = f"connectivity/<scan>{SUFFIX}"
    writes = "rooms/<scan>.json"

    def tasks(self, root: Path) -> list[str]:
        scans = dataset_scans(root / "connectivity")
        # A generated house keeps its source house's rooms: the dream stage writes them, mapped
        # to the new viewpoint ids, since Algorithm 1 dresses exactly those rooms.
        return [s for s in scans
                if not (root / "houses" / f"{s}.json").is_file() or house_split(root, s) != "generated"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        return [root / "connectivity" / f"{task}{SUFFIX}"]

    def run(self, ctx: TaskContext) -> dict[str, float]:
        scan, graph = read_graph(self.inputs(ctx.root, ctx.task)[0])
        rooms = partition_graph(scan, graph, self.params.key_node_fraction, self.params.weighted)
        ctx.write_text(f"rooms/{scan}.json", dump_rooms(rooms))
        row = summary(rooms)
        return {k: float(v) for k, v in row.items() if k != "scan"}
