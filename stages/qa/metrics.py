"""The numbers of the QA report: graphs, partitions, instructions and trajectories.

Everything here takes plain data (graphs, label lists, strings) and returns JSON-ready dicts,
so each metric can be tested on a hand-made case.
"""
from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np

from stages.lib.clustering import adjusted_rand_index, purity  # noqa: F401 (also this module's API)

# Matterport3D over its 90 scans (docs/design.md), and Room-to-Room's instructions and paths.
MP3D_REFERENCE = {"viewpoints_per_house": 117.0, "mean_edge_m": 2.27, "median_edge_m": 2.06, "mean_degree": 4.06}
R2R_REFERENCE = {"mean_words_paper": 29.0, "mean_words_whitespace": 26.3, "path_viewpoints": (5, 7), "path_m": 10.0}


# ---------------------------------------------------------------- graphs


def graph_statistics(graphs: Sequence) -> dict:
    """Statistics of stages.lib.graphlib graphs pooled over houses (edges and degrees of all houses)."""
    if not graphs:
        return {"houses": 0}
    lengths = np.concatenate([np.array([w for _, _, w in g.edges()], dtype=np.float64) for g in graphs])
    degrees = np.concatenate([g.degrees() for g in graphs]).astype(np.float64)
    sizes = np.array([g.n for g in graphs], dtype=np.float64)
    connected = sum(len(g.components()) == 1 for g in graphs)
    return {
        "houses": len(graphs),
        "viewpoints": int(sizes.sum()),
        "viewpoints_per_house": float(sizes.mean()),
        "edges": int(len(lengths)),
        "mean_edge_m": float(lengths.mean()) if len(lengths) else float("nan"),
        "median_edge_m": float(np.median(lengths)) if len(lengths) else float("nan"),
        "mean_degree": float(degrees.mean()) if len(degrees) else float("nan"),
        "connected_fraction": connected / len(graphs),
    }


# ---------------------------------------------------------------- partitions


def partition_statistics(houses: Sequence[tuple[dict, dict]]) -> dict:
    """Over (rooms/<scan>.json, {viewpoint: true room}) pairs: key nodes, rooms, purity and ARI.

    The key-node fraction is over all of a house's viewpoints (key nodes and room members, which
    together hold every node once). Purity and ARI are averaged over houses, on the viewpoints
    that both the partition and the ground truth label.
    """
    if not houses:
        return {"houses": 0}
    key_frac, rooms, pur, ari, sizes = [], [], [], [], []
    for part, truth in houses:
        members = [vp for room in part.get("rooms", []) for vp in room]
        keys = part.get("key_nodes", [])
        key_frac.append(len(keys) / max(1, len(keys) + len(members)))
        rooms.append(len(part.get("rooms", [])))
        sizes += [len(r) for r in part.get("rooms", [])]
        label = {vp: k for k, room in enumerate(part.get("rooms", [])) for vp in room}
        common = [vp for vp in label if vp in truth]
        if common:
            t = [truth[vp] for vp in common]
            p = [label[vp] for vp in common]
            pur.append(purity(t, p))
            ari.append(adjusted_rand_index(t, p))
    return {
        "houses": len(houses),
        "key_node_fraction": float(np.mean(key_frac)),
        "rooms_per_house": float(np.mean(rooms)),
        "viewpoints_per_room": float(np.mean(sizes)) if sizes else float("nan"),
        "purity": float(np.mean(pur)) if pur else None,
        "adjusted_rand_index": float(np.mean(ari)) if ari else None,
        "houses_with_truth": len(pur),
    }


# ---------------------------------------------------------------- instructions


def words(text: str) -> list[str]:
    """Whitespace words, as R2R's 26.3-word average counts them."""
    return text.split()


