"""Stage ``sample``: R2R-like trajectories in the generated houses, without instructions.

A trajectory is the shortest path between two viewpoints, kept when it has 4-7 viewpoints and
is 5-20 m long (the range of R2R's paths), with a start heading drawn uniformly as R2R's are.
Each (start, goal) pair is used at most once.

Houses differ a lot in how many such paths they have (tens to thousands), so the per-house
quotas are water-filled: every house gets the same quota, and a house with fewer candidates
gives all it has while the others take up the rest, until paths x instructions per path
reaches the profile's target. That needs every house's count, so the stage is one task over
all houses; sampling is cheap (milliseconds a house) next to captioning.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.layout import LAYOUT, Dataset
from stages.lib.graphlib import dataset_graph

PATH_ID_STRIDE = 100_000
"""path_id = (house index + 1) * stride + k: unique over the dataset without coordination, and
clear of the source houses' ids, 0 .. N-1 (the world stage's), which trainers key results by too."""


class SampleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    splits: list[str] = Field(["generated"], description="House splits to sample trajectories in.")
    target_pairs: int = Field(500_000, description="Instruction-trajectory pairs wanted over all houses (paths x instructions per path).")
    min_viewpoints: int = Field(4, description="Fewest viewpoints on a path.")
    max_viewpoints: int = Field(7, description="Most viewpoints on a path.")
    min_distance: float = Field(5.0, description="Shortest path length kept, metres.")
    max_distance: float = Field(20.0, description="Longest path length kept, metres.")



def candidate_paths(graph, p: SampleConfig) -> list[tuple[list[str], float]]:
    """Every shortest path of the house that fits the limits, in (start, goal) node order."""
    dist = graph.distances()
    pred = graph.predecessors()
    src, dst = np.nonzero(np.isfinite(dist) & (dist >= p.min_distance) & (dist <= p.max_distance))
    # Viewpoints on each path, by walking the predecessor tree back from the goal (vectorised
    # over pairs; a walk stops at the start, so at most max_viewpoints rounds matter).
    cur, count = dst.copy(), np.ones(len(dst), dtype=np.int64)
    for _ in range(p.max_viewpoints):
        going = cur != src
        if not going.any():
            break
        cur[going] = pred[src[going], cur[going]]
        count[going] += 1
    keep = (cur == src) & (count >= p.min_viewpoints) & (count <= p.max_viewpoints)
    return [(graph.shortest_path(graph.ids[s], graph.ids[t]), float(dist[s, t]))
            for s, t in zip(src[keep], dst[keep])]


def water_fill(counts: list[int], target: int) -> list[int]:
    """Per-house quotas min(count, level), with the lowest level whose sum reaches ``target``."""
    if sum(counts) <= target:
        return list(counts)
    lo, hi = 0, max(counts)
    while lo < hi:  # smallest level with sum(min(c, level)) >= target
        mid = (lo + hi) // 2
        if sum(min(c, mid) for c in counts) >= target:
            hi = mid
        else:
            lo = mid + 1
    return [min(c, lo) for c in counts]


def sample_house(cands: list[tuple[list[str], float]], scan: str, house_index: int, n_paths: int,
                 rng: np.random.Generator) -> list[dict]:
    """``n_paths`` of a house's candidate paths, drawn without repeats, as R2R records."""
    if n_paths >= PATH_ID_STRIDE:
        raise ValueError(f"a quota of {n_paths} paths per house exceeds the path_id stride {PATH_ID_STRIDE}")
    take = np.sort(rng.choice(len(cands), min(n_paths, len(cands)), replace=False)) if cands else []
    headings = rng.uniform(0.0, 2 * math.pi, size=len(take))
    return [
        {"path_id": (house_index + 1) * PATH_ID_STRIDE + k, "scan": scan, "path": cands[i][0],
         "heading": round(float(h), 6), "distance": round(float(cands[i][1]), 6), "instructions": []}
        for k, (i, h) in enumerate(zip(take, headings))
    ]


class SampleStage(Stage):
    name = "sample"
    needs = ("world", "dream")
    config_key = "sample"
    reads = "connectivity/<scan>_connectivity.json of the houses in the sampled splits"
    writes = f"{LAYOUT.trajectories_path('<scan>')}"
    reads_config = ("caption.instructions_per_path",)

    def _houses(self, root: Path) -> list[str]:
        return Dataset(root).houses(self.params.splits)

    def tasks(self, root: Path) -> list[str]:
        return ["all"] if self._houses(root) else []

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        return [f for s in self._houses(root) for f in (ds.connectivity_path(s), ds.house_path(s))]

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p: SampleConfig = self.params
        houses = self._houses(ctx.root)
        target = math.ceil(p.target_pairs / max(1, self.setting("caption.instructions_per_path")))
        cands = [candidate_paths(dataset_graph(Dataset(ctx.root), scan), p) for scan in houses]
        quotas = water_fill([len(c) for c in cands], target)
        total = 0
        for k, (scan, cand, n) in enumerate(zip(houses, cands, quotas)):
            records = sample_house(cand, scan, k, n, np.random.default_rng([ctx.seed, k]))
            ctx.write_json(ctx.out.trajectories_path(scan), records)
            total += len(records)
        if total < target:
            ctx.log.warning("sample: %d paths fit in %d houses, fewer than the %d wanted", total, len(houses), target)
        return {"houses": len(houses), "paths": total, "target_paths": target, "shortfall": max(0, target - total),
                "largest_quota": max(quotas, default=0)}
