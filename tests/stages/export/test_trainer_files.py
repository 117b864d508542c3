"""Trainer files: the candidate file, path checks, and the export read back as EnvDrop and DUET read it."""
import base64
import csv
import json
import math
import sys

import h5py
import numpy as np
import pytest

from schemas.errors import DataError
from schemas.r2r import R2REpisode, path_problem
from stages.export.trainer_files import candidates
from stages.lib.graphlib import Graph
from tests.stages.export import export_fixtures as fx


def _entries(points):
    n = len(points)
    return [{"image_id": f"v{k}", "pose": [1, 0, 0, p[0], 0, 1, 0, p[1], 0, 0, 1, p[2], 0, 0, 0, 1],
             "included": True, "visible": [j != k for j in range(n)], "unobstructed": [j != k for j in range(n)],
             "height": 1.5} for k, p in enumerate(points)]


def test_candidate_is_the_view_facing_the_neighbour():
    g = Graph.from_connectivity(_entries([(0, 0, 1.5), (2, 0, 1.5), (0, 2, 2.9)]))
    c = candidates(g)
    ix, dist, rel_h, rel_e = c["v0"]["v1"]  # due east: heading 90 deg, level
    assert (ix, round(dist, 9), round(rel_h, 9), round(rel_e, 9)) == (15, 0, 0, 0)
    ix, dist, rel_h, rel_e = c["v0"]["v2"]  # due north and 1.4 m up: 35 deg, the upper row
    assert ix == 24 and rel_h == pytest.approx(0) and rel_e == pytest.approx(math.atan2(1.4, 2) - math.pi / 6)
    ix, _, rel_h, _ = c["v1"]["v0"]  # due west: heading 270 deg
    assert ix == 21 and rel_h == pytest.approx(0, abs=1e-9)
    assert set(c) == {"v0", "v1", "v2"} and set(c["v0"]) == {"v1", "v2"}


def _episode(path, distance):
    return R2REpisode(path_id=1, scan="srcA", path=path, heading=0.0, distance=distance, instructions=["go."])


def test_path_problems_are_found():
    g = Graph.from_connectivity(fx.connectivity("srcA"))
    v = [fx.vp_id("srcA", k) for k in range(7)]
    assert path_problem(_episode([v[0], v[1], v[2]], 4.0), g) is None
    assert path_problem(_episode([v[0], v[1], v[2]], 4.5), g)[0] == "distance"
    assert path_problem(_episode([v[0], v[2]], 4.0), g)[0] == "path[1]"  # not an edge
    assert path_problem(_episode([v[5], v[6]], 0.7), g)[0] == "path[1]"  # v6 is not included
    assert path_problem(_episode([v[0], v[1], v[4], v[3]], 6.0), g)[0] == "path"  # a detour, not shortest