def landmark_counts(texts: Sequence[str], landmarks: Sequence[str], top: int = 15) -> list[tuple[str, int]]:
    """The most mentioned landmark phrases (longest match first, so "coffee table" is not a "table")."""
    phrases = sorted({p.lower() for p in landmarks}, key=lambda p: (-len(p), p))
    if not phrases or not texts:
        return []
    pattern = re.compile(r"\b(" + "|".join(re.escape(p) for p in phrases) + r")s?\b")
    counts = Counter(m.group(1) for t in texts for m in pattern.finditer(t.lower()))
    return sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:top]


def instruction_statistics(texts: Sequence[str], landmarks: Sequence[str]) -> dict:
    """Lengths (whitespace words, as R2R's 26.3 counts them), diversity and landmarks of a corpus."""
    from stages.lib import textmetrics as tm

    if not texts:
        return {"instructions": 0}
    lengths = np.array([len(words(t)) for t in texts])
    return {
        **tm.diversity(texts),
        "mean_words": float(lengths.mean()),
        "median_words": float(np.median(lengths)),
        "min_words": int(lengths.min()),
        "max_words": int(lengths.max()),
        "top_landmarks": landmark_counts(texts, landmarks),
    }


R2R_LANGUAGE = Path(__file__).resolve().parents[2] / "data" / "language" / "r2r_reference.json"


@lru_cache(maxsize=1)
def r2r_language() -> dict:
    """R2R's derived language figures (``scripts/derive_r2r_language.py``; shipped in data/)."""
    return json.loads(R2R_LANGUAGE.read_text())


def r2r_comparison(texts: Sequence[str], rng: np.random.Generator, ref: dict | None = None) -> dict:
    """A corpus against real R2R: diversity on the same number of instructions, n-gram JS.

    Distinct-n, vocabulary and duplicates grow or shrink with corpus size, so they are compared
    at the largest size R2R's table has that the corpus reaches (a seeded sample of it); the
    Jensen-Shannon divergences are of the whole corpus's unigram and bigram distributions to
    R2R train's (bigrams R2R saw once are one remainder bucket, see ``textmetrics``).
    """
    from stages.lib import textmetrics as tm

    ref = ref or r2r_language()
    if not texts:
        return {}
    sizes = sorted(int(n) for n in ref["sizes"])
    fit = [n for n in sizes if n <= len(texts)]
    toks = [tm.tokens(t) for t in texts]
    out: dict = {"js_unigram": tm.js_divergence(tm.ngram_counts(texts, 1, toks), {(w,): c for w, c in ref["unigrams"].items()}),
                 "js_bigram": tm.js_divergence(tm.ngram_counts(texts, 2, toks),
                                               {tuple(g.split()): c for g, c in ref["bigrams"].items()},
                                               q_total=ref["bigram_total"])}
    if fit:
        n = fit[-1]
        sample = [texts[i] for i in sorted(rng.choice(len(texts), n, replace=False))]
        out["same_size"] = {"n": n, "corpus": tm.diversity(sample), "r2r": ref["sizes"][str(n)]}
    return out


# ---------------------------------------------------------------- trajectories


def trajectory_statistics(episodes: Sequence) -> dict:
    """Paths of R2R records: viewpoints per path, length, and instructions per path."""
    if not episodes:
        return {"paths": 0}
    steps = np.array([len(e.path) for e in episodes])
    dist = np.array([e.distance or 0.0 for e in episodes], dtype=np.float64)
    lo, hi = R2R_REFERENCE["path_viewpoints"]
    return {
        "paths": len(episodes),
        "houses": len({e.scan for e in episodes}),
        "mean_viewpoints": float(steps.mean()),
        "viewpoints_range": [int(steps.min()), int(steps.max())],
        "share_5_to_7_viewpoints": float(((steps >= lo) & (steps <= hi)).mean()),
        "mean_distance_m": float(dist.mean()),
        "median_distance_m": float(np.median(dist)),
        "instructions_per_path": float(np.mean([len(e.instructions) for e in episodes])),
        "distinct_start_goal": len({(e.scan, e.path[0], e.path[-1]) for e in episodes}) / len(episodes),
    }
