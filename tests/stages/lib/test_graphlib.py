"""The graph library against brute force: every simple path enumerated, no networkx."""
from __future__ import annotations

import itertools
import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from schemas.errors import DataError
from stages.lib.graphlib import Graph, NoPathError, betweenness, betweenness_centrality, read_graph
from stages.lib.graphlib.betweenness import _dag_dependencies, _Tight, _tree_dependencies

# -- brute force ---------------------------------------------------------------------------


def simple_paths(adj: dict[str, dict[str, float]], s: str, t: str) -> list[tuple[float, list[str]]]:
    out = []

    def walk(path: list[str], length: float) -> None:
        u = path[-1]
        if u == t:
            out.append((length, list(path)))
            return
        for x, w in adj[u].items():
            if x not in path:
                path.append(x)
                walk(path, length + w)
                path.pop()

    walk([s], 0.0)
    return out


def adjacency(ids, edges, weighted=True) -> dict[str, dict[str, float]]:
    adj = {v: {} for v in ids}
    for a, b, w in edges:
        adj[a][b] = adj[b][a] = float(w) if weighted else 1.0
    return adj


def brute_shortest(adj, s, t) -> tuple[float, list[list[str]]]:
    paths = simple_paths(adj, s, t)
    if not paths:
        return math.inf, []
    best = min(length for length, _ in paths)
    return best, [p for length, p in paths if math.isclose(length, best, rel_tol=1e-9)]


def brute_betweenness(ids, edges, weighted=True) -> np.ndarray:
    """The definition itself: sum over pairs of the share of shortest paths through v."""
    adj = adjacency(ids, edges, weighted)
    n = len(ids)
    bc = dict.fromkeys(ids, 0.0)
    for s, t in itertools.combinations(ids, 2):
        _, paths = brute_shortest(adj, s, t)
        for v in ids:
            if paths and v not in (s, t):
                bc[v] += sum(v in p for p in paths) / len(paths)
    scale = 2.0 / ((n - 1) * (n - 2)) if n > 2 else 0.0
    return np.array([bc[v] * scale for v in ids])


def random_graph(seed: int, kind: str) -> tuple[list[str], list[tuple[str, str, float]]]:
    """kind: 'float' (unique shortest paths), 'int' (many equal-length ties), 'sparse'
    (disconnected pieces and isolated nodes)."""
    rng = random.Random(seed)
    n = rng.randint(3, 7)
    ids = [f"n{i}" for i in rng.sample(range(100), n)]
    p = {"float": 0.5, "int": 0.6, "sparse": 0.2}[kind]
    edges = []
    for a, b in itertools.combinations(ids, 2):
        if rng.random() < p:
            w = rng.randint(1, 3) if kind == "int" else round(rng.uniform(0.5, 3.0), 6)
            edges.append((a, b, w))
    return ids, edges


CASES = [(seed, kind) for kind in ("float", "int", "sparse") for seed in range(40)]


# -- betweenness ---------------------------------------------------------------------------


@pytest.mark.parametrize("weighted", [True, False])
def test_betweenness_matches_brute_force_on_random_graphs(weighted):
    for seed, kind in CASES:
        ids, edges = random_graph(seed, kind)
        got = Graph.from_edges(ids, edges).betweenness(weighted)
        np.testing.assert_allclose(got, brute_betweenness(ids, edges, weighted), rtol=0, atol=1e-12,
                                   err_msg=f"seed {seed}, {kind}, weighted={weighted}")


def test_random_cases_cover_both_accumulation_passes():
    # The tree pass (unique paths) and the general DAG pass (ties) must both be checked above.
    kinds = {_Tight(Graph.from_edges(*random_graph(seed, kind)), True).is_tree for seed, kind in CASES}
    assert kinds == {True, False}


def path_graph(n: int, w: float = 1.0) -> Graph:
    ids = [f"p{i}" for i in range(n)]
    return Graph.from_edges(ids, [(a, b, w) for a, b in zip(ids, ids[1:])])


def cycle_graph(n: int) -> Graph:
    ids = [f"c{i}" for i in range(n)]
    return Graph.from_edges(ids, [(ids[i], ids[(i + 1) % n], 1.0) for i in range(n)])


