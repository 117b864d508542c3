"""Instructions: lengths, vocabulary, duplicates and landmarks, source against generated."""
from __future__ import annotations

import numpy as np

from stages.qa import metrics as m
from stages.qa import report as html
from stages.qa.builder import GROUPS, Report, section, table


def build(r: Report) -> dict:
    from stages.world.catalog import CATEGORIES, ROOM_TYPES

    d = r.data
    landmarks = [v[1] for v in CATEGORIES.values()] + list(ROOM_TYPES)
    texts = {"source": [t for e in d.source_eps for t in e.instructions],
             "generated": [t for e in d.generated_eps for t in e.instructions]}
    stats = {g: m.instruction_statistics(texts[g], landmarks) for g in GROUPS}
    if texts["generated"] and texts["source"]:
        rng = np.random.default_rng(r.seed)
        k = min(r.params.bleu_hypotheses, len(texts["generated"]))
        sample = [texts["generated"][i] for i in sorted(rng.choice(len(texts["generated"]), k, replace=False))]
        stats["generated"]["bleu4_vs_source_pool"] = m.pooled_bleu(sample, texts["source"])
        stats["generated"]["bleu_hypotheses"] = k
    r.metrics["instructions"] = stats
    if not any(texts.values()):
        return section("instructions", "Instructions", absent="No annotations (R2R_source.json, R2R_generated.json).")
    keys = [("instructions", "instructions"), ("mean_words", "mean words (R2R: 29 in the paper, 26.3 by whitespace)"),
            ("median_words", "median words"), ("vocabulary", "vocabulary (words and marks)"),
            ("duplicate_rate", "duplicate rate"), ("bleu4_vs_source_pool", "BLEU-4 against the source pool")]
    rows = [[label] + [stats[g].get(k) for g in GROUPS] for k, label in keys]
    top = [[g, ", ".join(f"{w} ({c})" for w, c in stats[g].get("top_landmarks", [])) or "none of the catalogue's landmarks"]
           for g in GROUPS if texts[g]]
    lengths = {g: np.array([len(m.words(t)) for t in texts[g]]) for g in GROUPS}
    img = r.plot("instruction_lengths", html.histogram(lengths, "words", "Instruction length",
                 {"R2R paper mean 29": 29.0, "R2R whitespace mean 26.3": 26.3}, integer=True),
                 "Words per instruction against Room-to-Room.")
    return section("instructions", "Instructions", tables=[table(["", "source", "generated"], rows),
                   table(["", "most common landmarks"], top, "Landmarks")], images=[img],
                   notes=["BLEU against the source pool scores phrasing overlap with the seed instructions, not fit to the path."])
