"""The world stage end to end on three tiny houses, read back through the schemas."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np

from schemas.connectivity import load_connectivity
from schemas.house import HouseFile
from schemas.r2r import load_r2r
from stages.world.instructions import MAX_DIST, MAX_NODES, MIN_DIST, MIN_NODES
from stages.world.preview import write_previews

SCANS = ["proc0000", "proc0001", "proc0002"]


def _tree_hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and ".state" not in p.parts and p.name != "manifest.json"}


def test_layout_and_schemas(world_root):
    assert sorted(p.name[:-len("_connectivity.json")] for p in (world_root / "connectivity").glob("*_connectivity.json")) == SCANS
    for scan in SCANS:
        name, entries = load_connectivity(world_root / "connectivity" / f"{scan}_connectivity.json")
        house = HouseFile.load(world_root / "houses" / f"{scan}.json")
        assert name == scan and house.scan == scan
        assert house.split == ("heldout" if scan == "proc0002" else "train")
        assert 4 <= len(house.rooms) <= 5
        assert [vp.id for vp in house.viewpoints] == [e.image_id for e in entries]
        for e in entries:
            rot = np.array(e.pose).reshape(4, 4)[:3, :3]
            assert np.allclose(rot @ rot.T, np.eye(3)) and np.isclose(np.linalg.det(rot), 1.0)
            assert abs(e.pose[11] - e.height) < 1e-6 and "_" not in e.image_id
            assert all(v for v, u in zip(e.visible, e.unobstructed) if u)  # unobstructed implies visible
        vp = entries[0].image_id
        rgb = cv2.imread(str(world_root / "panos" / scan / f"{vp}.rgb.jpg"))
        assert rgb.shape == (64, 128, 3) and rgb.mean() > 30
        for kind in ("depth", "sem", "inst"):
            img = cv2.imread(str(world_root / "panos" / scan / f"{vp}.{kind}.png"), cv2.IMREAD_UNCHANGED)
            assert img.shape == (64, 128) and img.dtype == np.uint16
        assert (world_root / "meshes" / f"{scan}.glb").read_bytes()[:4] == b"glTF"
        seen = {i for v in house.viewpoints for view in v.views for i in view}
        assert len(seen) > 10, "the 36 views should see many objects"


def test_graphs_connected_and_episodes_are_shortest_paths(world_root):
    from scipy.sparse.csgraph import connected_components, dijkstra

    episodes = load_r2r(world_root / "annotations" / "R2R_source.json")
    assert len({e.path_id for e in episodes}) == len(episodes) == 30
    assert {e.scan for e in episodes} == set(SCANS)
    assert [e.path_id for e in episodes] == list(range(30))
    graphs = {}
    for scan in SCANS:
        _, entries = load_connectivity(world_root / "connectivity" / f"{scan}_connectivity.json")
        pos = np.array([e.position for e in entries])
        adj = np.array([e.unobstructed for e in entries])
        w = np.where(adj, np.linalg.norm(pos[:, None] - pos[None], axis=-1), 0)
        assert connected_components(w, directed=False)[0] == 1
        graphs[scan] = ({e.image_id: i for i, e in enumerate(entries)}, w, dijkstra(w, directed=False))
    words = []
    for e in episodes:
        index, w, dist = graphs[e.scan]
        p = [index[v] for v in e.path]
        steps = [w[a, b] for a, b in zip(p, p[1:])]
        assert all(s > 0 for s in steps), "every step of a path is an edge"
        assert np.isclose(sum(steps), e.distance, atol=1e-3) and np.isclose(dist[p[0], p[-1]], e.distance, atol=1e-3)
        assert MIN_NODES <= len(p) <= MAX_NODES and MIN_DIST <= e.distance <= MAX_DIST
        assert len(e.instructions) == 3 and len(set(e.instructions)) >= 2
        words += [len(t.split()) for t in e.instructions]
    assert 15 <= np.mean(words) <= 40


def test_same_seed_identical_different_seed_different(world_root, world_runner, tmp_path):
    again = world_runner(tmp_path / "again")
    assert _tree_hashes(again) == _tree_hashes(world_root)
    other = world_runner(tmp_path / "other", ["seed=1", "world.num_train_houses=1", "world.num_heldout_houses=0"])
    a = json.loads((world_root / "houses" / "proc0000.json").read_text())
    b = json.loads((other / "houses" / "proc0000.json").read_text())
    assert a["rooms"] != b["rooms"] and a["objects"] != b["objects"]


def test_previews(world_root, tmp_path):
    paths = write_previews(world_root, tmp_path)
    assert [p.stem for p in paths] == SCANS
    img = cv2.imread(str(paths[0]))
    assert img is not None and img.shape[0] > 400 and img.std() > 20
