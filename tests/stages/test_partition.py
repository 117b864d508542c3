"""Rooms from betweenness: partition invariants, the stage, the folder command, real houses."""
from __future__ import annotations

import itertools
import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from pipeline.stage import TaskContext
from schemas.errors import DataError
from schemas.rooms import load_rooms
from stages.lib.graphlib import Graph, read_graph
from stages.partition.stage import PartitionConfig, PartitionStage, partition_folder, partition_graph

ROT = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]


def random_graph(seed: int) -> Graph:
    rng = random.Random(seed)
    n = rng.randint(5, 40) if seed % 2 else rng.randint(5, 12)
    ids = [f"v{i:03d}" for i in range(n)]
    edges = [(a, b, rng.choice([1.0, 2.0, rng.uniform(0.5, 3)]))
             for a, b in itertools.combinations(ids, 2) if rng.random() < 3.0 / n]
    return Graph.from_edges(ids, edges)


def check_partition(g: Graph, fraction: float) -> None:
    from tests.stages.lib.test_graphlib import brute_betweenness

    rooms = partition_graph("house", g, fraction)
    bc = rooms.betweenness
    if g.n <= 12:  # the definition itself (all simple paths) is too slow beyond that
        reference = brute_betweenness(list(g.ids), g.edges())
        assert np.allclose([bc[v] for v in g.ids], reference, atol=1e-12)
    assert list(bc) == list(g.ids)
    assert len(rooms.key_nodes) == math.ceil(round(fraction * g.n, 9))
    key = set(rooms.key_nodes)
    lowest_key = min((bc[v] for v in key), default=1.0)
    assert lowest_key >= max((bc[v] for v in set(g.ids) - key), default=0.0) - 1e-12
    members = [v for room in rooms.rooms for v in room]
    assert sorted(members + rooms.key_nodes) == sorted(g.ids)
    label = {v: r for r, room in enumerate(rooms.rooms) for v in room}
    for a, b, _ in g.edges():
        if a in label and b in label:
            assert label[a] == label[b]  # no edge joins two rooms
    for room in rooms.rooms:
        assert room == sorted(room)
        assert len(g.subgraph(room).components()) == 1  # each room is connected
    assert rooms.rooms == sorted(rooms.rooms)


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.25, 1.0])
def test_partition_invariants_on_random_graphs(fraction):
    for seed in range(25):
        check_partition(random_graph(seed), fraction)


def test_key_node_count_is_ceil_without_float_noise():
    ids = [f"p{i:02d}" for i in range(30)]
    g = Graph.from_edges(ids, [(a, b, 1.0) for a, b in zip(ids, ids[1:])])
    assert len(partition_graph("h", g, 0.1).key_nodes) == 3  # 0.1 * 30 is 3.0000000000000004
    assert len(partition_graph("h", g, 0.11).key_nodes) == 4


def test_equal_betweenness_is_broken_by_image_id():
    # Every node of a cycle has the same betweenness, up to summation order.
    ids = ["f", "b", "e", "a", "d", "c", "h", "g", "j", "i"]
    g = Graph.from_edges(ids, [(ids[i], ids[(i + 1) % 10], 1.3) for i in range(10)])
    assert np.ptp(g.betweenness()) < 1e-12
    assert partition_graph("h", g, 0.2).key_nodes == ["a", "b"]


def test_two_rooms_joined_by_a_doorway():
    # Two 3x3 grids of viewpoints whose facing sides meet at one doorway node: the key node.
    ids, edges = [], []
    for side, x0 in (("l", 0), ("r", 4)):
        for i, j in itertools.product(range(3), range(3)):
            ids.append(f"{side}{i}{j}")
        for i, j in itertools.product(range(3), range(3)):
            if i < 2:
                edges.append((f"{side}{i}{j}", f"{side}{i + 1}{j}", 1.0))
            if j < 2:
                edges.append((f"{side}{i}{j}", f"{side}{i}{j + 1}", 1.0))
    ids.append("door")
    edges += [(f"l2{j}", "door", 1.0) for j in range(3)] + [("door", f"r0{j}", 1.0) for j in range(3)]
    rooms = partition_graph("h", Graph.from_edges(ids, edges), 0.05)
    assert rooms.key_nodes == ["door"]
    assert rooms.rooms == [sorted(i for i in ids if i[0] == "l"), sorted(i for i in ids if i[0] == "r")]


def entry(i: int, pos, unob) -> dict:
    x, y, z = pos
    pose = [1.0, 0, 0, x, 0, 1.0, 0, y, 0, 0, 1.0, z, 0, 0, 0, 1]
    return {"image_id": f"vp{i:02d}", "pose": pose, "included": True,
            "visible": unob, "unobstructed": unob, "height": 1.5}


def write_house(folder: Path, scan: str, n: int) -> Path:
    """A corridor of n viewpoints 2 m apart."""
    unob = [[abs(i - j) == 1 for j in range(n)] for i in range(n)]
    path = folder / f"{scan}_connectivity.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([entry(i, (2.0 * i, 0.0, 1.5), unob[i]) for i in range(n)]))
    return path


