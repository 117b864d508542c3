"""The dreamer: its last image grids and loss curves, and the metrics of its dreams."""
from __future__ import annotations

from stages.dreamer.config import CHECKPOINT, FIGURES
from stages.dreamer.metrics import compute_dreamer_metrics
from stages.qa import report as html
from stages.qa.builder import Report, flatten, section, table


def build(r: Report) -> dict:
    images = _figures(r)
    if not (r.data.ds.root / CHECKPOINT).is_file():
        r.metrics["dreamer"] = None
        return section("dreamer", "Dreamer", absent=f"No {CHECKPOINT} (the train-dreamer stage has not run).", images=images)
    values = compute_dreamer_metrics(r.data.ds.root, r.params.dreamer_houses, r.seed, r.device)
    r.metrics["dreamer"] = values
    return section("dreamer", "Dreamer", tables=[table(["metric", "value"], flatten(values))], images=images)


def _figures(r: Report) -> list[dict]:
    """Per training run (the full model, the ablation): its last image grid and its losses."""
    figures = r.data.ds.root / FIGURES
    images = []
    for tag, label in (("full", "full model"), ("noreg", "without L_reg")):
        grids = sorted(figures.glob(f"{tag}_grid_*.png"))
        png = html.thumbnail(grids[-1], r.params.grid_width) if grids else None
        if png:
            step = int(grids[-1].stem.rsplit("_", 1)[1])
            images.append(r.plot(f"dreamer_{tag}_grid", png,
                                 f"{label}, step {step}: each row I_A, I_B, I_C = G([f_B^T, f_A^S]) "
                                 "(B's texture on A's semantics), I_D = G([f_A^T, f_B^S])."))
        losses = figures / f"{tag}_losses.png"
        if losses.is_file():
            images.append(r.plot(f"dreamer_{tag}_losses", losses.read_bytes(), f"{label}: training losses."))
    return images
