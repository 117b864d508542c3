"""An episode's topological map for the ``topo`` action space (DUET / ETP on a discrete graph).

The map holds the viewpoints visited so far and the neighbours seen from them, in order of
discovery; its edges are those of the visited viewpoints (the only ones the agent has seen).
Choosing a map node walks the shortest path over these edges.
"""
from __future__ import annotations

import numpy as np


class TopoMap:
    """One episode's topological map: nodes in order of discovery, visited flags, the edges
    known so far (those of visited nodes), all-pairs distances over them kept up to date as
    each visit adds its star of edges (cheaper than any graph search at tens of nodes), and a
    feature per node (visited: the mean of its 36 views; seen: the mean of the views it was
    seen in)."""

    def __init__(self, feat_dim: int):
        self.nodes: list[int] = []
        self.slot: dict[int, int] = {}
        self.visited: list[bool] = []
        self.visit_step: list[int] = []
        self.adj: list[dict[int, float]] = []
        self.dist = np.zeros((0, 0))
        self.feats = np.zeros((0, feat_dim), dtype=np.float32)
        self.seen_count: list[int] = []

    def __len__(self) -> int:
        return len(self.nodes)

    def add(self, node: int) -> int:
        if node in self.slot:
            return self.slot[node]
        s = self.slot[node] = len(self.nodes)
        self.nodes.append(node)
        self.visited.append(False)
        self.visit_step.append(-1)
        self.adj.append({})
        self.seen_count.append(0)
        if s == len(self.dist):  # grow by doubling
            cap = max(8, 2 * s)
            dist = np.full((cap, cap), np.inf)
            dist[:s, :s] = self.dist[:s, :s]
            self.dist = dist
            feats = np.zeros((cap, self.feats.shape[1]), dtype=np.float32)
            feats[:s] = self.feats[:s]
            self.feats = feats
        self.dist[s, s] = 0.0
        return s

    def connect_star(self, s: int, targets: list[int], weights: np.ndarray) -> None:
        """Add the edges s - t (weights w) and update the distances: a new shortest path uses
        s at most once, so d(s, .) = min(d(s, .), min_t w + d(t, .)) first, then
        D = min(D, d(., s) + d(s, .)), two array operations for the whole star."""
        new = [(t, float(w)) for t, w in zip(targets, weights) if t not in self.adj[s]]
        if not new:
            return
        for t, w in new:
            self.adj[s][t] = self.adj[t][s] = w
        m = len(self.nodes)
        d = self.dist[:m, :m]
        ts = np.array([t for t, _ in new])
        ws = np.array([w for _, w in new])
        row = np.minimum(d[s], (ws[:, None] + d[ts]).min(axis=0))
        np.minimum(d, row[:, None] + row[None, :], out=d)

    def path(self, s: int, t: int) -> list[int]:
        """Slots of a shortest path s -> t over the known edges (both ends included)."""
        out = [s]
        while out[-1] != t:
            u = out[-1]
            out.append(min(self.adj[u], key=lambda n: self.adj[u][n] + self.dist[n, t]))
        return out
