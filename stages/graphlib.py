"""Navigation graphs: shortest paths, components and betweenness centrality (no networkx).

Nodes are the ``included`` viewpoints of a house, edges its navigable (``unobstructed``) pairs,
weighted by Euclidean distance. All-pairs distances and predecessors come from scipy's
Floyd-Warshall (C, and cheaper than per-source Dijkstra on graphs of a few hundred nodes) and
are cached, because trajectory sampling, metrics and candidate views ask for many paths.

Betweenness is Brandes' algorithm run for all sources of a whole batch of graphs at once: the
shortest-path DAG of every source is the set of "tight" edges (u, v) with
d(s, u) + w(u, v) == d(s, v), and the counting and accumulation passes walk those DAGs level by
level with array operations, so the Python loop runs once per level (tens), not once per node.
When no two shortest paths tie (always, with real float distances) every DAG is a tree and a
cheaper pass counts subtree sizes; ties (hop counts, integer weights) take the general pass.
Many graphs are split into cache-sized batches that run on a few threads.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from schemas.connectivity import ConnectivityEntry, check_unobstructed, load_connectivity, validate_entries
from schemas.errors import DataError

RTOL = 1e-9
"""Two path lengths are equal when they differ by at most this fraction of the longer one."""


class NoPathError(ValueError):
    """There is no path between the two nodes (they are in different components)."""


class Graph:
    """An undirected graph with positive edge weights and string node ids.

    ``weights`` is a symmetric (n, n) matrix whose stored entries are the edges. Node order is
    the order of ``ids``; every array result (distances, betweenness) follows it.
    """

    def __init__(self, ids: Sequence[str], weights, positions: np.ndarray | None = None):
        self.ids: tuple[str, ...] = tuple(ids)
        self.index: dict[str, int] = {v: i for i, v in enumerate(self.ids)}
        n = len(self.ids)
        if len(self.index) != n:
            raise ValueError("node ids are not unique")
        w = sp.csr_array(weights, dtype=np.float64)
        w.sum_duplicates()
        w.sort_indices()
        if w.shape != (n, n):
            raise ValueError(f"weights have shape {w.shape}, expected ({n}, {n})")
        if w.nnz and (not np.isfinite(w.data).all() or (w.data <= 0).any()):
            raise ValueError("edge weights must be finite and positive")
        if w.diagonal().any():
            raise ValueError("self-loops are not allowed")
        if (w != w.T).nnz:
            raise ValueError("weights are not symmetric")
        self.weights = w
        if positions is not None:
            positions = np.asarray(positions, dtype=np.float64)
            if positions.shape != (n, 3):
                raise ValueError(f"positions have shape {positions.shape}, expected ({n}, 3)")
        self.positions = positions
        self._paths: dict[bool, tuple[np.ndarray, np.ndarray]] = {}

    # -- construction ------------------------------------------------------------------------

    @classmethod
    def from_edges(cls, ids: Sequence[str], edges: Iterable[tuple[str, str, float]],
                   positions: np.ndarray | None = None) -> "Graph":
        """A graph from (a, b, weight) triples; each undirected edge listed once."""
        index = {v: i for i, v in enumerate(ids)}
        rows, cols, vals = [], [], []
        seen = set()
        for a, b, w in edges:
            if frozenset((a, b)) in seen:
                raise ValueError(f"edge {a} - {b} is listed twice")
            seen.add(frozenset((a, b)))
            rows += [index[a], index[b]]
            cols += [index[b], index[a]]
            vals += [float(w), float(w)]
        n = len(index)
        return cls(ids, sp.csr_array((vals, (rows, cols)), shape=(n, n)), positions)

    @classmethod
    def from_arrays(cls, ids: Sequence[str], positions, included, unobstructed,
                    file: str | Path = "<arrays>") -> "Graph":
        """The navigation graph of one house given as connectivity arrays.

        ``positions`` (N, 3), ``included`` (N,) and ``unobstructed`` (N, N) cover every viewpoint
        of the file, included or not; the graph keeps the included ones. Errors name the
        record (the viewpoint's index in the file) and the field.
        """
        n = len(ids)
        for i, row in enumerate(unobstructed):
            if len(row) != n:
                raise DataError(file, i, "unobstructed", f"has {len(row)} values, expected {n}")
        if len(unobstructed) != n:
            raise DataError(file, "-", "unobstructed", f"{len(unobstructed)} rows for {n} viewpoints")
        pos = np.asarray(positions, dtype=np.float64)
        inc = np.asarray(included)
        unob = np.asarray(unobstructed)
        if pos.shape != (n, 3):
            raise DataError(file, "-", "pose", f"positions have shape {pos.shape}, expected ({n}, 3)")
        if inc.shape != (n,) or inc.dtype != bool:
            raise DataError(file, "-", "included", f"expected {n} booleans")
        if unob.dtype != bool:
            raise DataError(file, "-", "unobstructed", "expected booleans")
        bad = np.flatnonzero(~np.isfinite(pos).all(axis=1))
        if len(bad):
            raise DataError(file, int(bad[0]), "pose", "position is NaN or infinite")
        check_unobstructed(unob, file)
        keep = np.flatnonzero(inc)
        sub = unob[np.ix_(keep, keep)]
        a, b = np.nonzero(sub)
        length = np.linalg.norm(pos[keep[a]] - pos[keep[b]], axis=1)
        zero = np.flatnonzero(length <= 0)
        if len(zero):
            i, j = int(keep[a[zero[0]]]), int(keep[b[zero[0]]])
            raise DataError(file, i, "pose", f"same position as record {j}, to which it is "
                            "unobstructed: an edge needs a positive length")
        m = len(keep)
        weights = sp.csr_array((length, (a, b)), shape=(m, m))
        return cls([ids[i] for i in keep], weights, pos[keep])

    @classmethod
    def from_connectivity(cls, entries: Sequence, file: str | Path = "<entries>") -> "Graph":
        """The graph of connectivity entries (``ConnectivityEntry``, or dicts validated here)."""
        if not all(isinstance(e, ConnectivityEntry) for e in entries):
            raw = [e.model_dump() if isinstance(e, ConnectivityEntry) else e for e in entries]
            entries = validate_entries(raw, Path(file))
        return cls.from_arrays(
            [e.image_id for e in entries],
            [e.position for e in entries],
            np.array([e.included for e in entries], dtype=bool),
            [e.unobstructed for e in entries],
            file=file,
        )

    # -- structure ---------------------------------------------------------------------------

    @property
    def n(self) -> int:
        return len(self.ids)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def num_edges(self) -> int:
        return self.weights.nnz // 2

    def edges(self) -> list[tuple[str, str, float]]:
        """Every undirected edge once, as (a, b, weight) with a before b in node order."""
        coo = sp.triu(self.weights, k=1).tocoo()
        order = np.lexsort((coo.col, coo.row))
        return [(self.ids[i], self.ids[j], float(w))
                for i, j, w in zip(coo.row[order], coo.col[order], coo.data[order])]

    def neighbors(self, node: str) -> list[str]:
        i = self.index[node]
        w = self.weights
        return [self.ids[j] for j in w.indices[w.indptr[i]:w.indptr[i + 1]]]

    def degrees(self) -> np.ndarray:
        return np.diff(self.weights.indptr)

    def subgraph(self, nodes: Iterable[str]) -> "Graph":
        """The graph induced by ``nodes``, kept in this graph's node order."""
        keep = np.array(sorted({self.index[v] for v in nodes}), dtype=np.int64)
        pos = None if self.positions is None else self.positions[keep]
        return Graph([self.ids[i] for i in keep], self.weights[keep][:, keep], pos)

    def components(self) -> list[list[str]]:
        """Connected components, each sorted by id, the list sorted by its first id."""
        if self.n == 0:
            return []
        _, label = csgraph.connected_components(self.weights, directed=False)
        groups: dict[int, list[str]] = {}
        for v, c in zip(self.ids, label):
            groups.setdefault(int(c), []).append(v)
        return sorted(sorted(g) for g in groups.values())

    # -- shortest paths ----------------------------------------------------------------------

    def _matrix(self, weighted: bool) -> sp.csr_array:
        if weighted:
            return self.weights
        ones = self.weights.copy()
        ones.data[:] = 1.0
        return ones

    def _all_pairs(self, weighted: bool) -> tuple[np.ndarray, np.ndarray]:
        if weighted not in self._paths:
            if self.n == 0:
                dist, pred = np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int32)
            else:
                dist, pred = csgraph.floyd_warshall(self._matrix(weighted), directed=False,
                                                    return_predecessors=True)
            dist.setflags(write=False)
            pred.setflags(write=False)
            self._paths[weighted] = (dist, pred)
        return self._paths[weighted]

    def distances(self, weighted: bool = True) -> np.ndarray:
        """(n, n) shortest-path lengths (hops when not weighted); inf between components."""
        return self._all_pairs(weighted)[0]

    def predecessors(self, weighted: bool = True) -> np.ndarray:
        """(n, n): ``[s, t]`` is the node before t on the cached shortest path s -> t, or -9999."""
        return self._all_pairs(weighted)[1]

    def shortest_path(self, source: str, target: str, weighted: bool = True) -> list[str]:
        """One shortest path from source to target, both included (the same one every call)."""
        s, t = self.index[source], self.index[target]
        pred = self.predecessors(weighted)
        if s != t and pred[s, t] < 0:
            raise NoPathError(f"no path from {source} to {target}")
        path = [t]
        while path[-1] != s:
            path.append(int(pred[s, path[-1]]))
        return [self.ids[i] for i in reversed(path)]

    def path_length(self, path: Sequence[str]) -> float:
        """Sum of edge weights along ``path``; KeyError if two consecutive nodes are not adjacent."""
        total = 0.0
        for a, b in zip(path, path[1:]):
            i, j = self.index[a], self.index[b]
            row = slice(self.weights.indptr[i], self.weights.indptr[i + 1])
            hit = np.flatnonzero(self.weights.indices[row] == j)
            if not len(hit):
                raise KeyError(f"{a} and {b} are not adjacent")
            total += float(self.weights.data[row][hit[0]])
        return total

    def single_source(self, source: str, weighted: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(distances, predecessors) from one node, by Dijkstra; -9999 marks no predecessor."""
        if weighted in self._paths:
            dist, pred = self._paths[weighted]
            s = self.index[source]
            return dist[s], pred[s]
        return csgraph.dijkstra(self._matrix(weighted), directed=False, indices=self.index[source],
                                return_predecessors=True)

    # -- centrality --------------------------------------------------------------------------

    def betweenness(self, weighted: bool = True) -> np.ndarray:
        """Normalised betweenness centrality of every node, in node order."""
        return betweenness_centrality([self], weighted)[0]


def read_graph(path: str | Path) -> tuple[str, Graph]:
    """(scan id, graph) of a ``<scan>_connectivity.json`` file, validated on read."""
    scan, entries = load_connectivity(path)
    return scan, Graph.from_connectivity(entries, file=path)


# -- betweenness ---------------------------------------------------------------------------

CHUNK_PAIRS = 300_000
"""Graphs are processed in batches of about this many (source, node) pairs: big enough that the
per-level loop runs few times, small enough that a batch's arrays stay in the CPU's caches."""


def betweenness_centrality(graphs: Sequence[Graph], weighted: bool = True,
                           threads: int | None = None) -> list[np.ndarray]:
    """Normalised betweenness of every node of every graph, in batches of graphs.

    For node v: the sum over unordered pairs {s, t}, s != v != t, of sigma_st(v) / sigma_st,
    times 2 / ((n - 1)(n - 2)) (0 when n <= 2) -- networkx's
    ``betweenness_centrality(G, weight="weight", normalized=True)``. Path lengths within
    ``RTOL`` of each other count as equal. The result for a graph does not depend on which
    other graphs share a batch.

    Batches run on ``threads`` threads (default: the usable cores). numpy releases the GIL in
    its array loops, so two threads overlap one batch's array work with another's
    Floyd-Warshall (which holds the GIL): 12% faster on this 2-core machine.
    """
    order = sorted(range(len(graphs)), key=lambda i: -graphs[i].n)  # big first: balanced
    batches: list[list[int]] = [[]]
    pairs = 0
    for i in order:
        if pairs >= CHUNK_PAIRS:
            batches.append([])
            pairs = 0
        batches[-1].append(i)
        pairs += graphs[i].n ** 2
    threads = min(len(batches), threads or len(os.sched_getaffinity(0)))

    def run(batch: list[int]) -> list[tuple[int, np.ndarray]]:
        tight = [(i, _Tight(graphs[i], weighted)) for i in batch]
        done = []
        for accumulate, is_tree in ((_tree_dependencies, True), (_dag_dependencies, False)):
            group = [(i, t) for i, t in tight if t.is_tree == is_tree]
            if group:
                for (i, t), dep in zip(group, accumulate([t for _, t in group])):
                    n = t.n
                    done.append((i, dep * (1.0 / ((n - 1) * (n - 2)) if n > 2 else 0.0)))
        return done

    if threads > 1:
        with ThreadPoolExecutor(threads) as pool:
            results = list(pool.map(run, batches))
    else:
        results = [run(b) for b in batches]
    out: list[np.ndarray] = [np.empty(0)] * len(graphs)
    for done in results:
        for i, bc in done:
            out[i] = bc
    return out


class _Tight:
    """Every source's shortest-path DAG of one graph, as tight triples (s, u -> v).

    Triples are sorted by (s, u): the edges out of a pair (s, u) form one contiguous run.
    """

    def __init__(self, graph: Graph, weighted: bool):
        n = self.n = graph.n
        w = graph._matrix(weighted)
        dist = graph.distances(weighted)
        deg = np.diff(w.indptr)
        tail = np.repeat(np.arange(n), deg)
        head = w.indices
        m2 = len(head)
        # Row e of incidence @ dist is (1 + RTOL) d(s, v) - d(s, u) for every source s (dist
        # is symmetric), so one sparse product does the gathers and arithmetic of the test
        # d(s, u) + w(u, v) <= (1 + RTOL) d(s, v). Unreachable pairs give inf - inf = nan,
        # which compares false.
        incidence = sp.csr_array(
            (np.tile([1.0 + RTOL, -1.0], m2), np.stack([head, tail], axis=1).ravel(),
             np.arange(0, 2 * m2 + 1, 2)), shape=(m2, n))
        with np.errstate(invalid="ignore"):
            tight = (incidence @ dist) >= w.data[:, None]
        flat = np.flatnonzero(np.ascontiguousarray(tight.T))
        s = flat // max(m2, 1)
        e = flat - s * m2
        self.head = head[e]
        self.tail_pair = s * n + tail[e]
        self.head_pair = s * n + self.head
        self.reachable_pairs = int(np.isfinite(dist).sum())
        # Unique shortest paths (every reachable pair but the source has one tight in-edge)
        # make each DAG a tree; float-weighted real houses always are.
        self.is_tree = len(flat) == self.reachable_pairs - n
        self.out_count = np.bincount(self.tail_pair, minlength=n * n)
        self.out_start = np.cumsum(self.out_count) - self.out_count


def _expand(starts: np.ndarray, counts: np.ndarray, csum: np.ndarray) -> np.ndarray:
    """Concatenated ranges [starts[i], starts[i] + counts[i]); csum is cumsum(counts)."""
    total = int(csum[-1]) if len(csum) else 0
    return np.arange(total, dtype=np.int64) + np.repeat(starts - (csum - counts), counts)


def _tree_dependencies(group: Sequence[_Tight]) -> list[np.ndarray]:
    """Unnormalised betweenness when every source's shortest paths are unique.

    Then every sigma is 1 and the dependency of s on v is the number of nodes below v in s's
    shortest-path tree. A triple is the tree edge into its head, so dependencies live on
    triples, and a triple's children (the edges out of its head) are one contiguous run.
    Walking the trees breadth-first keeps every level's triples in one array whose children,
    in order, are the next level's array, so the upward pass needs no scatter.
    """
    base = np.cumsum([0] + [len(t.head) for t in group])
    node_base = np.cumsum([0] + [t.n for t in group])
    # One int64 per triple holds (child start, head node, child count), so the walk gathers
    # a scattered frontier once per level instead of three times.
    count_bits = max(max(int(t.out_count.max(initial=0)) for t in group), 1).bit_length()
    head_bits = max(int(node_base[-1]), 1).bit_length()
    start_shift = count_bits + head_bits
    if start_shift + max(int(base[-1]), 1).bit_length() > 63:
        raise ValueError("batch too large for the packed walk; pass fewer graphs at once")
    packed = np.empty(int(base[-1]), dtype=np.int64)
    for b, node_b, t in zip(base, node_base, group):
        # Packed per pair first (n^2 values, cache-resident), then one gather per triple.
        per_pair = (t.out_start << start_shift) | t.out_count
        part = packed[b:b + len(t.head)]
        np.take(per_pair, t.head_pair, out=part)
        part += int(b) << start_shift
        part |= (t.head + node_b) << count_bits
    count_mask = (1 << count_bits) - 1

    diag = [np.arange(t.n) * (t.n + 1) for t in group]
    counts = np.concatenate([t.out_count[i] for t, i in zip(group, diag)])
    starts = np.concatenate([b + t.out_start[i] for b, t, i in zip(base, group, diag)])
    frontier = _expand(starts, counts, np.cumsum(counts))
    levels = []
    while len(frontier):
        level = packed[frontier]
        counts = level & count_mask
        csum = np.cumsum(counts)
        levels.append((level, counts, csum))
        frontier = _expand(level >> start_shift, counts, csum)

    total = np.zeros(int(node_base[-1]))
    below = np.empty(0)
    for level, counts, csum in reversed(levels):
        # Subtree sizes are integers, so differences of a running sum are exact.
        run = np.zeros(len(below) + 1)
        np.cumsum(1.0 + below, out=run[1:])
        below = run[csum] - run[csum - counts]
        total += np.bincount((level >> count_bits) & ((1 << head_bits) - 1), weights=below,
                             minlength=len(total))
    return [total[node_base[k]:node_base[k + 1]] for k in range(len(group))]


def _dag_dependencies(group: Sequence[_Tight]) -> list[np.ndarray]:
    """Unnormalised betweenness in general: Brandes' two passes over every source's DAG.

    Kahn's algorithm releases a pair (s, v) once all its tight in-edges have pushed their path
    counts; the accumulation pass then replays the release levels backwards.
    """
    pair_base = np.cumsum([0] + [t.n * t.n for t in group])
    npairs = int(pair_base[-1])
    tp = np.concatenate([b + t.tail_pair for b, t in zip(pair_base, group)])
    hp = np.concatenate([b + t.head_pair for b, t in zip(pair_base, group)])
    out_count = np.concatenate([t.out_count for t in group])
    out_start = np.concatenate([[0], np.cumsum(out_count)])
    sources = np.concatenate([b + np.arange(t.n) * (t.n + 1) for b, t in zip(pair_base, group)])
    waiting = np.bincount(hp, minlength=npairs)
    sigma = np.zeros(npairs)
    sigma[sources] = 1.0
    slot = np.zeros(npairs, dtype=np.int64)

    levels = []
    released = len(sources)
    frontier = sources
    while True:
        counts = out_count[frontier]
        inner = counts > 0
        frontier, counts = frontier[inner], counts[inner]
        if not len(frontier):
            break
        csum = np.cumsum(counts)
        edges = _expand(out_start[frontier], counts, csum)
        levels.append((frontier, csum - counts, edges))
        heads = hp[edges]
        np.add.at(sigma, heads, np.repeat(sigma[frontier], counts))
        np.subtract.at(waiting, heads, 1)
        ready = heads[waiting[heads] == 0]
        # A head with several in-edges at this level appears several times; keep one.
        pos = np.arange(len(ready))
        slot[ready] = pos
        frontier = ready[slot[ready] == pos]
        released += len(frontier)
    if released != sum(t.reachable_pairs for t in group):
        raise ValueError("shortest-path DAG has a cycle: an edge is shorter than the "
                         f"tolerance ({RTOL} of a path length)")

    coef = sigma[tp] / sigma[hp]
    delta = np.zeros(npairs)
    for frontier, starts, edges in reversed(levels):
        delta[frontier] = np.add.reduceat(coef[edges] * (1.0 + delta[hp[edges]]), starts)
    out = []
    for b, t in zip(pair_base, group):
        block = delta[b:b + t.n * t.n].reshape(t.n, t.n)
        out.append(block.sum(axis=0) - block.diagonal())
    return out
