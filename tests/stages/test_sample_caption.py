"""Trajectory sampling and captioning on the rendered houses (held-out split stands in for generated)."""
import json
import math

import numpy as np
import pytest

from schemas.r2r import load_r2r
from schemas.layout import Dataset
from stages.lib.graphlib import read_graph
from stages.sample.stage import PATH_ID_STRIDE, SampleConfig, candidate_paths, sample_house, water_fill
from tests.stages.conftest import run_stages

SPLITS = ['sample.splits=["train","heldout"]', "sample.target_pairs=120", "caption.instructions_per_path=2",
          "caption.batch_size=16"]


@pytest.fixture(scope="module")
def captioned(models_root):
    return run_stages(models_root, ["sample", "features", "caption"], SPLITS)


def _graph(root, scan):
    return read_graph(root / "connectivity" / f"{scan}_connectivity.json")[1]


def test_sampled_paths_are_r2r_like_shortest_paths(captioned):
    scans = Dataset(captioned).houses(["train", "heldout"])
    ids, total = set(), 0
    for scan in scans:
        graph = _graph(captioned, scan)
        dist = graph.distances()
        records = load_r2r(captioned / "trajectories" / f"{scan}.json")
        assert records, scan
        pairs = set()
        for r in records:
            assert r.scan == scan and r.instructions == []
            assert 4 <= len(r.path) <= 7 and 5.0 <= r.distance <= 20.0
            assert 0.0 <= r.heading < 2 * math.pi
            # every step an edge, the length the sum of the edges, and no shorter route
            assert r.distance == pytest.approx(graph.path_length(r.path), abs=1e-5)
            s, t = graph.index[r.path[0]], graph.index[r.path[-1]]
            assert r.distance == pytest.approx(dist[s, t], abs=1e-5)
            pairs.add((r.path[0], r.path[-1]))
            ids.add(r.path_id)
        assert len(pairs) == len(records)  # no (start, goal) twice
        total += len(records)
    assert len(ids) == total
    # 120 pairs at 2 instructions per path: 60 paths, water-filled over the houses.
    counts = [len(candidate_paths(_graph(captioned, s), SampleConfig())) for s in scans]
    assert total == sum(water_fill(counts, 60)) and total >= 60


def test_candidates_are_every_fitting_pair_once():
    from stages.lib.graphlib import Graph

    # A corridor of 8 viewpoints 2 m apart: paths of 4-7 viewpoints are 6-12 m.
    pos = np.array([[2.0 * i, 0, 0] for i in range(8)])
    g = Graph.from_edges([f"v{i}" for i in range(8)], [(f"v{i}", f"v{i + 1}", 2.0) for i in range(7)], pos)
    cands = candidate_paths(g, SampleConfig())
    lengths = sorted(len(p) for p, _ in cands)
    want = sorted(k + 1 for i in range(8) for j in range(8) if 3 <= (k := abs(i - j)) <= 6)
    assert lengths == want
    assert all(d == pytest.approx(2.0 * (len(p) - 1)) for p, d in cands)
    a = sample_house(cands, "corr", 2, 5, np.random.default_rng(0))
    b = sample_house(cands, "corr", 2, 5, np.random.default_rng(0))
    assert a == b and len(a) == 5 and all(r["path_id"] // PATH_ID_STRIDE == 3 for r in a)
    assert len({tuple(r["path"]) for r in a}) == 5


def test_water_filled_quotas_reach_the_target():
    assert water_fill([10, 500, 800], 600) == [10, 295, 295]
    assert sum(water_fill([10, 500, 800], 600)) == 600
    assert water_fill([3, 4], 100) == [3, 4]  # not enough paths: every one is taken
    assert water_fill([5, 5, 5], 7) == [3, 3, 3]  # reaches the target, over by less than a house each


def test_captions_cover_every_path_in_r2r_format(captioned):
    merged = load_r2r(captioned / "annotations" / "R2R_generated.json")
    per_house = []
    for scan in Dataset(captioned).houses(["train", "heldout"]):
        traj = json.loads((captioned / "trajectories" / f"{scan}.json").read_text())
        got = json.loads((captioned / "annotations" / "generated" / f"{scan}.json").read_text())
        assert [(r["path_id"], r["path"], r["heading"]) for r in got] == [(r["path_id"], r["path"], r["heading"]) for r in traj]
        per_house += got
    assert len(merged) == len(per_house)
    assert [e.path_id for e in merged] == sorted(r["path_id"] for r in per_house)
    for e in merged:
        assert len(e.instructions) == 2 and all(len(t.split()) >= 3 for t in e.instructions)
    # Paths differ, so their instructions are not all one sentence.
    assert len({e.instructions[0] for e in merged}) > len(merged) // 4


def test_captioning_is_deterministic(captioned, tmp_path):
    from types import SimpleNamespace

    from pipeline.stage import TaskContext
    from stages.caption.stage import CaptionConfig, CaptionStage

    scan = Dataset(captioned).houses(["heldout"])[0]
    cfg = SimpleNamespace(seed=0, sample=SampleConfig(splits=["heldout"]),
                          caption=CaptionConfig(instructions_per_path=2, batch_size=16))
    outs = []
    for k in range(2):
        staging = tmp_path / str(k)
        CaptionStage(cfg).run(TaskContext("caption", scan, captioned, staging, seed=11))
        outs.append((staging / "annotations" / "generated" / f"{scan}.json").read_bytes())
    assert outs[0] == outs[1]
