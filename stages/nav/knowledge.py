"""The prior knowledge the seed agents SSR and VLN-KHVR read (``data/knowledge``).

``data/knowledge/graph.json`` is a graph over mpcat40 object classes and room types,
``sentences.json`` short knowledge sentences for retrieval; ``scripts/build_knowledge.py``
builds both from the train houses' co-occurrence counts and the Matterport3D region notes
(``data/knowledge/PROVENANCE.md``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.errors import DataError, read_json

KNOWLEDGE = Path(__file__).resolve().parents[2] / "data" / "knowledge"


@dataclass(frozen=True)
class KnowledgeGraph:
    names: list[str]              # node names: mpcat40 classes, then room types
    kinds: list[str]              # "object" or "room"
    mpcat40: list[int | None]     # the class index of an object node
    adjacency: np.ndarray         # (V, V) symmetric 0/1, no self-loops

    def normalized(self) -> np.ndarray:
        """A-bar = D^-1/2 (A + I) D^-1/2, the GCN's propagation matrix (Kipf and Welling)."""
        return normalized_adjacency(self.adjacency)


def normalized_adjacency(adjacency: np.ndarray) -> np.ndarray:
    a = np.asarray(adjacency, dtype=np.float64) + np.eye(len(adjacency))
    d = 1.0 / np.sqrt(a.sum(axis=1))
    return (d[:, None] * a * d[None, :]).astype(np.float32)


def load_graph(path: Path = KNOWLEDGE / "graph.json") -> KnowledgeGraph:
    doc = read_json(path)
    names = [n["name"] for n in doc["nodes"]]
    index = {n: i for i, n in enumerate(names)}
    a = np.zeros((len(names), len(names)), dtype=np.float32)
    for k, e in enumerate(doc["edges"]):
        for end in ("a", "b"):
            if e[end] not in index:
                raise DataError(path, f"edges[{k}]", end, f"{e[end]!r} is not a node")
        i, j = index[e["a"]], index[e["b"]]
        a[i, j] = a[j, i] = 1.0
    return KnowledgeGraph(names, [n["kind"] for n in doc["nodes"]], [n["mpcat40"] for n in doc["nodes"]], a)


def load_sentences(path: Path = KNOWLEDGE / "sentences.json") -> list[str]:
    return [s["text"] for s in read_json(path)]


def retrieve(view_feats, sentence_embeddings, m: int = 5):
    """VLN-KHVR's knowledge extraction (eq. 1): for each view, the indices of the ``m`` sentences
    whose text embeddings are most cosine-similar to the view's feature, best first, and the
    similarities. ``view_feats`` (..., D), ``sentence_embeddings`` (S, D), torch tensors in the
    same embedding space (the project's CLIP)."""
    import torch

    v = torch.nn.functional.normalize(view_feats.float(), dim=-1)
    s = torch.nn.functional.normalize(sentence_embeddings.float(), dim=-1)
    sims = v @ s.T
    top = sims.topk(min(m, len(s)), dim=-1)
    return top.indices, top.values