def test_betweenness_hand_worked_examples():
    # Path of 5: the middle node lies on 4 of the 10 pairs, its neighbours on 3; scale 1/6.
    np.testing.assert_allclose(path_graph(5, 2.5).betweenness(), [0, 0.5, 2 / 3, 0.5, 0], atol=1e-15)
    # Star: the centre is on every one of the 6 leaf pairs: normalised 1.
    star = Graph.from_edges(list("cabde"), [("c", x, 1.0 + i) for i, x in enumerate("abde")])
    np.testing.assert_allclose(star.betweenness(), [1, 0, 0, 0, 0], atol=1e-15)
    # Cycle of 6: 1 pair at distance 2 plus half of 2 opposite pairs = 2 per node; scale 1/10.
    np.testing.assert_allclose(cycle_graph(6).betweenness(), [0.2] * 6, atol=1e-15)
    # Cycle of 4: only the opposite pair, half of the time: 1/2 * 1/3.
    np.testing.assert_allclose(cycle_graph(4).betweenness(), [1 / 6] * 4, atol=1e-15)


@pytest.mark.parametrize("ac, expected_b", [
    (3.0, 1.0),              # a-b-c is the only shortest path
    (2.0, 0.5),              # a tie: a-c and a-b-c both have length 2
    (2.0 * (1 + 1e-12), 0.5),  # within the 1e-9 relative tolerance: still a tie
    (2.0 * (1 + 1e-6), 1.0),   # outside it: a-b-c is strictly shorter
    (1.5, 0.0),              # the direct edge wins
])
def test_weighted_ties_and_tolerance(ac, expected_b):
    g = Graph.from_edges(["a", "b", "c"], [("a", "b", 1.0), ("b", "c", 1.0), ("a", "c", ac)])
    np.testing.assert_allclose(g.betweenness(), [0, expected_b, 0], atol=1e-15)
    assert g.betweenness(weighted=False)[1] == 0.0  # by hops the direct edge always wins


def test_betweenness_small_and_degenerate_graphs():
    assert Graph.from_edges([], []).betweenness().shape == (0,)
    assert Graph.from_edges(["a"], []).betweenness().tolist() == [0.0]
    assert Graph.from_edges(["a", "b"], [("a", "b", 1.0)]).betweenness().tolist() == [0.0, 0.0]
    assert Graph.from_edges(["a", "b", "c"], []).betweenness().tolist() == [0.0, 0.0, 0.0]
    # Two components plus an isolated node: n counts every node, the isolated one included.
    g = Graph.from_edges(list("abcdefg"), [("a", "b", 1), ("b", "c", 1), ("d", "e", 1), ("e", "f", 1)])
    np.testing.assert_allclose(g.betweenness(), [0, 1 / 15, 0, 0, 1 / 15, 0, 0], atol=1e-15)


def test_batch_gives_the_same_bits_as_one_graph_at_a_time(monkeypatch):
    graphs = [Graph.from_edges(*random_graph(seed, kind)) for seed, kind in CASES[::7]]
    graphs.append(path_graph(30, 0.7))
    singles = {w: [g.betweenness(w) for g in graphs] for w in (True, False)}
    # One batch on one thread, then many small batches (tree and DAG graphs mixed) on threads.
    for chunk, threads in ((10**9, 1), (200, 2), (200, 3)):
        monkeypatch.setattr(betweenness, "CHUNK_PAIRS", chunk)
        for weighted in (True, False):
            batch = betweenness_centrality(graphs, weighted, threads=threads)
            assert len(batch) == len(graphs)
            for single, b in zip(singles[weighted], batch):
                assert np.array_equal(b, single)


# -- shortest paths and components ---------------------------------------------------------


def test_shortest_paths_match_brute_force():
    for seed, kind in CASES[::3]:
        ids, edges = random_graph(seed, kind)
        g = Graph.from_edges(ids, edges)
        for weighted in (True, False):
            adj = adjacency(ids, edges, weighted)
            dist = g.distances(weighted)
            for s, t in itertools.product(ids, ids):
                i, j = g.index[s], g.index[t]
                if s == t:
                    assert dist[i, j] == 0 and g.shortest_path(s, t, weighted) == [s]
                    continue
                best, paths = brute_shortest(adj, s, t)
                if not paths:
                    assert dist[i, j] == math.inf
                    with pytest.raises(NoPathError):
                        g.shortest_path(s, t, weighted)
                    continue
                assert math.isclose(dist[i, j], best, rel_tol=1e-12)
                assert g.shortest_path(s, t, weighted) in paths
            for s in ids:
                d1, p1 = g.single_source(s, weighted)
                np.testing.assert_array_equal(d1, dist[g.index[s]])
                np.testing.assert_array_equal(p1, g.predecessors(weighted)[g.index[s]])


