"""The CLIP-like encoder's retrieval and the speaker's caption metrics, from their metrics files."""
from __future__ import annotations

from schemas.errors import read_json
from schemas.layout import LAYOUT
from stages.qa.builder import Report, flatten, section, table

CAPTION = ("bleu1", "bleu4", "rouge_l", "meteor", "cider", "spice")


def speaker_table(values: dict) -> dict:
    """Held-out caption metrics of the speaker beside always writing the most common instruction."""
    who = (values["speaker"], values["most_common_instruction"])
    rows = [[k] + [w.get(k) for w in who] for k in CAPTION if any(k in w for w in who)]
    rows += [[f"{k} (not run)", why, why] for k, why in values["speaker"].get("unavailable", {}).items()]
    caption = f"speaker on {values['eval_paths']} held-out paths; baseline: \"{values['baseline_instruction']}\""
    return table(["metric", "speaker", "most common instruction"], rows, caption)


def build(r: Report) -> dict:
    files = sorted(r.data.ds.checkpoints_dir.glob(r.data.ds.train_metrics_path("*").name))
    r.metrics["models"] = {}
    if not files:
        return section("models", "CLIP retrieval and speaker", absent=f"No {LAYOUT.train_metrics_path('*')}.")
    tables = []
    for f in files:
        values = read_json(f)
        r.metrics["models"][f.stem] = values
        if f.stem == "speaker_metrics" and isinstance(values, dict) and "most_common_instruction" in values:
            tables.append(speaker_table(values))
            rest = {k: v for k, v in values.items() if k not in ("speaker", "most_common_instruction")}
            tables.append(table(["metric", "value"], flatten(rest), f.stem))
        else:
            tables.append(table(["metric", "value"], flatten(values if isinstance(values, dict) else {"value": values}), f.stem))
    return section("models", "CLIP retrieval and speaker", tables=tables)
