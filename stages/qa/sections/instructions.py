"""Instructions: lengths, diversity and landmarks of source and generated, against real R2R."""
from __future__ import annotations

import numpy as np

from stages.lib import textmetrics as tm
from stages.qa import metrics as m
from stages.qa import report as html
from stages.qa.builder import GROUPS, Report, section, table

KEYS = [("instructions", "instructions"), ("mean_words", "mean words (R2R: 29 in the paper, 26.3 by whitespace)"),
        ("median_words", "median words"), ("vocabulary", "vocabulary (words)"), ("duplicate_rate", "duplicate rate"),
        ("distinct_1", "distinct-1"), ("distinct_2", "distinct-2"), ("js_unigram", "unigram JS divergence to R2R train"),
        ("js_bigram", "bigram JS divergence to R2R train"), ("bleu4_vs_source_pool", "BLEU-4 against the source pool")]
SAME_SIZE = [("duplicate_rate", "duplicate rate"), ("distinct_1", "distinct-1"), ("distinct_2", "distinct-2"),
             ("vocabulary", "vocabulary")]


def build(r: Report) -> dict:
    from stages.world.catalog import CATEGORIES, ROOM_TYPES

    d = r.data
    landmarks = [v[1] for v in CATEGORIES.values()] + list(ROOM_TYPES)
    texts = {"source": [t for e in d.source_eps for t in e.instructions],
             "generated": [t for e in d.generated_eps for t in e.instructions]}
    stats = {g: m.instruction_statistics(texts[g], landmarks) for g in GROUPS}
    rng = np.random.default_rng(r.seed)
    for g in GROUPS:
        stats[g].update(m.r2r_comparison(texts[g], rng))
    if texts["generated"] and texts["source"]:
        k = min(r.params.bleu_hypotheses, len(texts["generated"]))
        sample = [texts["generated"][i] for i in sorted(rng.choice(len(texts["generated"]), k, replace=False))]
        stats["generated"]["bleu4_vs_source_pool"] = tm.pooled_bleu4(sample, texts["source"])
        stats["generated"]["bleu_hypotheses"] = k
    r.metrics["instructions"] = stats
    if not any(texts.values()):
        return section("instructions", "Instructions", absent="No annotations (R2R_source.json, R2R_generated.json).")
    ref = m.r2r_language()
    r2r = {**ref["sizes"][max(ref["sizes"], key=int)], "mean_words": ref["mean_words"], "js_unigram": 0.0, "js_bigram": 0.0}
    rows = [[label] + [stats[g].get(k) for g in GROUPS] + [r2r.get(k)] for k, label in KEYS]
    tables = [table(["", "source", "generated", "R2R train"], rows)]
    for g in GROUPS:
        same = stats[g].get("same_size")
        if same:
            tables.append(table([f"on {same['n']} instructions", g, "R2R train", f"{g} / R2R"],
                                [[label, same["corpus"][k], same["r2r"][k],
                                  same["corpus"][k] / same["r2r"][k] if same["r2r"][k] else None] for k, label in SAME_SIZE],
                                f"{g.capitalize()} against R2R on the same number of instructions (a seeded sample; R2R: mean of 5 samples)"))
    top = [[g, ", ".join(f"{w} ({c})" for w, c in stats[g].get("top_landmarks", [])) or "none of the catalogue's landmarks"]
           for g in GROUPS if texts[g]]
    tables.append(table(["", "most common landmarks"], top, "Landmarks"))
    lengths = {g: np.array([len(m.words(t)) for t in texts[g]]) for g in GROUPS}
    img = r.plot("instruction_lengths", html.histogram(lengths, "words", "Instruction length",
                 {"R2R paper mean 29": 29.0, "R2R whitespace mean 26.3": 26.3}, integer=True),
                 "Words per instruction against Room-to-Room.")
    return section("instructions", "Instructions", tables=tables, images=[img],
                   notes=["BLEU against the source pool scores phrasing overlap with the seed instructions, not fit to the path.",
                          "R2R's figures are derived once from R2R train (data/language/r2r_reference.json, see its PROVENANCE.md)."])