def test_single_source_before_all_pairs_is_dijkstra():
    ids, edges = random_graph(3, "float")
    g = Graph.from_edges(ids, edges)
    d, pred = g.single_source(ids[0])
    assert not g._paths  # nothing cached: a single query does not pay for all pairs
    np.testing.assert_allclose(d, g.distances()[0], rtol=1e-12)
    for j, t in enumerate(ids[1:], start=1):
        if np.isfinite(d[j]):
            path, k = [j], j
            while k != 0:
                k = int(pred[k])
                path.append(k)
            assert math.isclose(g.path_length([ids[x] for x in reversed(path)]), d[j], rel_tol=1e-12)


def test_path_length_and_edges():
    g = path_graph(4, 1.5)
    assert g.path_length(["p0", "p1", "p2", "p3"]) == 4.5
    with pytest.raises(KeyError):
        g.path_length(["p0", "p2"])
    assert g.edges() == [("p0", "p1", 1.5), ("p1", "p2", 1.5), ("p2", "p3", 1.5)]
    assert g.num_edges == 3 and g.neighbors("p1") == ["p0", "p2"]
    assert g.degrees().tolist() == [1, 2, 2, 1]


def test_components_match_union_find():
    for seed in range(30):
        ids, edges = random_graph(seed, "sparse")
        parent = {v: v for v in ids}

        def find(v):
            while parent[v] != v:
                v = parent[v]
            return v

        for a, b, _ in edges:
            parent[find(a)] = find(b)
        groups: dict[str, list[str]] = {}
        for v in ids:
            groups.setdefault(find(v), []).append(v)
        assert Graph.from_edges(ids, edges).components() == sorted(sorted(c) for c in groups.values())


def test_subgraph_keeps_induced_edges():
    g = cycle_graph(6)
    sub = g.subgraph(["c0", "c1", "c2", "c4"])
    assert sub.ids == ("c0", "c1", "c2", "c4")
    assert sub.edges() == [("c0", "c1", 1.0), ("c1", "c2", 1.0)]
    assert sub.components() == [["c0", "c1", "c2"], ["c4"]]
    # Built from the parent's arrays without __init__'s checks: the same graph as one built
    # through them from the induced edges, positions kept.
    for seed in range(10):
        ids, edges = random_graph(seed, "sparse")
        pos = np.random.default_rng(seed).normal(size=(len(ids), 3))
        g = Graph.from_edges(ids, edges, pos)
        keep = [v for k, v in enumerate(ids) if k % 3]
        sub = g.subgraph(reversed(keep))
        ref = Graph.from_edges(keep, [(a, b, w) for a, b, w in edges if a in keep and b in keep])
        assert sub.ids == ref.ids and sub.edges() == ref.edges() and (sub.weights != ref.weights).nnz == 0
        assert np.array_equal(sub.positions, pos[[k for k, v in enumerate(ids) if k % 3]])
        assert sub.components() == ref.components()


def test_graph_rejects_bad_weights():
    with pytest.raises(ValueError, match="symmetric"):
        Graph(["a", "b"], np.array([[0, 1.0], [2.0, 0]]))
    with pytest.raises(ValueError, match="positive"):
        Graph.from_edges(["a", "b"], [("a", "b", -1.0)])
    with pytest.raises(ValueError, match="unique"):
        Graph(["a", "a"], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="twice"):
        Graph.from_edges(["a", "b"], [("a", "b", 1.0), ("b", "a", 1.0)])
    with pytest.raises(ValueError, match="self-loop"):
        Graph.from_edges(["a", "b"], [("a", "a", 1.0)])


# -- from connectivity ---------------------------------------------------------------------

ROT = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]


def record(i: int, pos, unobstructed, included=True) -> dict:
    x, y, z = pos
    pose = [ROT[0], ROT[1], ROT[2], x, ROT[3], ROT[4], ROT[5], y, ROT[6], ROT[7], ROT[8], z, 0, 0, 0, 1]
    return {"image_id": f"vp{i:02d}", "pose": pose, "included": included,
            "visible": list(unobstructed), "unobstructed": list(unobstructed), "height": 1.5}


def square_house() -> list[dict]:
    """Four corners of a 3 x 4 rectangle joined around it, plus an excluded centre viewpoint."""
    pos = [(0, 0, 1.5), (3, 0, 1.5), (3, 4, 1.5), (0, 4, 1.5), (1.5, 2, 1.5)]
    edges = {(0, 1), (1, 2), (2, 3), (3, 0), (0, 4), (2, 4)}
    n = len(pos)
    unob = [[(i, j) in edges or (j, i) in edges for j in range(n)] for i in range(n)]
    return [record(i, pos[i], unob[i], included=i != 4) for i in range(n)]


