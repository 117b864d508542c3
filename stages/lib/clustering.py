"""Comparing two partitions of the same items (a predicted room partition against the true rooms):
the contingency table, the adjusted Rand index and purity. Pure functions on label lists, shared by
the partition stage's benchmark and the QA report."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _comb2(x: np.ndarray) -> float:
    return float((x * (x - 1) / 2).sum())


def contingency(truth: Sequence, pred: Sequence) -> np.ndarray:
    if len(truth) != len(pred):
        raise ValueError(f"{len(truth)} true labels but {len(pred)} predicted")
    _, t = np.unique(np.asarray(truth, dtype=object).astype(str), return_inverse=True)
    _, p = np.unique(np.asarray(pred, dtype=object).astype(str), return_inverse=True)
    table = np.zeros((t.max() + 1 if len(t) else 0, p.max() + 1 if len(p) else 0), dtype=np.int64)
    np.add.at(table, (t, p), 1)
    return table


def adjusted_rand_index(truth: Sequence, pred: Sequence) -> float:
    """Hubert and Arabie's adjusted Rand index: 1 for identical partitions, about 0 for chance."""
    table = contingency(truth, pred)
    n = table.sum()
    if n < 2:
        return 1.0
    index = _comb2(table)
    a, b = _comb2(table.sum(axis=1)), _comb2(table.sum(axis=0))
    expected = a * b / (n * (n - 1) / 2)
    top = (a + b) / 2
    if top == expected:  # both partitions trivial (one block each, or all singletons)
        return 1.0
    return float((index - expected) / (top - expected))


def purity(truth: Sequence, pred: Sequence) -> float:
    """Share of viewpoints whose predicted room's majority true room is their own."""
    table = contingency(truth, pred)
    n = table.sum()
    return float(table.max(axis=0).sum() / n) if n else 1.0

