"""Stage ``qa``: ``qa/report.html`` (one self-contained page), ``qa/metrics.json`` and ``qa/*.png``.

It reads whatever the other stages left and says plainly which inputs are absent. Its input key
is the other stages' completion markers (which hash every file they wrote) and the dataset's
small files, so the report is redone when the dataset changed, not when only the manifest did.
A failed export check fails the stage (after the report is written, so it can be read): the run
and ``envdream qa`` exit non-zero naming the check, on every rerun until the dataset is fixed.
"""
from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import CheckFailed, Stage, TaskContext
from schemas.errors import read_json
from schemas.layout import Dataset
from stages import REGISTRY
from stages.features.stage import feature_name
from stages.qa import checks as qa_checks
from stages.qa.builder import build_report, finite

REPORT = "qa/report.html"
METRICS = "qa/metrics.json"


class QAConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    panorama_houses: int = Field(4, ge=0, description="Generated houses shown in the panorama grid.")
    thumbnail_width: int = Field(256, ge=32, description="Width of the panorama thumbnails, pixels.")
    grid_width: int = Field(960, ge=64, description="Width of the dreamer's image grids in the report, pixels.")
    bleu_hypotheses: int = Field(2000, ge=1, description="Generated instructions scored by BLEU against the source pool (a seeded sample).")
    dreamer_houses: int = Field(4, ge=1, description="House pairs each dreamer checkpoint dreams afresh for its metrics.")
    usd_validate: int = Field(0, ge=0, description="Scenes run through pxr's validators (0 = every scene).")
    mcap_full_reads: int = Field(1, ge=0, description="Shards read back message by message (every shard's summary is checked).")


class QAStage(Stage):
    name = "qa"
    needs = tuple(row[0] for row in REGISTRY if row[0] != "qa")  # it reports on everything
    config_key = "qa"
    reads = "everything the other stages wrote"
    writes = f"{REPORT}, {METRICS}, qa/*.png"
    reads_config = ("features.encoder",)
    parallel = False
    params: QAConfig

    def tasks(self, root: Path) -> list[str]:
        return ["report"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        root = Path(root)
        files = sorted(p for p in (root / ".state" / "done").glob("*/*.json") if p.parent.name != self.name)
        # The small files the checks read, so that a hand-edited dataset is re-checked too; the
        # big ones (shards, features, scenes) are covered by the markers of the stages that wrote them.
        for pattern in ("connectivity/*", "annotations/*.json", "shards/index.json", "rooms/*.json", "houses/*.json",
                        "checkpoints/*_metrics.json"):
            files += sorted(root.glob(pattern))
        return files

    def run(self, ctx: TaskContext) -> dict:
        encoder = feature_name(self.setting("features.encoder"))
        html, metrics, pngs = build_report(ctx.root, self.params, encoder, ctx.seed, ctx.device)
        for name, png in pngs.items():
            ctx.write_bytes(f"qa/{name}.png", png)
        ctx.write_text(METRICS, json.dumps(finite(metrics), indent=1, sort_keys=True))
        ctx.write_text(REPORT, html)
        failed = sum(c["status"] == qa_checks.FAILED for c in metrics["checks"])
        return {"checks_failed": failed, "plots": len(pngs)}

    def verify(self, root: Path) -> None:
        path = Dataset(root).root / METRICS
        failed = [c for c in read_json(path)["checks"] if c["status"] == qa_checks.FAILED]
        if failed:
            names = "; ".join(f"{c['name']} ({c['detail']})" for c in failed)
            raise CheckFailed(f"{len(failed)} QA check(s) failed: {names}; see {Dataset(root).root / REPORT}")
