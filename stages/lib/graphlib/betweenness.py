"""Betweenness centrality of many graphs at once: Brandes' algorithm on arrays.

The shortest-path DAG of every source is the set of "tight" edges (u, v) with
d(s, u) + w(u, v) == d(s, v) (within ``RTOL``), and the counting and accumulation passes walk
those DAGs level by level with array operations, so the Python loop runs once per level (tens),
not once per node. When no two shortest paths tie every DAG is a tree and a cheaper pass counts
subtree sizes; ties (hop counts, integer weights, symmetric layouts) take the general pass.
``envdream partition`` over a folder of graphs splits them into cache-sized batches that run
on a few threads; the partition stage calls it one house at a time (``Graph.betweenness``).
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp

from stages.lib.graphlib.graph import RTOL, Graph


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
        # make each DAG a tree. Float-weighted real houses usually are, but a symmetric layout
        # (a grid of equal edges) ties, so the general pass is kept for those graphs.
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
