"""The CLIP-like encoder's retrieval and the speaker's BLEU, from their metrics files."""
from __future__ import annotations

from schemas.errors import read_json
from stages.qa.builder import Report, flatten, section, table


def build(r: Report) -> dict:
    files = sorted((r.data.ds.root / "checkpoints").glob("*_metrics.json"))
    r.metrics["models"] = {}
    if not files:
        return section("models", "CLIP retrieval and speaker", absent="No checkpoints/*_metrics.json.")
    tables = []
    for f in files:
        values = read_json(f)
        r.metrics["models"][f.stem] = values
        tables.append(table(["metric", "value"], flatten(values if isinstance(values, dict) else {"value": values}), f.stem))
    return section("models", "CLIP retrieval and speaker", tables=tables)
