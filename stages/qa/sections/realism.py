"""Realism: the run's train houses and seed instructions beside Matterport3D's and R2R's.

The measures the procedural houses fall short on (issue 39): levels and stairs, outdoor places,
room types, object names, the vocabulary of the instructions, and the graphs' and paths' shape.
The functions here compute each from plain data (graphs, house records, R2R episodes, strings);
``scripts/reference_stats.py`` runs the same functions on the public files once and ships the
numbers in ``data/reference/mp3d_r2r.json``, which is all this section reads of them: the run
reads nothing from ``../shared/data``.

Conventions (the reference file repeats them under ``definitions``):

- Heights are the graph's viewpoint positions (z, included viewpoints). A house *spans more than
  2 m* when max z - min z of its viewpoints exceeds ``SPAN_M``; an edge *climbs* when the
  |dz| of its ends exceeds ``CLIMB_M``. Edges are the navigation graph's (unobstructed, both ends
  included), each undirected edge once.
- Words are ``stages.lib.textmetrics.tokens`` (``stages.lib.text.split_words``, punctuation
  dropped), the project tokenizer's words. An instruction *mentions* a place when one of its
  words is in the place's word set (``MENTIONS``): a whole-word match, so "misstep" and
  "doorstep" are not steps. "step" alone is left out of the stairs words: in R2R it is mostly
  the verb ("step into the kitchen", "step out"), while "steps" is mostly the stairs ("go up the
  steps"); with it R2R train's share would be 42.9% instead of 41.6%.
- Instruction length is whitespace words (R2R's 26.3); path length the path's viewpoints and
  its ``distance``.
- Vocabulary depends on the number of instructions, so it is compared at the same number: the
  reference lists R2R train's vocabulary at fixed sizes (means of seeded subsets) and
  ``vocabulary_at`` interpolates it log-log between them.
"""
from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np

from stages.lib import textmetrics as tm
from stages.qa.builder import Report, section, table

SPAN_M = 2.0
CLIMB_M = 0.5
STAIR_WORDS = ("stairs", "stair", "staircase", "staircases", "stairway", "stairways", "stairwell", "stairwells",
               "upstairs", "downstairs", "steps")
MENTIONS: dict[str, tuple[str, ...]] = {
    "stairs": STAIR_WORDS,
    "outside": ("outside",),
    "patio": ("patio", "patios"),
    "balcony": ("balcony", "balconies"),
    "pool": ("pool", "pools"),
    "porch": ("porch", "porches"),
    "garage": ("garage", "garages"),
    # not a place: R2R's "walk down the hallway until you get to the kitchen" (lexicon.UNTIL_PATTERNS)
    "until": ("until", "till"),
}
MENTION_LABELS = {"stairs": "mentioning stairs or steps", "until": "saying \"until\" or \"till\""}
VOCAB_SIZES = (10, 30, 100, 300, 1000, 2000, 5000, 10000)
"""Corpus sizes at which the reference lists R2R train's vocabulary (and at all of R2R train)."""
VOCAB_SUBSETS = 5

REFERENCE_NAME = "data/reference/mp3d_r2r.json"
REFERENCE = Path(__file__).resolve().parents[3] / REFERENCE_NAME


@lru_cache(maxsize=1)
def reference() -> dict:
    """The shipped Matterport3D / R2R figures (``scripts/reference_stats.py``)."""
    return json.loads(REFERENCE.read_text())


# ---------------------------------------------------------------- graphs


def height_statistics(graphs: Sequence) -> dict:
    """Houses whose viewpoints span more than ``SPAN_M`` of height, and edges climbing more than
    ``CLIMB_M``, over stages.lib.graphlib graphs (with positions)."""
    spanning = climbing = edges = 0
    for g in graphs:
        z = np.asarray(g.positions, dtype=np.float64)[:, 2] if g.n else np.zeros(0)
        if len(z) and z.max() - z.min() > SPAN_M:
            spanning += 1
        coo = g.weights.tocoo()
        upper = coo.row < coo.col
        dz = np.abs(z[coo.row[upper]] - z[coo.col[upper]])
        edges += int(upper.sum())
        climbing += int((dz > CLIMB_M).sum())
    return {"houses": len(graphs), "houses_spanning": spanning, "edges": edges, "edges_climbing": climbing}


