"""Navigation graphs: nodes, edges, shortest paths and components (no networkx).

Nodes are the ``included`` viewpoints of a house, edges its navigable (``unobstructed``) pairs,
weighted by Euclidean distance. All-pairs distances and predecessors come from scipy's
Floyd-Warshall (C, and cheaper than per-source Dijkstra on graphs of a few hundred nodes) and
are cached, because trajectory sampling, metrics and candidate views ask for many paths.
Betweenness centrality is in ``betweenness.py``.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from schemas.connectivity import (ConnectivityEntry, check_unobstructed, load_connectivity, load_connectivity_arrays,
                                  validate_entries)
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
        if positions is not None:
            positions = np.asarray(positions, dtype=np.float64)
            if positions.shape != (n, 3):
                raise ValueError(f"positions have shape {positions.shape}, expected ({n}, 3)")
        self._set(w, positions)

    def _set(self, weights: sp.csr_array, positions: np.ndarray | None) -> None:
        self.weights = weights
        self.positions = positions
        self._paths: dict[bool, tuple[np.ndarray, np.ndarray]] = {}

    @classmethod
    def _from_csr(cls, ids: list[str], rows: np.ndarray, cols: np.ndarray, data: np.ndarray,
                  positions: np.ndarray | None) -> "Graph":
        """A graph from edges already known good: unique ids, both directions of every edge,
        positive finite weights, sorted by (row, col) -- a subgraph of a graph, or the edges of
        arrays ``from_arrays`` checked. It skips ``__init__``'s conversions and checks: with the
        subgraph of every house's rooms, they were about a tenth of ``envdream partition``."""
        g = cls.__new__(cls)
        g.ids = tuple(ids)
        g.index = {v: i for i, v in enumerate(g.ids)}
        n = len(g.ids)
        indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        g._set(sp.csr_array((data.astype(np.float64), cols.astype(np.int32), indptr), shape=(n, n)), positions)
        return g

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
        # np.nonzero lists a symmetric, diagonal-free matrix's entries sorted by (row, col).
        return cls._from_csr([ids[i] for i in keep], a, b, length, pos[keep])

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
        keep = np.zeros(self.n, dtype=bool)
        keep[[self.index[v] for v in nodes]] = True
        new = np.cumsum(keep) - 1  # old index -> new index, order kept
        w = self.weights
        rows = np.repeat(np.arange(self.n), np.diff(w.indptr))
        e = keep[rows] & keep[w.indices]
        pos = None if self.positions is None else self.positions[keep]
        return Graph._from_csr([v for v, k in zip(self.ids, keep) if k], new[rows[e]], new[w.indices[e]],
                               w.data[e], pos)

    def components(self) -> list[list[str]]:
        """Connected components, each sorted by id, the list sorted by its first id."""
        if self.n == 0:
            return []
        # The weights are symmetric, so strong components are the components; asking for
        # undirected ones would make scipy add the matrix to its transpose first.
        _, label = csgraph.connected_components(self.weights, directed=True, connection="strong")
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
        from stages.lib.graphlib.betweenness import betweenness_centrality

        return betweenness_centrality([self], weighted)[0]


def read_graph(path: str | Path) -> tuple[str, Graph]:
    """(scan id, graph) of a ``<scan>_connectivity.json`` file, validated on read."""
    scan, a = load_connectivity_arrays(path)
    return scan, Graph.from_arrays(a.ids, a.positions, a.included, a.unobstructed, file=path)


def dataset_graph(ds, scan: str) -> Graph:
    """The navigation graph of house ``scan`` of dataset ``ds`` (a ``schemas.layout.Dataset``):
    edges where unobstructed and both ends included. Here, not on ``Dataset``: schemas import no stages."""
    path = ds.connectivity_path(scan)
    return Graph.from_connectivity(load_connectivity(path)[1], file=path)
