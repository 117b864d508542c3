"""Houses of several levels (``world.max_levels``): stair halls whose flights are navigable edges."""
from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from schemas.house import HouseFile
from stages.world.catalog import MPCAT40_INDEX
from stages.world.levels import procedural_house
from stages.world.navgraph import CAMERA_HEIGHT

WORLD = dict(min_rooms=4, max_rooms=5, viewpoint_spacing=2.0, max_edge_length=4.0, prune_beta=0.6,
             max_levels=2, level_shares=[0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def two_levels():
    house, renderer, graph = procedural_house(np.random.default_rng(7), WORLD, threads=1)
    assert house.level_floor is not None and len(house.level_floor) == 2
    return house, renderer, graph


def _cast(scene, origins, dirs):
    rays = np.c_[origins, dirs].astype(np.float32)
    out = scene.cast_rays(o3d.core.Tensor(rays))
    return out["t_hit"].numpy(), out["primitive_ids"].numpy().astype(np.int64)


def test_graph_joins_the_levels(two_levels):
    house, _, graph = two_levels
    assert connected_components(csr_matrix(graph.adjacency), directed=False)[0] == 1
    floor = graph.positions[:, 2] - CAMERA_HEIGHT
    e = graph.edges()
    climb = np.abs(floor[e[:, 0]] - floor[e[:, 1]])
    assert (climb > 0.5).sum() >= 3  # the flight: landing, two treads, landing
    levels = {round(float(f), 1) for f in floor}
    assert {0.0, round(house.level_floor[1], 1)} <= levels
    halls = [r.id for r in house.rooms if r.type == "stairs"]
    assert len(halls) == 1 and sum(r == halls[0] for r in graph.rooms) == 4


def test_stair_edges_are_clear(two_levels):
    """Along every edge of a stair hall, the line between the two cameras and the line 1 m above
    the two floors meet no wall, tread, railing or slab."""
    house, renderer, graph = two_levels
    hall = {r.id for r in house.rooms if r.type == "stairs"}
    e = graph.edges()
    on_stairs = np.array([graph.rooms[i] in hall or graph.rooms[j] in hall for i, j in e])
    assert on_stairs.sum() >= 5
    for a, b in e[on_stairs]:
        for lift in (0.0, 1.0 - CAMERA_HEIGHT):
            p, q = graph.positions[a] + [0, 0, lift], graph.positions[b] + [0, 0, lift]
            length = np.linalg.norm(q - p)
            t, _ = _cast(renderer.scene, p[None], ((q - p) / length)[None])
            assert t[0] >= length - 1e-3, (a, b, lift, t[0], length)


def test_stair_cameras_stand_on_their_step(two_levels):
    """A camera on the stairs is CAMERA_HEIGHT above the tread (or landing) below it, with a
    ceiling above it."""
    house, renderer, graph = two_levels
    hall = {r.id for r in house.rooms if r.type == "stairs"}
    idx = [k for k, r in enumerate(graph.rooms) if r in hall]
    cams = graph.positions[idx]
    t, prim = _cast(renderer.scene, cams, np.tile([0.0, 0.0, -1.0], (len(idx), 1)))
    assert np.all(np.abs(t - CAMERA_HEIGHT) <= 0.05), t
    sem = house.soup.sem[prim]
    assert (sem == MPCAT40_INDEX["stairs"]).sum() == 2  # the two viewpoints on treads
    up, _ = _cast(renderer.scene, cams, np.tile([0.0, 0.0, 1.0], (len(idx), 1)))
    assert np.all(np.isfinite(up)) and np.all(up > 0.3)
    assert (house.soup.sem == MPCAT40_INDEX["railing"]).any()


def test_world_stage_with_levels(world_runner, tmp_path):
    root = world_runner(tmp_path / "lv", ["world.max_levels=2", "world.level_shares=[0.0,1.0,0.0]",
                                          "world.num_train_houses=1", "world.num_heldout_houses=0"])
    house = HouseFile.load(root / "houses" / "proc0000.json")
    assert {r.level for r in house.rooms} == {0, 1}
    assert any(r.type == "stairs" for r in house.rooms)
    conn = json.loads((root / "connectivity" / "proc0000_connectivity.json").read_text())
    z = np.array([e["pose"][11] - e["height"] for e in conn])
    climbing = [(i, j) for i, e in enumerate(conn) for j, u in enumerate(e["unobstructed"]) if u and j > i and abs(z[i] - z[j]) > 0.5]
    assert len(climbing) >= 3