def shape_statistics(graphs: Sequence) -> dict:
    """Viewpoints per house (median, min, max, mean), mean degree and mean edge length (m)."""
    if not graphs:
        return {"houses": 0}
    sizes = np.array([g.n for g in graphs])
    degrees = np.concatenate([g.degrees() for g in graphs]).astype(np.float64)
    lengths = np.concatenate([np.asarray(g.weights.tocoo().data, dtype=np.float64) for g in graphs])
    return {"houses": len(graphs), "viewpoints_median": float(np.median(sizes)), "viewpoints_min": int(sizes.min()),
            "viewpoints_max": int(sizes.max()), "viewpoints_mean": float(sizes.mean()),
            "mean_degree": float(degrees.mean()) if len(degrees) else None,
            # Each undirected edge is stored twice in the matrix, which leaves the mean unchanged.
            "mean_edge_m": float(lengths.mean()) if len(lengths) else None}


# ---------------------------------------------------------------- language


def mentions(texts: Sequence[str]) -> dict[str, int]:
    """How many instructions mention each place of ``MENTIONS`` (whole words)."""
    sets = {k: frozenset(v) for k, v in MENTIONS.items()}
    counts = dict.fromkeys(MENTIONS, 0)
    for t in texts:
        words = set(tm.tokens(t))
        for k, ws in sets.items():
            counts[k] += bool(words & ws)
    return counts


def vocabulary(texts: Iterable[str]) -> int:
    """Distinct words (``textmetrics.tokens``) of a corpus."""
    return len({w for t in texts for w in tm.tokens(t)})


def vocabulary_curve(texts: Sequence[str], sizes: Sequence[int], rng: np.random.Generator,
                     subsets: int = VOCAB_SUBSETS) -> dict[str, float]:
    """Mean vocabulary of ``subsets`` seeded random subsets at each size the corpus reaches, and
    of the whole corpus (at its own size)."""
    out = {str(n): float(np.mean([vocabulary([texts[i] for i in rng.choice(len(texts), n, replace=False)])
                                  for _ in range(subsets)]))
           for n in sizes if n < len(texts)}
    out[str(len(texts))] = float(vocabulary(texts))
    return out


def vocabulary_at(curve: dict[str, float], n: int) -> float | None:
    """The vocabulary of ``curve`` (size -> vocabulary) at ``n`` instructions: exact at a listed
    size, log-log linear between the two around it, None outside the listed sizes."""
    if str(n) in curve:
        return curve[str(n)]
    pts = sorted((int(k), v) for k, v in curve.items())
    for (n0, v0), (n1, v1) in zip(pts, pts[1:]):
        if n0 < n < n1:
            t = (math.log(n) - math.log(n0)) / (math.log(n1) - math.log(n0))
            return math.exp(math.log(v0) + t * (math.log(v1) - math.log(v0)))
    return None


def path_statistics(episodes: Sequence) -> dict:
    """Paths (viewpoints min, max, mean; metres mean) and instructions (whitespace words, mean)
    of R2R records."""
    if not episodes:
        return {"paths": 0}
    nodes = np.array([len(e.path) for e in episodes])
    dist = np.array([e.distance or 0.0 for e in episodes], dtype=np.float64)
    words = [len(t.split()) for e in episodes for t in e.instructions]
    return {"paths": len(episodes), "instructions": len(words), "path_nodes_min": int(nodes.min()),
            "path_nodes_max": int(nodes.max()), "path_nodes_mean": float(nodes.mean()),
            "path_m_mean": float(dist.mean()), "words_mean": float(np.mean(words)) if words else None}