def test_partition_folder_writes_one_rooms_file_per_house(tmp_path):
    src = tmp_path / "connectivity"
    write_house(src, "alpha", 5)
    write_house(src, "beta", 12)
    rows = partition_folder(src, tmp_path / "out")
    assert rows == [{"scan": "alpha", "nodes": 5, "key_nodes": 1, "rooms": 2},
                    {"scan": "beta", "nodes": 12, "key_nodes": 2, "rooms": 2}]
    alpha = load_rooms(tmp_path / "out" / "rooms" / "alpha.json")
    assert alpha.key_nodes == ["vp02"] and alpha.rooms == [["vp00", "vp01"], ["vp03", "vp04"]]
    assert sorted(p.name for p in (tmp_path / "out" / "rooms").iterdir()) == ["alpha.json", "beta.json"]


def test_partition_folder_leaves_nothing_when_a_house_is_bad(tmp_path):
    src = tmp_path / "connectivity"
    write_house(src, "alpha", 5)
    bad = write_house(src, "beta", 5)
    records = json.loads(bad.read_text())
    records[3]["unobstructed"][2] = False
    bad.write_text(json.dumps(records))
    with pytest.raises(DataError) as err:
        partition_folder(src, tmp_path / "out")
    assert (err.value.file, err.value.record, err.value.field) == (str(bad), 2, "unobstructed[3]")
    assert not (tmp_path / "out").exists()
    with pytest.raises(DataError, match="no \\*_connectivity.json"):
        partition_folder(tmp_path / "nothing-here", tmp_path / "out")


@pytest.mark.parametrize("bad_size", [5, 9])
def test_partition_folder_in_processes_reports_a_bad_house_from_either(tmp_path, bad_size):
    # The largest file stays in this process and the next goes to the forked child, so a bad
    # house of 9 viewpoints is read here and one of 5 in the child: both errors must arrive
    # whole, and neither may leave output.
    src = tmp_path / "connectivity"
    write_house(src, "alpha", 9 if bad_size == 5 else 5)
    bad = write_house(src, "beta", bad_size)
    records = json.loads(bad.read_text())
    records[3]["unobstructed"][2] = False
    bad.write_text(json.dumps(records))
    with pytest.raises(DataError) as err:
        partition_folder(src, tmp_path / "out", workers=2)
    assert (err.value.file, err.value.record, err.value.field) == (str(bad), 2, "unobstructed[3]")
    assert not (tmp_path / "out").exists()


def test_partition_folder_gives_the_same_files_in_one_process_or_three(tmp_path):
    src = tmp_path / "connectivity"
    for k, n in enumerate([4, 12, 7, 5, 9]):
        write_house(src, f"h{k}", n)
    one = partition_folder(src, tmp_path / "one", workers=1)
    three = partition_folder(src, tmp_path / "three", workers=3)
    assert one == three and [r["scan"] for r in one] == ["h0", "h1", "h2", "h3", "h4"]
    for k in range(5):
        name = f"rooms/h{k}.json"
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "three" / name).read_bytes()


class _Config:
    seed = 0
    partition = PartitionConfig(key_node_fraction=0.2)


def test_partition_stage_runs_one_task_per_house(tmp_path):
    root = tmp_path / "dataset"
    write_house(root / "connectivity", "h1", 10)
    write_house(root / "connectivity", "h2", 4)
    stage = PartitionStage(_Config())
    assert stage.tasks(root) == ["h1", "h2"]
    assert stage.inputs(root, "h1") == [root / "connectivity" / "h1_connectivity.json"]
    ctx = TaskContext(stage="partition", task="h1", root=root, staging=tmp_path / "staging", seed=1)
    stats = stage.run(ctx)
    assert stats == {"nodes": 10.0, "key_nodes": 2.0, "rooms": 2.0}
    rooms = load_rooms(tmp_path / "staging" / "rooms" / "h1.json")
    assert rooms.key_node_fraction == 0.2 and len(rooms.key_nodes) == 2
    # Byte-identical on a rerun, and the same as the folder command writes.
    first = (tmp_path / "staging" / "rooms" / "h1.json").read_bytes()
    stage.run(ctx)
    assert (tmp_path / "staging" / "rooms" / "h1.json").read_bytes() == first
    partition_folder(root / "connectivity", tmp_path / "cli", key_node_fraction=0.2)
    assert (tmp_path / "cli" / "rooms" / "h1.json").read_bytes() == first


def test_config_rejects_unknown_keys_and_bad_fractions():
    with pytest.raises(ValueError):
        PartitionConfig(key_node_fraction=1.5)
    with pytest.raises(ValueError):
        PartitionConfig(fraction=0.1)


def test_real_houses_partition_and_cover_every_node(shared_data: Path, tmp_path):
    src = shared_data / "mp3d" / "connectivity"
    rows = partition_folder(src, tmp_path)
    assert len(rows) == 90
    for row in rows:
        rooms = load_rooms(tmp_path / "rooms" / f"{row['scan']}.json")
        entries = json.loads((src / f"{row['scan']}_connectivity.json").read_text())
        included = {e["image_id"] for e in entries if e["included"]}
        covered = set(rooms.key_nodes).union(*map(set, rooms.rooms))
        assert covered == included == set(rooms.betweenness)
        assert len(rooms.key_nodes) == math.ceil(round(0.1 * len(included), 9))
    # The per-house result equals the batched one the folder command computed.
    scan, g = read_graph(src / f"{rows[0]['scan']}_connectivity.json")
    assert partition_graph(scan, g) == load_rooms(tmp_path / "rooms" / f"{scan}.json")
