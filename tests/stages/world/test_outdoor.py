"""Outdoor places (stages/world/outdoor.py) and the sky and ground the renderer shows outside."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from stages.world import outdoor
from stages.world.house import generate_house
from stages.world.layout import EPS, make_layout
from stages.world.navgraph import build_graph
from stages.world.render import Renderer, equirect_directions, sky_colour

PLACES = ("porch", "patio", "yard", "garage")


@pytest.fixture
def always(monkeypatch):
    """Every outdoor place drawn, and a pool in every yard that has room for one."""
    for k in outdoor.SHARES:
        monkeypatch.setitem(outdoor.SHARES, k, 1.0)
    monkeypatch.setattr(outdoor, "POOL_SHARE", 1.0)


def _house_with(places: set[str], shares: dict[str, float]):
    """(house, renderer, graph) of the first seed whose house has viewpoints in all of ``places``."""
    mp = pytest.MonkeyPatch()
    for k, v in shares.items():
        mp.setitem(outdoor.SHARES, k, v)
    mp.setattr(outdoor, "POOL_SHARE", 1.0)
    try:
        for seed in range(30):
            house = generate_house(np.random.default_rng(seed), 6, 9, outdoor=True)
            if not places <= {r.type for r in house.rooms}:
                continue
            renderer = Renderer(house, nthreads=1)
            graph = build_graph(house, renderer, np.random.default_rng(0), 2.0, 4.0, 0.6)
            if places <= {house.rooms[r].type for i, r in enumerate(graph.rooms) if graph.doorways[i] < 0}:
                return house, renderer, graph
    finally:
        mp.undo()
    raise AssertionError(f"no house of 30 seeds has viewpoints in all of {sorted(places)}")


@pytest.fixture(scope="module")
def outdoor_house():
    return _house_with({"yard", "patio"}, {"porch": 0.0, "garage": 0.0, "patio": 1.0, "yard": 1.0})


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 - EPS and b.x0 < a.x1 - EPS and a.y0 < b.y1 - EPS and b.y0 < a.y1 - EPS


def test_places_lie_outside_the_footprint_against_its_far_walls(always):
    seen = set()
    for seed in range(30):
        rng = np.random.default_rng(seed)
        lay = make_layout(rng, int(rng.integers(4, 13)))
        n_indoor = len(lay.rooms)
        added = outdoor.attach(rng, lay)
        seen |= {r.type for r in added}
        assert [r.id for r in lay.rooms] == list(range(len(lay.rooms)))
        assert [d.id for d in lay.doors] == list(range(len(lay.doors)))
        for r in added:
            # never on the x = 0 or y = 0 sides, where the stair halls go
            assert r.x0 >= lay.width - EPS or r.y0 >= lay.depth - EPS
            assert r.x0 >= -EPS and r.y0 >= -EPS
            assert all(not _overlap(r, o) for o in lay.rooms if o.id != r.id)
            doors = [d for d in lay.doors if r.id in d.rooms]
            assert len(doors) == 1 and doors[0].rooms[0] < n_indoor
            d = doors[0]
            assert d.coord == (lay.width if d.axis == "x" else lay.depth)
        assert sum(d.kind == "front" for d in lay.doors) <= 1
    assert seen == set(PLACES)
    # upper levels: a balcony at most
    rng = np.random.default_rng(3)
    lay = make_layout(rng, 8)
    assert {r.type for r in outdoor.attach(rng, lay, level=1)} <= {"balcony"}


def test_an_outdoor_view_shows_sky_and_ground(outdoor_house):
    house, renderer, graph = outdoor_house
    for kind in ("yard", "patio"):
        vp = next(i for i, r in enumerate(graph.rooms) if house.rooms[r].type == kind and graph.doorways[i] < 0)
        f = renderer.pano(graph.positions[vp], 128, 64)
        top, bottom = slice(0, 32), slice(32, 64)
        miss = f.depth == 0
        assert miss[top].mean() > 0.5  # open sky above
        sky = f.rgb[top][miss[top]].astype(int)
        assert (sky.sum(-1) > 300).all() and (sky[:, 2] > sky[:, 0]).all()  # blue-ish, not black
        assert (f.sem[miss] == 0).all() and (f.inst[miss] == 0).all()
        assert miss[bottom].mean() < 0.05  # the ground below
        assert np.array_equal(f.rgb[miss], sky_colour(equirect_directions(128, 64))[miss])


def test_outdoor_places_have_viewpoints_joined_to_the_house(outdoor_house):
    house, _, graph = outdoor_house
    # the porch and the garage (the patio and yard: the fixture's house)
    _, _, other = _house_with({"porch", "garage"}, {k: 1.0 for k in outdoor.SHARES})
    for g in (graph, other):
        assert connected_components(csr_matrix(g.adjacency), directed=False)[0] == 1
    pools = [o for o in house.objects if o.category == "pool"]
    assert pools  # the fixture's yard has one
    for o in pools:  # no viewpoint on the water
        on = (graph.positions[:, 0] > o.lo[0]) & (graph.positions[:, 0] < o.hi[0]) & \
             (graph.positions[:, 1] > o.lo[1]) & (graph.positions[:, 1] < o.hi[1])
        assert not on.any()


def test_closed_rooms_show_no_sky():
    house = generate_house(np.random.default_rng(5), 5, 7)
    assert not any(r.type in PLACES for r in house.rooms) and (house.soup.room >= 0).all()
    renderer = Renderer(house, nthreads=1)
    graph = build_graph(house, renderer, np.random.default_rng(0), 2.0, 4.0, 0.6)
    for p in graph.positions:
        assert (renderer.pano(p, 64, 32).depth > 0).all()


def test_indoor_rooms_away_from_outdoor_doors_stay_closed(outdoor_house):
    house, renderer, graph = outdoor_house
    hosts = {d.rooms[0] for d in house.doors if d.rooms[1] >= 0 and house.rooms[d.rooms[1]].type in PLACES}
    outs = {r.id for r in house.rooms if r.type in PLACES}
    closed = [i for i, r in enumerate(graph.rooms) if r not in hosts | outs and graph.doorways[i] < 0
              and house.rooms[r].type in ("bathroom", "closet", "bedroom")]
    assert closed
    for i in closed:
        assert (renderer.pano(graph.positions[i], 64, 32).depth == 0).mean() < 0.05


def test_the_same_seed_gives_the_same_outdoor_house():
    a = generate_house(np.random.default_rng(11), 5, 8, outdoor=True)
    b = generate_house(np.random.default_rng(11), 5, 8, outdoor=True)
    assert [r.type for r in a.rooms] == [r.type for r in b.rooms]
    assert np.array_equal(a.soup.tris, b.soup.tris) and np.array_equal(a.bank.atlas()[0], b.bank.atlas()[0])
    fa = Renderer(a, nthreads=1).pano((a.layout.width / 2, a.layout.depth / 2, 1.5), 64, 32)
    fb = Renderer(b, nthreads=1).pano((a.layout.width / 2, a.layout.depth / 2, 1.5), 64, 32)
    assert np.array_equal(fa.rgb, fb.rgb) and np.array_equal(fa.depth, fb.depth)
    # without outdoor places: no outdoor room and nothing outside the rooms (no ground plane)
    c = generate_house(np.random.default_rng(11), 5, 8)
    assert not any(r.type in PLACES for r in c.rooms) and (c.soup.room >= 0).all()


def test_the_sky_is_bluer_up_high_and_never_black():
    d = np.array([[0, 1, 0], [0, 0, 1], [0, 0.995, -0.0998]], np.float32)
    horizon, zenith, below = sky_colour(d).astype(int)
    assert zenith[2] > zenith[0] + 80 and horizon.sum() > zenith.sum() and below.sum() > 400