def climbing_paths(graphs: Sequence, episodes: Sequence) -> dict:
    """Paths with an edge climbing more than ``CLIMB_M``, over all paths and over the paths in
    houses spanning more than ``SPAN_M`` (viewpoint heights from the graphs, by viewpoint id)."""
    z: dict[str, float] = {}
    spanning: set[str] = set()
    for g in graphs:
        heights = np.asarray(g.positions, dtype=np.float64)[:, 2] if g.n else np.zeros(0)
        z.update(zip(g.ids, heights.tolist()))
        if len(heights) and heights.max() - heights.min() > SPAN_M:
            spanning.update(g.ids)
    climbing = in_spanning = climbing_in_spanning = 0
    for e in episodes:
        dz = np.abs(np.diff([z[v] for v in e.path]))
        climbs = bool(len(dz) and dz.max() > CLIMB_M)
        inside = e.path[0] in spanning
        climbing += climbs
        in_spanning += inside
        climbing_in_spanning += climbs and inside
    return {"paths_climbing": climbing, "paths_in_spanning": in_spanning, "paths_climbing_in_spanning": climbing_in_spanning}


# ---------------------------------------------------------------- houses


def world_statistics(houses: Sequence[dict]) -> dict:
    """Distinct room types, and distinct object names over objects, of house records."""
    types = sorted({r["type"] for h in houses for r in h.get("rooms", [])})
    names = {o["category"] for h in houses for o in h.get("objects", [])}
    return {"room_types": len(types), "room_type_names": types, "object_names": len(names),
            "objects": sum(len(h.get("objects", [])) for h in houses)}


# ---------------------------------------------------------------- the section


def _of(a: int, b: int) -> str:
    return f"{a:,} of {b:,} ({a / b:.1%})" if b else "—"


def _share(a: int, b: int) -> str:
    return f"{a / b:.1%} ({a:,} of {b:,})" if b else "—"


def run_statistics(graphs: Sequence, houses: Sequence[dict], episodes: Sequence, rng: np.random.Generator) -> dict:
    """Everything the table shows of the run, from its train houses and their seed episodes."""
    texts = [t for e in episodes for t in e.instructions]
    ref = reference()["r2r_train"]
    n = min(len(texts), ref["instructions"])
    sample = texts if n == len(texts) else [texts[i] for i in sorted(rng.choice(len(texts), n, replace=False))]
    r2r_at_n = vocabulary_at(ref["vocabulary_at"], n) if n else None
    return {
        **height_statistics(graphs), **shape_statistics(graphs), **world_statistics(houses),
        **path_statistics(episodes), **climbing_paths(graphs, episodes),
        "mentions": mentions(texts), "vocabulary": vocabulary(texts),
        "same_size": {"n": n, "run": vocabulary(sample), "r2r": r2r_at_n},
    }


