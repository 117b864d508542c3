"""The seed agents' knowledge base: the GCN's normalised adjacency on a hand-made graph, the
shipped files, and the script that builds them."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from schemas.layout import Dataset
from stages.nav.knowledge import load_graph, load_sentences, normalized_adjacency
from stages.world.catalog import ROOM_TYPES

REPO = Path(__file__).resolve().parents[3]


def test_normalized_adjacency_of_a_hand_made_graph():
    # A path a - b - c: with self-loops the degrees are 2, 3, 2.
    a = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    n = normalized_adjacency(a)
    assert n[0, 0] == pytest.approx(1 / 2) and n[1, 1] == pytest.approx(1 / 3)
    assert n[0, 1] == n[1, 0] == pytest.approx(1 / math.sqrt(6)) and n[0, 2] == 0
    assert np.allclose(n, n.T)
    assert normalized_adjacency(np.zeros((2, 2))).tolist() == [[1, 0], [0, 1]]  # isolated nodes keep themselves


def test_shipped_knowledge():
    g = load_graph()
    assert set(ROOM_TYPES) <= set(g.names) and np.array_equal(g.adjacency, g.adjacency.T)
    assert not np.diag(g.adjacency).any()
    i, j = g.names.index("bathroom"), g.names.index("toilet")
    assert g.adjacency[i, j] == 1
    sentences = load_sentences()
    assert "a toilet in a bathroom" in sentences and len(sentences) == len(set(sentences))


def test_build_script_on_the_tiny_houses(tiny):
    spec = importlib.util.spec_from_file_location("build_knowledge", REPO / "scripts" / "build_knowledge.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    graph, sentences = mod.build(Dataset(tiny), None)
    assert graph["train_houses"] >= 1 and graph["nodes"]
    for e in graph["edges"]:
        assert e["pmi"] >= mod.MIN_PMI and e["sources"] == ["co-occurrence in a train room"]
    for s in sentences:
        assert s["pmi"] > 0 and s["rooms"] >= mod.MIN_ROOMS
    assert mod.pmi(2, 2, 2, 4) == pytest.approx(math.log(2))  # always together, each in half the rooms


def test_detection_vectors_of_a_constructed_view():
    import torch

    from stages.nav.agents.ssr import location_vectors

    # One view: a big chair (class 3) left, a small chair right, a table (5); nodes chair, table, sofa, a room.
    cls = torch.tensor([[3, 5, 3, -1, -1, -1, -1, -1]])
    geom = torch.zeros(1, 8, 6)
    geom[0, 0] = torch.tensor([0.30, 0.25, 0.60, 0.4, 0.5, 2.0])
    geom[0, 1] = torch.tensor([0.10, 0.50, 0.70, 0.2, 0.2, 3.0])
    geom[0, 2] = torch.tensor([0.05, 0.90, 0.40, 0.1, 0.1, 4.0])
    nodes = torch.tensor([3, 5, 10, -1])
    cs = torch.tensor([[0.9, 0.1, 0.2, 0.3]])
    v = location_vectors(cls, geom, nodes, cs)
    assert v.shape == (1, 4, 5)
    assert v[0, 0].tolist() == pytest.approx([1, 0.25, 0.60, 0.30, 0.9])  # the larger chair
    assert v[0, 1].tolist() == pytest.approx([1, 0.50, 0.70, 0.10, 0.1])
    assert v[0, 2].tolist() == pytest.approx([0, 0, 0, 0, 0.2])           # no sofa in view
    assert v[0, 3].tolist() == pytest.approx([0, 0, 0, 0, 0.3])           # rooms are never detected


def test_gcn_propagates_along_the_graph_only():
    import torch

    from stages.nav.agents.ssr import GCN

    a = np.zeros((4, 4))
    a[0, 1] = a[1, 0] = a[1, 2] = a[2, 1] = 1   # 0 - 1 - 2, and 3 alone
    torch.manual_seed(0)
    gcn = GCN(torch.from_numpy(normalized_adjacency(a)), (8, 16, 16, 1))
    x = torch.randn(2, 4, 8)
    out = gcn(x)
    assert out.shape == (2, 4)
    y = x.clone()
    y[:, 0] += 1.0                               # change node 0's input
    moved = (gcn(y) - out).abs().amax(dim=0)
    assert moved[3] == 0 and moved[0] > 0       # node 3 is unreachable from 0; three layers reach 1 and 2


def test_retrieval_returns_the_sentences_of_a_view_of_a_known_object():
    import torch

    from stages.nav.knowledge import retrieve

    sentences = load_sentences()
    # Embeddings that only know which objects a sentence names (one dimension per word), and a
    # "view" that shows a toilet and a little of a sink.
    words = sorted({w for t in sentences for w in t.split()})
    emb = torch.zeros(len(sentences), len(words))
    for i, t in enumerate(sentences):
        for w in t.split():
            if w not in ("a", "an", "in", "near"):
                emb[i, words.index(w)] = 1.0
    view = torch.zeros(1, len(words))
    view[0, words.index("toilet")] = 1.0
    view[0, words.index("bathroom")] = 0.5
    idx, sims = retrieve(view, emb, m=5)
    assert idx.shape == (1, 5) and bool((sims[0, :-1] >= sims[0, 1:]).all())
    assert sentences[int(idx[0, 0])] == "a toilet in a bathroom"
    assert all("toilet" in sentences[int(i)] or "bathroom" in sentences[int(i)] for i in idx[0])