def test_export_reads_back_as_envdrop_and_duet_load_it(exported):
    """Independent of the pipeline's own graph code: the loaders' logic, written out here."""
    root = exported
    scans = (root / "connectivity" / "scans.txt").read_text().split()
    assert scans == sorted([*fx.SCANS, "ZMojNkEp431"])  # the probe graph is listed (trainer_compat tests)
    scans.remove("ZMojNkEp431")
    graphs, positions = {}, {}
    for scan in scans:
        data = json.loads((root / "connectivity" / f"{scan}_connectivity.json").read_text())
        edges = {}
        for item in data:
            if not item["included"]:
                continue
            p = np.array([item["pose"][3], item["pose"][7], item["pose"][11]])
            positions[scan, item["image_id"]] = p
            for j, conn in enumerate(item["unobstructed"]):
                if conn and data[j]["included"]:
                    q = np.array([data[j]["pose"][3], data[j]["pose"][7], data[j]["pose"][11]])
                    edges.setdefault(item["image_id"], {})[data[j]["image_id"]] = float(np.linalg.norm(p - q))
        graphs[scan] = edges
    with h5py.File(root / "features" / "clip.hdf5", "r") as h5:
        feats = {k: (h5[k][...], dict(h5[k].attrs)) for k in h5.keys()}
    csv.field_size_limit(sys.maxsize)
    with open(root / "features" / "clip.tsv") as f:
        tsv = {f"{r['scanId']}_{r['viewpointId']}": r for r in csv.DictReader(
            f, delimiter="\t", fieldnames=["scanId", "viewpointId", "image_w", "image_h", "vfov", "features"])}
    cands = json.loads((root / "annotations" / "scanvp_candview_relangles.json").read_text())
    seen_splits = 0
    for split in ("train", "heldout", "generated"):
        episodes = json.loads((root / "annotations" / f"R2R_{split}.json").read_text())
        assert episodes, split
        seen_splits += 1
        for ep in episodes:
            g = graphs[ep["scan"]]
            length = 0.0
            for a, b in zip(ep["path"][:-1], ep["path"][1:]):
                assert b in g[a], f"{split} {ep['path_id']}: {a}->{b} is not an edge"
                assert b in cands[f"{ep['scan']}_{a}"]  # DUET finds the next node among the candidates
                length += g[a][b]
            assert abs(length - ep["distance"]) < 0.01
            assert all(isinstance(t, str) and t.strip() for t in ep["instructions"])
    assert seen_splits == 3
    for (scan, vp) in positions:
        key = f"{scan}_{vp}"
        arr, attrs = feats[key]
        assert arr.shape[0] == 36 and attrs["scanId"] == scan and attrs["viewpointId"] == vp
        assert int(tsv[key]["image_h"]) == attrs["image_h"] and int(tsv[key]["vfov"]) == 60
        row = np.frombuffer(base64.b64decode(tsv[key]["features"]), dtype=np.float32).reshape(36, -1)
        np.testing.assert_array_equal(row, arr.astype(np.float32))
        assert set(cands[key]) == set(graphs[scan][vp])


def test_a_bad_generated_path_stops_the_export(tmp_path):
    root = fx.make_dataset(tmp_path)
    path = root / "annotations" / "R2R_generated.json"
    eps = json.loads(path.read_text())
    eps[2]["path"] = [eps[2]["path"][0], eps[2]["path"][-1]]  # skips the middle: not an edge
    path.write_text(json.dumps(eps))
    with pytest.raises(DataError) as err:
        fx.run_stages(root, ["export"], export={"shard_episodes": 100, "scenes": False})
    assert err.value.file.endswith("R2R_generated.json") and "path_id" in str(err.value.record)
    assert err.value.field == "path[1]"
    assert not (root / "annotations" / "R2R_train.json").exists()  # nothing partial committed by that task


def test_rerun_does_nothing_and_a_fresh_run_is_byte_identical(exported, tmp_path):
    from pipeline.files import sha256_file

    fresh = fx.exported_dataset(tmp_path / "again")
    rels = sorted(p.relative_to(exported).as_posix() for p in exported.rglob("*")
                  if p.is_file() and ".state" not in p.parts and p.name != "manifest.json")
    assert any(r.endswith(".mcap") for r in rels) and any(r.endswith(".usdc") for r in rels)
    # The QA report also records what the run cost (wall and CPU time), which no two runs share;
    # everything else in it must agree.
    costs = {"qa/timing.png", "qa/report.html", "qa/metrics.json"}
    differ = [r for r in rels if r not in costs and sha256_file(exported / r) != sha256_file(fresh / r)]
    assert differ == []
    without_costs = [{k: v for k, v in json.loads((d / "qa" / "metrics.json").read_text()).items() if k != "timing"}
                     for d in (exported, fresh)]
    assert without_costs[0] == without_costs[1]
    before = {r: sha256_file(fresh / r) for r in rels}
    fx.run_stages(fresh, ["features", "export", "qa"])
    manifest = json.loads((fresh / "manifest.json").read_text())
    assert all(manifest["stages"][s]["ran"] == 0 for s in ("features", "export", "qa"))
    assert before == {r: sha256_file(fresh / r) for r in rels}
