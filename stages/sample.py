"""Stage ``sample``: R2R-like trajectories in the generated houses, without instructions.

A trajectory is the shortest path between two viewpoints, kept when it has 4-7 viewpoints and
is 5-20 m long (the range of R2R's paths), with a start heading drawn uniformly as R2R's are.
Each (start, goal) pair is used at most once. Every house gets the same quota of paths, so that
paths x instructions per path reaches the profile's target over all houses; a house with fewer
candidates gives all it has, and the shortfall is reported.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError
from stages.clip.data import houses_in_splits

PATH_ID_STRIDE = 100_000
"""path_id = house index * stride + k: unique over the dataset without coordination."""


class SampleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    splits: list[str] = Field(["generated"], description="House splits to sample trajectories in.")
    target_pairs: int = Field(500_000, description="Instruction-trajectory pairs wanted over all houses (paths x instructions per path).")
    min_viewpoints: int = Field(4, description="Fewest viewpoints on a path.")
    max_viewpoints: int = Field(7, description="Most viewpoints on a path.")
    min_distance: float = Field(5.0, description="Shortest path length kept, metres.")
    max_distance: float = Field(20.0, description="Longest path length kept, metres.")


def trajectories_path(scan: str) -> str:
    return f"trajectories/{scan}.json"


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


def quota(p: SampleConfig, houses: int, instructions_per_path: int) -> int:
    """Paths per house so that houses x quota x instructions reaches the target."""
    return math.ceil(p.target_pairs / max(1, instructions_per_path) / max(1, houses))


def sample_house(graph, scan: str, house_index: int, p: SampleConfig, n_paths: int,
                 rng: np.random.Generator) -> list[dict]:
    """Up to ``n_paths`` distinct R2R records (without instructions) of one house."""
    cands = candidate_paths(graph, p)
    if n_paths >= PATH_ID_STRIDE:
        raise ValueError(f"a quota of {n_paths} paths per house exceeds the path_id stride {PATH_ID_STRIDE}")
    take = np.sort(rng.choice(len(cands), min(n_paths, len(cands)), replace=False)) if cands else []
    headings = rng.uniform(0.0, 2 * math.pi, size=len(take))
    return [
        {"path_id": house_index * PATH_ID_STRIDE + k, "scan": scan, "path": cands[i][0],
         "heading": round(float(h), 6), "distance": round(float(cands[i][1]), 6), "instructions": []}
        for k, (i, h) in enumerate(zip(take, headings))
    ]


def load_graph(root: Path, scan: str):
    from stages.graphlib import read_graph

    return read_graph(Path(root) / "connectivity" / f"{scan}_connectivity.json")[1]


class SampleStage(Stage):
    name = "sample"
    config_key = "sample"
    reads = "connectivity/<scan>_connectivity.json of the houses in the sampled splits"
    writes = "trajectories/<scan>.json"

    def tasks(self, root: Path) -> list[str]:
        return houses_in_splits(root, self.params.splits)

    def inputs(self, root: Path, task: str) -> list[Path]:
        return [Path(root) / "connectivity" / f"{task}_connectivity.json", Path(root) / "houses" / f"{task}.json"]

    def _instructions_per_path(self) -> int:
        caption = getattr(self.config, "caption", None)
        return getattr(caption, "instructions_per_path", 1)

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p: SampleConfig = self.params
        houses = self.tasks(ctx.root)
        if ctx.task not in houses:
            raise DataError(Path(ctx.root) / "houses" / f"{ctx.task}.json", ctx.task, "split",
                            f"not in the sampled splits {p.splits}")
        n = quota(p, len(houses), self._instructions_per_path())
        graph = load_graph(ctx.root, ctx.task)
        records = sample_house(graph, ctx.task, houses.index(ctx.task), p, n, np.random.default_rng(ctx.seed))
        ctx.write_json(trajectories_path(ctx.task), records)
        if len(records) < n:
            ctx.log.warning("sample: %s has %d paths that fit, quota %d", ctx.task, len(records), n)
        return {"paths": len(records), "quota": n, "shortfall": n - len(records)}