def test_graph_from_connectivity_uses_included_viewpoints_and_euclidean_weights(tmp_path):
    path = tmp_path / "house-1_connectivity.json"
    path.write_text(json.dumps(square_house()))
    scan, g = read_graph(path)
    assert scan == "house-1" and g.ids == ("vp00", "vp01", "vp02", "vp03")
    assert g.edges() == [("vp00", "vp01", 3.0), ("vp00", "vp03", 4.0), ("vp01", "vp02", 4.0),
                         ("vp02", "vp03", 3.0)]
    assert g.positions[2].tolist() == [3.0, 4.0, 1.5]
    assert g.distances()[0, 2] == 7.0
    # The same graph from plain dicts (no file).
    assert Graph.from_connectivity(square_house()).edges() == g.edges()


def bad(mutate) -> list[dict]:
    records = square_house()
    mutate(records)
    return records


@pytest.mark.parametrize("mutate, rec, field", [
    (lambda r: r[1]["unobstructed"].__setitem__(0, False), 0, "unobstructed[1]"),
    (lambda r: r[2]["pose"].__setitem__(7, math.nan), 2, "pose"),
    (lambda r: r[3]["unobstructed"].pop(), 3, "unobstructed"),
    (lambda r: r[0]["unobstructed"].__setitem__(0, True), 0, "unobstructed"),
    (lambda r: r[1]["pose"].__setitem__(3, 0.0), 0, "pose"),  # vp01 moved onto vp00
])
def test_bad_connectivity_names_file_record_and_field(tmp_path, mutate, rec, field):
    path = tmp_path / "house_connectivity.json"
    path.write_text(json.dumps(bad(mutate)))
    with pytest.raises(DataError) as err:
        read_graph(path)
    assert (err.value.file, err.value.record, err.value.field) == (str(path), rec, field)
    assert str(path) in str(err.value)


def test_bad_arrays_name_file_record_and_field():
    pos = np.zeros((3, 3))
    pos[:, 0] = [0, 1, 2]
    unob = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=bool)
    inc = np.ones(3, dtype=bool)
    ids = ["a", "b", "c"]
    assert Graph.from_arrays(ids, pos, inc, unob).num_edges == 2
    asym = unob.copy()
    asym[0, 1] = False
    with pytest.raises(DataError) as err:
        Graph.from_arrays(ids, pos, inc, asym, file="x.json")
    assert (err.value.file, err.value.record, err.value.field) == ("x.json", 0, "unobstructed[1]")
    nan = pos.copy()
    nan[2, 1] = math.nan
    with pytest.raises(DataError) as err:
        Graph.from_arrays(ids, nan, inc, unob, file="x.json")
    assert (err.value.record, err.value.field) == (2, "pose")
    with pytest.raises(DataError) as err:
        Graph.from_arrays(ids, pos, inc, [[False, True, False], [True, False], [False, True, False]])
    assert (err.value.record, err.value.field) == (1, "unobstructed")


@pytest.mark.parametrize("name, text, match", [
    ("empty_connectivity.json", "", "empty file"),
    ("a_b_connectivity.json", "[]", "not a plain name"),
    ("house_connectivity.json", "[]", "non-empty"),
    ("house_connectivity.json", "{", "malformed JSON"),
])
def test_bad_files_stop_with_a_data_error(tmp_path, name, text, match):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(DataError, match=match) as err:
        read_graph(path)
    assert err.value.file == str(path)


def test_real_graphs_have_unique_weighted_shortest_paths(shared_data: Path):
    # Float distances between scanned viewpoints never tie: the fast tree pass is the one the
    # real houses take, and its results agree with the general pass.
    paths = sorted((shared_data / "mp3d" / "connectivity").glob("*_connectivity.json"))[:6]
    graphs = [read_graph(p)[1] for p in paths]
    # The tightness test reads rows of the distance matrix as columns: it must be symmetric.
    assert all((g.distances() == g.distances().T).all() for g in graphs)
    tight = [_Tight(g, True) for g in graphs]
    assert all(t.is_tree for t in tight)
    for tree, dag in zip(_tree_dependencies(tight), _dag_dependencies(tight)):
        np.testing.assert_allclose(tree, dag, rtol=1e-12, atol=1e-9)
