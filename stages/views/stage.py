"""Stage ``views``: per-view depth statistics and object detections for the agents that read them.

Seed 000 (CNN+GRU) reads the depth and detections of the view it faces, KIM-Net the detections
of the panorama (``stages.nav.viewstats`` says what the tables hold). Cutting a house's depth
and instance panoramas into views costs about 30 ms a viewpoint, too much to redo in every
validation run, so this stage does it once, one task per house, writing
``features/views/<scan>.npz``. It is opt-in, as ``validate`` is: ``make validate`` runs it first.
"""
from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict

from pipeline.stage import CheckFailed, Stage, TaskContext
from schemas.errors import DataError
from schemas.layout import LAYOUT, Dataset


class ViewsConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ViewsStage(Stage):
    name = "views"
    needs = ("world", "dream")
    config_key = "views"
    reads = "houses/<scan>.json, connectivity/*, panos/<scan>/<vp>.depth.png|.inst.png (house A's for a dream)"
    writes = f"{LAYOUT.view_table_path('<scan>')}"

    def tasks(self, root: Path) -> list[str]:
        return Dataset(root).scans()

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        paths = [ds.house_path(task), ds.connectivity_path(task)]
        try:
            house = ds.house(task)
            for vp in ds.included_viewpoints(task):
                for kind in ("depth", "inst"):
                    own = ds.pano_path(task, vp, kind)
                    if not own.exists() and house.dream is not None and vp in house.dream.vp_mapping:
                        own = ds.pano_path(house.dream.house_a, house.dream.vp_mapping[vp], kind)
                    paths.append(own)
        except DataError:
            pass  # run() reports the bad file with its record and field
        return paths

    def run(self, ctx: TaskContext) -> dict[str, float]:
        from stages.nav.viewstats import ViewTables

        tables = ViewTables.build(ctx.data, [ctx.task])
        tables.save(ctx.output(ctx.out.view_table_path(ctx.task)))
        return {"viewpoints": len(tables.keys)}

    def verify(self, root: Path) -> None:
        missing = [s for s in self.tasks(root) if not Dataset(root).view_table_path(s).is_file()]
        if missing:
            raise CheckFailed(f"{LAYOUT.view_table_path(missing[0])} missing after the views stage ({len(missing)} houses)")
