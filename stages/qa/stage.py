"""Stage ``qa``: ``qa/report.html`` (one self-contained page), ``qa/metrics.json`` and ``qa/*.png``.

It reads whatever the other stages left and says plainly which inputs are absent. Its input key
is the other stages' completion markers (which hash every file they wrote) and the dataset's
small files, so the report is redone when the dataset changed, not when only the manifest did.
A failed export check fails the stage (after the report is written, so it can be read): the run
and ``envdream qa`` exit non-zero naming the check, on every rerun until the dataset is fixed.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import CheckFailed, Stage, TaskContext
from schemas.errors import read_json
from schemas.layout import LAYOUT, Dataset
from stages import REGISTRY
from stages.features.stage import feature_name
from stages.qa import checks as qa_checks
from stages.qa.builder import build_report, finite



class QAConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    panorama_houses: int = Field(4, ge=0, description="Generated houses shown in the panorama grid.")
    thumbnail_width: int = Field(256, ge=32, description="Width of the panorama thumbnails, pixels.")
    grid_width: int = Field(960, ge=64, description="Width of the dreamer's image grids in the report, pixels.")
    bleu_hypotheses: int = Field(2000, ge=1, description="Generated instructions scored by BLEU against the source pool (a seeded sample).")
    dreamer_houses: int = Field(4, ge=1, description="House pairs each dreamer checkpoint dreams afresh for its metrics.")
    dreamer_panoramas: int = Field(48, ge=1, description="Panoramas measured per house pair (its key nodes, then others evenly spread): the default houses with levels have about 130 viewpoints, and measuring all of them took most of QA's 12 minutes.")
    usd_validate: int = Field(0, ge=0, description="Scenes run through pxr's validators (0 = every scene).")
    mcap_full_reads: int = Field(1, ge=0, description="Shards read back message by message (every shard's summary is checked).")


class QAStage(Stage):
    name = "qa"
    needs = tuple(row[0] for row in REGISTRY if row[0] != "qa")  # it reports on everything
    config_key = "qa"
    reads = "everything the other stages wrote"
    writes = f"{LAYOUT.qa_report_path}, {LAYOUT.qa_metrics_path}, {LAYOUT.qa_figure_path('*')}"
    reads_config = ("features.encoder",)
    parallel = False
    params: QAConfig

    def tasks(self, root: Path) -> list[str]:
        return ["report"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        files = sorted(p for p in (ds.state_dir / "done").glob("*/*.json") if p.parent.name != self.name)
        # The small files the checks read, so that a hand-edited dataset is re-checked too; the
        # big ones (shards, features, scenes) are covered by the markers of the stages that wrote them.
        for folder, pattern in ((ds.connectivity_dir, "*"), (ds.annotations_dir, "*.json"),
                                (ds.shards_dir, ds.shard_index_path.name), (ds.rooms_dir, "*.json"),
                                (ds.houses_dir, "*.json"), (ds.checkpoints_dir, ds.train_metrics_path("*").name)):
            files += sorted(folder.glob(pattern))
        return files

    def task_fingerprint(self, task: str, leave_out: frozenset[str] = frozenset()) -> str:
        """The stage's fingerprint and the contents of the reference figures the repo ships (R2R's
        language, Matterport3D's and R2R's statistics): a regenerated one redoes the report. By
        content, not path, so that a dataset keeps its key when the checkout moves."""
        from stages.qa.metrics import R2R_LANGUAGE
        from stages.qa.sections.realism import REFERENCE

        h = hashlib.sha256(super().task_fingerprint(task, leave_out).encode())
        for path in (R2R_LANGUAGE, REFERENCE):
            h.update(path.read_bytes())
        return h.hexdigest()

    def run(self, ctx: TaskContext) -> dict:
        encoder = feature_name(self.setting("features.encoder"))
        html, metrics, pngs = build_report(ctx.root, self.params, encoder, ctx.seed, ctx.device)
        for name, png in pngs.items():
            ctx.write_bytes(ctx.out.qa_figure_path(name), png)
        ctx.write_text(ctx.out.qa_metrics_path, json.dumps(finite(metrics), indent=1, sort_keys=True))
        ctx.write_text(ctx.out.qa_report_path, html)
        failed = sum(c["status"] == qa_checks.FAILED for c in metrics["checks"])
        return {"checks_failed": failed, "plots": len(pngs)}

    def verify(self, root: Path) -> None:
        path = Dataset(root).qa_metrics_path
        failed = [c for c in read_json(path)["checks"] if c["status"] == qa_checks.FAILED]
        if failed:
            names = "; ".join(f"{c['name']} ({c['detail']})" for c in failed)
            raise CheckFailed(f"{len(failed)} QA check(s) failed: {names}; see {Dataset(root).qa_report_path}")
