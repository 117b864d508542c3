"""Graph statistics over a batch of houses, house variety, the house schema, instruction words."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from schemas.errors import DataError
from schemas.house import HouseFile
from stages.world.catalog import CATEGORIES, ROOM_TYPES
from stages.world.house import generate_house
from stages.world.instructions import _turn_word, heading_of
from stages.world.navgraph import build_graph
from stages.world.render import Renderer
from stages.world.stage import WorldConfig

MP3D_MEAN_EDGE, MP3D_MEAN_DEGREE = 2.27, 4.06


def test_graph_statistics_match_matterport():
    cfg = WorldConfig()
    lengths, degrees, cats, types = [], [], set(), set()
    for seed in range(10):
        house = generate_house(np.random.default_rng(seed), cfg.min_rooms, cfg.max_rooms)
        graph = build_graph(house, Renderer(house), np.random.default_rng(seed), cfg.viewpoint_spacing,
                            cfg.max_edge_length, cfg.prune_beta)
        assert connected_components(graph.adjacency, directed=False)[0] == 1
        assert set(graph.rooms) == {r.id for r in house.rooms}, "every room has a viewpoint"
        lengths.extend(graph.lengths())
        degrees.extend(graph.adjacency.sum(1))
        cats |= {o.category for o in house.objects}
        types |= {r.type for r in house.rooms}
    assert abs(np.mean(lengths) / MP3D_MEAN_EDGE - 1) < 0.25, np.mean(lengths)
    assert abs(np.mean(degrees) / MP3D_MEAN_DEGREE - 1) < 0.25, np.mean(degrees)
    assert len(cats) >= 30 and len(types) >= 8, (len(cats), types)
    assert cats <= set(CATEGORIES) and types <= set(ROOM_TYPES)


# Seeds of houses whose furniture once cut the graph in two, so that a room lost its viewpoints:
# a bed across a two-door bedroom (the kitchen beyond it was dropped), and a bathroom whose grid
# viewpoints could not see the doorway.
SPLIT_BY_FURNITURE = (1821348441, 2700613425, 428777030)


@pytest.mark.parametrize("seed", SPLIT_BY_FURNITURE)
def test_furniture_never_cuts_a_house_in_two(seed):
    rng = np.random.default_rng(seed)
    house = generate_house(rng, 4, 12)
    graph = build_graph(house, Renderer(house, nthreads=1), rng, 2.0, 4.0, 0.6)
    assert connected_components(graph.adjacency, directed=False)[0] == 1
    assert set(graph.rooms) == {r.id for r in house.rooms}, "every room has a viewpoint"


def test_passage_check_refuses_an_object_that_blocks_a_room():
    from stages.world.furnish import RoomFurnisher
    from stages.world.layout import Door, Room

    room = Room(0, "bedroom", 0.0, 0.0, 5.0, 2.6)
    doors = [Door(0, (0, 1), "y", 0.0, 0.6, 1.5, "door"), Door(1, (0, 2), "y", 0.0, 3.5, 4.4, "door")]
    f = RoomFurnisher(room, doors, 2.6, 10.0, 10.0, np.random.default_rng(0))
    assert f.passable([])
    wall_to_wall = (np.array([2.0, 0.06, 0.0]), np.array([3.0, 2.3, 1.0]))  # leaves a 24 cm gap
    assert not f.passable([wall_to_wall])
    assert f.passable([(np.array([2.0, 0.06, 0.0]), np.array([3.0, 1.5, 1.0]))])  # 1 m to pass


def test_houses_differ_in_layout_and_appearance():
    a, b = (generate_house(np.random.default_rng(s), 4, 8) for s in (1, 2))
    assert [(r.x0, r.y0, r.x1, r.y1) for r in a.rooms] != [(r.x0, r.y0, r.x1, r.y1) for r in b.rooms]
    ta, _ = a.bank.atlas()
    tb, _ = b.bank.atlas()
    assert np.abs(ta[0].astype(int).mean((0, 1)) - tb[0].astype(int).mean((0, 1))).max() > 3
    same = generate_house(np.random.default_rng(1), 4, 8)
    assert np.array_equal(same.soup.tris, a.soup.tris) and np.array_equal(same.bank.atlas()[0], ta)


def test_turn_words_follow_heading_convention():
    assert np.isclose(heading_of(np.zeros(3), np.array([1.0, 0, 0])), np.pi / 2)  # +x is heading 90, to the right
    assert _turn_word(np.pi / 2, 0.5) == "right" and _turn_word(-np.pi / 2, 0.5) == "left"
    assert _turn_word(3.0, 0.5) == "around" and _turn_word(0.1, 0.5) == "straight"


def _minimal() -> dict:
    return {"scan": "proc0000", "split": "train", "source": "procedural", "seed": 1, "ceiling_height": 2.6, "camera_height": 1.5,
            "rooms": [{"id": 0, "type": "kitchen", "bbox": [0, 0, 3, 3], "polygon": [[0, 0], [3, 0], [3, 3], [0, 3]]}],
            "doors": [], "objects": [{"id": 1, "category": "sink", "mpcat40": "sink", "mpcat40_index": 15, "room": 0,
                                      "center": [1, 1, 1], "size": [0.5, 0.5, 0.2], "yaw": 0.0}],
            "viewpoints": [{"id": "ab12", "room": 0, "doorway": -1, "position": [1, 2, 1.5], "views": [[1]] + [[]] * 35}],
            "pano": {"width": 128, "height": 64}}


def test_house_schema_round_trip_and_errors(tmp_path):
    path = tmp_path / "h.json"
    path.write_text(json.dumps(_minimal()))
    house = HouseFile.load(path)
    (tmp_path / "again.json").write_text(house.dumps())
    assert HouseFile.load(tmp_path / "again.json") == house
    for mutate, field in [(lambda d: d["viewpoints"][0].update(views=[[]] * 35), "views"),
                          (lambda d: d["viewpoints"][0].update(id="a_b"), "id"),
                          (lambda d: d["viewpoints"][0]["views"].__setitem__(3, [9]), "views[3]"),
                          (lambda d: d["objects"].append(dict(d["objects"][0])), "id"),
                          (lambda d: d.update(scan="bad/scan"), "scan"),
                          # strict types: nothing is coerced
                          (lambda d: d.update(camera_height="1.5"), "camera_height"),
                          (lambda d: d["objects"][0].update(id="1"), "objects.0.id"),
                          (lambda d: d["viewpoints"][0].update(position=["1", 2, 1.5]), "viewpoints.0.position.0")]:
        data = _minimal()
        mutate(data)
        path.write_text(json.dumps(data))
        with pytest.raises(DataError) as err:
            HouseFile.load(path)
        assert field in str(err.value) and str(path) in str(err.value)


def test_layouts_are_valid_for_every_room_count():
    from stages.world.layout import _connected, make_layout

    for seed in range(300):
        n = 4 + seed % 9
        layout = make_layout(np.random.default_rng(seed), n)
        assert 4 <= len(layout.rooms) <= n and _connected(len(layout.rooms), layout.doors)
        area = sum(r.area for r in layout.rooms)
        assert abs(area - layout.width * layout.depth) < 1e-6, "rooms tile the footprint"
        assert sum(d.kind == "front" for d in layout.doors) <= 1