def build(r: Report) -> dict:
    d = r.data
    train = [s for s in d.scans if d.split[s] == "train"]
    if not train:
        r.metrics["realism"] = {}
        return section("realism", "Realism against Matterport3D and R2R",
                       absent="No train houses (houses/<scan>.json with split train).")
    keep = set(train)
    episodes = [e for e in d.source_eps if e.scan in keep]
    run = run_statistics([d.graphs[s] for s in train], [d.houses[s] for s in train], episodes,
                         np.random.default_rng(r.seed))
    ref = reference()
    mp, rv, r2 = ref["mp3d"], ref["reverie"], ref["r2r_train"]
    ins, ref_ins = run.get("instructions", 0), r2["instructions"]
    same = run["same_size"]

    def num(v, fmt):
        return "—" if v is None else format(v, fmt)

    rows = [
        [f"houses spanning more than {SPAN_M:g} m of height", _of(run["houses_spanning"], run["houses"]),
         _of(mp["houses_spanning"], mp["houses"])],
        [f"navigable edges climbing more than {CLIMB_M:g} m", _of(run["edges_climbing"], run["edges"]),
         _of(mp["edges_climbing"], mp["edges"])],
        [f"paths with an edge climbing more than {CLIMB_M:g} m (in houses spanning more than {SPAN_M:g} m)",
         f"{_share(run['paths_climbing'], run['paths'])} ({_share(run['paths_climbing_in_spanning'], run['paths_in_spanning'])})",
         f"{_share(r2['paths_climbing'], r2['paths'])} ({_share(r2['paths_climbing_in_spanning'], r2['paths_in_spanning'])})"],
        *[[f"instructions {MENTION_LABELS.get(k, 'mentioning ' + k)}", _share(run["mentions"][k], ins),
           _share(r2["mentions"][k], ref_ins)] for k in MENTIONS],
        ["room types", f"{run['room_types']} ({', '.join(run['room_type_names'])})",
         f"{mp['region_codes']} Matterport region codes ({mp['region_types_labelled']} less 'no label' and 'junk')"],
        ["object names (distinct names / objects)", f"{run['object_names']:,} / {run['objects']:,}",
         f"{rv['object_names']:,} / {rv['objects']:,} (REVERIE)"],
        ["vocabulary of the instructions (words / instructions)", f"{run['vocabulary']:,} / {ins:,}",
         f"{r2['vocabulary']:,} / {ref_ins:,}"],
        [f"vocabulary at the same number of instructions ({same['n']:,})",
         f"{same['run']:,}" + (f" ({same['run'] / same['r2r']:.2f} of R2R's)" if same["r2r"] else ""),
         num(same["r2r"], ",.0f")],
        ["viewpoints per house, median (min-max)",
         f"{num(run.get('viewpoints_median'), 'g')} ({run.get('viewpoints_min', '—')}-{run.get('viewpoints_max', '—')})",
         f"{mp['viewpoints_median']:g} ({mp['viewpoints_min']}-{mp['viewpoints_max']})"],
        ["mean degree", num(run.get("mean_degree"), ".2f"), f"{mp['mean_degree']:.2f}"],
        ["mean edge length (m)", num(run.get("mean_edge_m"), ".2f"), f"{mp['mean_edge_m']:.2f}"],
        ["path length, viewpoints mean (min-max)",
         f"{num(run.get('path_nodes_mean'), '.1f')} ({run.get('path_nodes_min', '—')}-{run.get('path_nodes_max', '—')})",
         f"{r2['path_nodes_mean']:.1f} ({r2['path_nodes_min']}-{r2['path_nodes_max']})"],
        ["path length, metres mean", num(run.get("path_m_mean"), ".1f"), f"{r2['path_m_mean']:.1f}"],
        ["instruction length, words mean", num(run.get("words_mean"), ".1f"), f"{r2['words_mean']:.1f}"],
    ]
    r.metrics["realism"] = {"run": run, "reference": REFERENCE_NAME}
    files = ", ".join(f"{s['file']} ({s['sha256'][:12]})" for s in ref["sources"])
    notes = [
        f"This run: train houses {len(train)} (graphs, houses/<scan>.json), their seed instructions {ins:,}. "
        "Heights are viewpoint positions (z); edges the navigation graph's, each once; words "
        "stages.lib.textmetrics.tokens; a mention is a whole word (stairs or steps: "
        + ", ".join(STAIR_WORDS) + ").",
        f"Vocabulary grows with the number of instructions: the second vocabulary row compares "
        f"{same['n']:,} instructions of each (this run: a seeded sample where it has more; R2R: "
        "its vocabulary at fixed sizes, interpolated log-log).",
        f"Matterport3D / R2R: {REFERENCE_NAME}, computed by {ref['script']} from {files} "
        "(sha256 prefixes; shared/data/PROVENANCE.md).",
    ]
    return section("realism", "Realism against Matterport3D and R2R", notes=notes,
                   tables=[table(["statistic", "this run", "Matterport3D / R2R"], rows)])
