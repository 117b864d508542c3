"""Every house's navigation graph in flat arrays: one global index per viewpoint, batched lookups.

The graphs are the ones Matterport3DSimulator, EnvDrop, VLN-BERT and DUET build in their
``load_nav_graphs``: an edge wherever ``unobstructed`` holds and both ends are ``included``,
weighted by the Euclidean distance between the pose translations (``stages.lib.graphlib``). Their
distances are the trainers' ``all_pairs_dijkstra_path_length``; graphlib's Floyd-Warshall gives
the same values up to the order of the additions (1e-14 m).

Viewpoints of all houses share one global index ``g``. The distance between two viewpoints of
the same house is ``dist_flat[row_base[a] + local[b]]``: one gather for any number of pairs,
which is what makes scoring thousands of episodes and stepping batches of agents cheap. The
neighbours of a viewpoint are a CSR slice ``nbr_ptr[g]:nbr_ptr[g + 1]`` of global indices.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from schemas.layout import Dataset
from stages.lib.graphlib import Graph, dataset_graph


class NavGraphs:
    """The navigation graphs of several houses, indexed together."""

    def __init__(self, graphs: Mapping[str, Graph]):
        self.scans: list[str] = sorted(graphs)
        self.scan_index = {s: k for k, s in enumerate(self.scans)}
        sizes = np.array([graphs[s].n for s in self.scans], dtype=np.int64)
        self.node_offset = np.concatenate([[0], np.cumsum(sizes)])
        n_total = int(self.node_offset[-1])
        self.num_nodes = n_total
        self.node_scan = np.repeat(np.arange(len(self.scans)), sizes)
        self.local = np.arange(n_total, dtype=np.int64) - self.node_offset[self.node_scan]
        self.vp_ids: list[str] = [vp for s in self.scans for vp in graphs[s].ids]
        self._lookup = {s: graphs[s].index for s in self.scans}

        dist_sizes = sizes * sizes
        dist_offset = np.concatenate([[0], np.cumsum(dist_sizes)])
        self.dist_flat = np.empty(int(dist_offset[-1]), dtype=np.float64)
        self.adj_flat = np.zeros(int(dist_offset[-1]), dtype=bool)
        positions, ptr, idx, weight = [], [0], [], []
        for k, s in enumerate(self.scans):
            g = graphs[s]
            block = slice(int(dist_offset[k]), int(dist_offset[k + 1]))
            self.dist_flat[block] = g.distances().ravel()
            w = g.weights
            adj = np.zeros((g.n, g.n), dtype=bool)
            rows = np.repeat(np.arange(g.n), np.diff(w.indptr))
            adj[rows, w.indices] = True
            self.adj_flat[block] = adj.ravel()
            positions.append(g.positions if g.positions is not None else np.zeros((g.n, 3)))
            base = int(self.node_offset[k])
            ptr.extend((ptr[-1] + w.indptr[1:]).tolist())
            idx.append(w.indices.astype(np.int64) + base)
            weight.append(w.data.astype(np.float64))
        self.row_base = dist_offset[self.node_scan] + self.local * sizes[self.node_scan]
        self.positions = np.concatenate(positions) if positions else np.zeros((0, 3))
        self.nbr_ptr = np.asarray(ptr, dtype=np.int64)
        self.nbr_idx = np.concatenate(idx) if idx else np.zeros(0, dtype=np.int64)
        self.nbr_w = np.concatenate(weight) if weight else np.zeros(0)

    @classmethod
    def from_dataset(cls, dataset: Dataset, scans: Iterable[str] | None = None) -> "NavGraphs":
        """The graphs of ``scans`` (default: every scan with a connectivity file)."""
        wanted = sorted(set(dataset.scans() if scans is None else scans))
        return cls({s: dataset_graph(dataset, s) for s in wanted})

    # -- lookups -------------------------------------------------------------------------------

    def has_scan(self, scan: str) -> bool:
        return scan in self._lookup

    def node(self, scan: str, vp: str) -> int:
        """Global index of viewpoint ``vp`` of ``scan``; KeyError if it is not an included one."""
        return int(self.node_offset[self.scan_index[scan]]) + self._lookup[scan][vp]

    def local_index(self, scan: str) -> Mapping[str, int]:
        """Viewpoint id -> index within its house."""
        return self._lookup[scan]

    def nodes(self, scan: str, vps: Sequence[str]) -> np.ndarray:
        base = int(self.node_offset[self.scan_index[scan]])
        index = self._lookup[scan]
        return np.fromiter((base + index[v] for v in vps), dtype=np.int64, count=len(vps))

    def scan_nodes(self, scan: str) -> np.ndarray:
        k = self.scan_index[scan]
        return np.arange(self.node_offset[k], self.node_offset[k + 1])

    def dist(self, a, b) -> np.ndarray:
        """Shortest-path distances between global nodes ``a`` and ``b`` of the same house
        (broadcast); inf between different components."""
        a = np.asarray(a)
        return self.dist_flat[self.row_base[a] + self.local[np.asarray(b)]]

    def adjacent(self, a, b) -> np.ndarray:
        """Whether ``a`` and ``b`` (same house) are joined by an edge."""
        a = np.asarray(a)
        return self.adj_flat[self.row_base[a] + self.local[np.asarray(b)]]

    def neighbors(self, g: int) -> np.ndarray:
        return self.nbr_idx[self.nbr_ptr[g]:self.nbr_ptr[g + 1]]

    def degree(self) -> np.ndarray:
        return np.diff(self.nbr_ptr)

    def next_hop(self, a: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Per pair, the neighbour of ``a`` on a shortest path to ``goal`` (``a`` if a == goal):
        the neighbour n minimising w(a, n) + d(n, goal), the first in CSR order on ties."""
        a = np.asarray(a, dtype=np.int64)
        goal = np.asarray(goal, dtype=np.int64)
        out = a.copy()
        deg = self.nbr_ptr[a + 1] - self.nbr_ptr[a]
        kmax = int(deg.max(initial=0))
        if kmax == 0:
            return out
        slots = self.nbr_ptr[a][:, None] + np.arange(kmax)[None, :]
        valid = np.arange(kmax)[None, :] < deg[:, None]
        slots = np.where(valid, slots, 0)
        nbr = self.nbr_idx[slots]
        total = self.nbr_w[slots] + self.dist(nbr, goal[:, None])
        total = np.where(valid, total, np.inf)
        best = nbr[np.arange(len(a)), total.argmin(axis=1)]
        moving = (a != goal) & (deg > 0)
        out[moving] = best[moving]
        return out
