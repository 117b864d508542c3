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
from stages.world.instructions import CLIMBING_SHARE, MAX_NODES, MIN_NODES, sample_paths
from stages.world.lexicon import STAIR_CLIMB_M as CLIMB_M
from stages.world.levels import SKIP, STAIR_STOPS, procedural_house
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
    halls = [r.id for r in house.rooms if r.type == "stairs"]
    assert len(halls) == 1 and sum(r == halls[0] for r in graph.rooms) == STAIR_STOPS + 2
    # the flight: landing, treads, landing, each edge of the chain climbing more than CLIMB_M, and
    # each viewpoint joined to the next but one
    chain = [k for k, r in enumerate(graph.rooms) if r == halls[0]]
    chain.sort(key=lambda k: floor[k])
    for a, b in zip(chain[:-1], chain[1:]):
        assert graph.adjacency[a, b] and floor[b] - floor[a] > CLIMB_M, (a, b, floor[b] - floor[a])
    for a, b in zip(chain[:-SKIP], chain[SKIP:]):
        assert graph.adjacency[a, b]
    assert (climb > CLIMB_M).sum() >= 2 * len(chain) - 1 - SKIP
    levels = {round(float(f), 1) for f in floor}
    assert {0.0, round(house.level_floor[1], 1)} <= levels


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
    assert (sem == MPCAT40_INDEX["stairs"]).sum() == STAIR_STOPS  # the viewpoints on treads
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
    assert len(climbing) >= STAIR_STOPS + 1


def _climbs(graph, path) -> bool:
    return bool((np.abs(np.diff(graph.positions[path, 2])) > CLIMB_M).any())


def test_paths_climb_at_r2rs_share(two_levels):
    """In a house with stairs, CLIMBING_SHARE of the seed paths climb, as R2R's do in its houses of
    several levels; the share is the shipped reference's."""
    _, _, graph = two_levels
    paths = sample_paths(graph, np.random.default_rng(3), 60)
    assert len(paths) == 60 and all(MIN_NODES <= len(p) <= MAX_NODES for p in paths)
    assert sum(_climbs(graph, p) for p in paths) == round(60 * CLIMBING_SHARE)
    from stages.qa.sections.realism import reference
    r2 = reference()["r2r_train"]
    assert CLIMBING_SHARE == round(r2["paths_climbing_in_spanning"] / r2["paths_in_spanning"], 3)


def test_flat_houses_draw_paths_as_before():
    """A house without stairs: the first valid shortest paths of the shuffled candidates, as the
    sampler drew them before houses had stairs (so one-level runs keep their seed episodes)."""
    from stages.lib.graphlib import Graph
    from stages.world.instructions import MAX_DIST, MIN_DIST
    world = dict(WORLD, max_levels=1)
    _, _, graph = procedural_house(np.random.default_rng(5), world, threads=1)
    paths = sample_paths(graph, np.random.default_rng(11), 30)
    g = Graph.from_arrays(graph.ids, graph.positions, np.ones(len(graph.ids), dtype=bool), graph.adjacency)
    dist = g.distances()
    n = len(graph.ids)
    cand = [(a, b) for a in range(n) for b in range(n) if a != b and MIN_DIST <= dist[a, b] <= MAX_DIST]
    np.random.default_rng(11).shuffle(cand)
    old = []
    for a, b in cand:
        p = [g.index[v] for v in g.shortest_path(g.ids[a], g.ids[b])]
        if MIN_NODES <= len(p) <= MAX_NODES:
            old.append(p)
            if len(old) == 30:
                break
    assert paths == old and not any(_climbs(graph, p) for p in paths)
    assert sample_paths(graph, np.random.default_rng(11), 0) == []
