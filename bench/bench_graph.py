"""Betweenness centrality over the 90 real Matterport3D graphs (the partition stage's work).

Parsing and validating the JSON is left out of the timings; every timed run starts from graphs
with empty caches, so the all-pairs shortest paths are part of what is timed.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from stages.lib.graphlib import Graph, betweenness_centrality, read_graph

CONNECTIVITY = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "mp3d" / "connectivity"
TARGET_S = 0.25
REPEATS = 5


def _fresh(graphs: list[Graph]) -> list[Graph]:
    return [Graph(g.ids, g.weights, g.positions) for g in graphs]


def _best(fn, graphs: list[Graph], clock=time.perf_counter) -> float:
    best = float("inf")
    for _ in range(REPEATS):
        fresh = _fresh(graphs)
        start = clock()
        fn(fresh)
        best = min(best, clock() - start)
    return best


def load_real_graphs() -> list[tuple[str, Graph]]:
    return [read_graph(p) for p in sorted(CONNECTIVITY.glob("*_connectivity.json"))]


def _apsp(graphs: list[Graph], weighted: bool) -> None:
    for g in graphs:
        g.distances(weighted)


def run() -> list[dict]:
    if not CONNECTIVITY.is_dir():
        return [{"name": "betweenness, 90 MP3D graphs", "value": float("nan"), "unit": "s",
                 "target": TARGET_S, "note": f"skipped: {CONNECTIVITY} absent"}]
    from stages.partition.stage import partition_graph

    houses = load_real_graphs()
    graphs = [g for _, g in houses]
    note = f"{len(graphs)} graphs, {sum(g.n for g in graphs)} nodes, min of {REPEATS}"
    weighted = _best(lambda gs: betweenness_centrality(gs, weighted=True), graphs)
    one_thread = _best(lambda gs: betweenness_centrality(gs, weighted=True, threads=1), graphs)
    weighted_cpu = _best(lambda gs: betweenness_centrality(gs, weighted=True), graphs, time.process_time)
    apsp = _best(lambda gs: _apsp(gs, True), graphs)
    unweighted = _best(lambda gs: betweenness_centrality(gs, weighted=False), graphs)
    per_house = _best(lambda gs: [g.betweenness(True) for g in gs], graphs)

    rows = [
        {"name": "betweenness weighted, 90 MP3D graphs, batched", "value": weighted, "unit": "s",
         "target": TARGET_S, "note": note + ", all-pairs shortest paths included"},
        {"name": "betweenness weighted, 90 MP3D graphs, batched, 1 thread", "value": one_thread,
         "unit": "s", "target": None, "note": "the same on one core"},
        {"name": "betweenness weighted, 90 MP3D graphs, batched, CPU time", "value": weighted_cpu,
         "unit": "s", "target": None, "note": "process time: less sensitive to other users of the cores"},
        {"name": "  of which all-pairs shortest paths (Floyd-Warshall)", "value": apsp, "unit": "s",
         "target": None, "note": "cached on the graph for later path queries"},
        {"name": "betweenness weighted, 90 MP3D graphs, one call per graph", "value": per_house,
         "unit": "s", "target": None, "note": "as the partition stage calls it"},
        {"name": "betweenness unweighted, 90 MP3D graphs, batched", "value": unweighted,
         "unit": "s", "target": None, "note": "hop counts: many equal-length paths"},
    ]
    bc = betweenness_centrality(graphs, weighted=True)
    keys, rooms = [], []
    for (scan, g), b in zip(houses, bc):
        part = partition_graph(scan, g, betweenness=b)
        keys.append(len(part.key_nodes))
        rooms.append(len(part.rooms))
    for name, values in (("key nodes per house", keys), ("rooms per house", rooms)):
        rows.append({"name": name + " (median)", "value": float(np.median(values)), "unit": "count",
                     "target": None, "note": f"min {min(values)}, max {max(values)}"})
    return rows
