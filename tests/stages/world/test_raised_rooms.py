"""Raised rooms (``world.raised_rooms``): a room two steps up from the rooms round it. Its floor,
its viewpoints and its things stand that high, the step into it is a navigable edge that no
wall cuts, and the instructions of a path across it go up or down "the steps", never upstairs."""
from __future__ import annotations

import re

import numpy as np
import open3d as o3d
import pytest

from stages.lib.graphlib import Graph
from stages.world.house import RAISED_STEPS, STEP_RISE, _hung, generate_house
from stages.world.instructions import path_events, realise
from stages.world.levels import procedural_house
from stages.world.navgraph import CAMERA_HEIGHT, clear_segments
from stages.world.sources.procedural import house_record

WORLD = dict(min_rooms=6, max_rooms=8, viewpoint_spacing=2.0, max_edge_length=4.0, prune_beta=0.6,
             max_levels=1, outdoor=False, raised_rooms=1.0)
RISE = RAISED_STEPS * STEP_RISE


@pytest.fixture(scope="module")
def raised():
    """(house, renderer, graph, the raised room) of the first seed that draws one."""
    for seed in range(20):
        house, renderer, graph = procedural_house(np.random.default_rng(seed), WORLD, threads=1)
        up = [r for r in house.rooms if r.floor > 0]
        if up:
            return house, renderer, graph, up[0]
    pytest.fail("no raised room in 20 houses drawn with raised_rooms 1.0")


def test_the_room_its_cameras_and_its_things_stand_two_steps_up(raised):
    house, renderer, graph, room = raised
    assert room.floor == pytest.approx(RISE)
    assert [r.floor for r in house.rooms].count(0.0) == len(house.rooms) - 1
    mine = [k for k, r in enumerate(graph.rooms) if r == room.id and graph.doorways[k] < 0]
    assert mine
    # every camera of the room is CAMERA_HEIGHT above the floor under it (its raised floor or a rug)
    rays = np.c_[graph.positions[mine], np.tile([0.0, 0.0, -1.0], (len(mine), 1))].astype(np.float32)
    t = renderer.scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    assert np.allclose(t, CAMERA_HEIGHT, atol=0.05), t
    assert np.allclose(graph.positions[mine, 2], RISE + CAMERA_HEIGHT)
    things = [o for o in house.objects if o.room == room.id and not _hung(o, house.height)]
    assert things and all(o.lo[2] >= RISE - 0.03 for o in things)
    # the record says how high its floor is
    rec = house_record(house, graph, "raised", "train", 0, [[[] for _ in range(36)] for _ in graph.ids], 64, 32)
    assert rec.rooms[room.id].floor == pytest.approx(RISE)


def test_the_step_is_a_navigable_edge_no_wall_cuts(raised):
    house, renderer, graph, room = raised
    e = graph.edges()
    dz = graph.positions[e[:, 1], 2] - graph.positions[e[:, 0], 2]
    steps = e[np.abs(np.abs(dz) - RISE) < 1e-6]
    assert len(steps), "no edge climbs the steps into the raised room"
    lo = np.array([a if graph.positions[a, 2] < graph.positions[b, 2] else b for a, b in steps])
    hi = np.array([b if graph.positions[a, 2] < graph.positions[b, 2] else a for a, b in steps])
    assert clear_segments(renderer, graph.positions[lo], graph.positions[hi]).all()
    # the same segment at the lower floor's height would run into the raised floor's riser
    flat = graph.positions[hi].copy()
    flat[:, 2] = graph.positions[lo, 2]
    ahead = flat + (flat - graph.positions[lo]) * 0.5  # half as far again, into the room
    assert not clear_segments(renderer, graph.positions[lo], ahead, heights=(0.2,)).all()


def test_a_path_across_the_steps_goes_up_and_down_them(raised):
    house, _, graph, room = raised
    g = Graph.from_arrays(graph.ids, graph.positions, np.ones(len(graph.ids), dtype=bool), graph.adjacency)
    inside = next(k for k, r in enumerate(graph.rooms) if r == room.id and graph.doorways[k] < 0)
    z = graph.positions[:, 2]
    # the viewpoint on the lower floor nearest the room: its path into the room climbs the steps
    below = min((k for k in range(len(z)) if z[k] < CAMERA_HEIGHT + 0.01 and graph.doorways[k] < 0),
                key=lambda k: np.linalg.norm(graph.positions[k, :2] - graph.positions[inside, :2]))
    up = [g.index[v] for v in g.shortest_path(graph.ids[below], graph.ids[inside])]
    rng = np.random.default_rng(0)
    for path, way in ((up, "up"), (up[::-1], "down")):
        events = path_events(house, graph, path, heading=0.0)
        assert way in [e.kind for e in events]
        texts = [realise(rng, events) for _ in range(20)]
        said = re.compile(rf"\b({way} (the |two |a few )?(small |two )?steps|step {way})\b", re.I)
        assert sum(bool(said.search(t)) for t in texts) >= 16, texts
        assert not any(re.search(r"\b(upstairs|downstairs|stairs|staircase)\b", t, re.I) for t in texts), texts


def test_no_raised_room_unless_asked():
    rooms = [r.floor for seed in range(6) for r in generate_house(np.random.default_rng(seed), 6, 8).rooms]
    assert set(rooms) == {0.0}
