"""The QA report's builder: reads the dataset once, runs each section, renders one HTML page.

A section (``stages/qa/sections/<name>.py``) is a function ``build(report) -> dict`` that reads
``report.data``, adds its figures with ``report.plot`` and its numbers to ``report.metrics``, and
returns the section for the template (``section``, ``table``). Errors propagate: a report that
cannot compute a number fails, it does not print "could not compute".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from schemas.errors import read_json
from schemas.layout import LAYOUT, Dataset
from schemas.r2r import R2REpisode
from stages.lib.graphlib import dataset_graph
from stages.qa import report as html

GROUPS = ("source", "generated")
EXPORTED_SPLITS = ("train", "heldout", "generated")


def group_of(split: str) -> str:
    return "generated" if split == "generated" else "source"


def section(sid: str, title: str, **kw) -> dict:
    return {"id": sid, "title": title, "absent": kw.get("absent"), "notes": kw.get("notes", []),
            "tables": kw.get("tables", []), "images": kw.get("images", []),
            "pano_rows": kw.get("pano_rows", []), "pano_headers": kw.get("pano_headers", [])}


def table(headers, rows, caption: str | None = None) -> dict:
    return {"headers": list(headers), "rows": [list(r) for r in rows], "caption": caption}


def flatten(values: dict, prefix: str = "") -> list[list]:
    """Nested metrics as (dotted key, value) rows; short lists are joined."""
    rows = []
    for k, v in values.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            rows += flatten(v, key + ".")
        elif isinstance(v, (int, float, str, bool)) or v is None:
            rows.append([key, v])
        elif isinstance(v, (list, tuple)) and len(v) <= 8:
            rows.append([key, ", ".join(html._num(x) for x in v)])
    return rows


def finite(obj):
    """NaN and infinities as null, so that metrics.json is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


@dataclass
class ReportData:
    """Everything the sections read, loaded once through the schemas (a bad file stops with its
    name, record and field). Houses and rooms may be absent (a folder of real connectivity files)."""

    ds: Dataset
    scans: list[str]
    houses: dict[str, dict]
    rooms: dict[str, dict]
    split: dict[str, str]
    graphs: dict
    exported: dict[str, list[R2REpisode]]
    source_eps: list[R2REpisode]
    generated_eps: list[R2REpisode]
    manifest: dict

    @classmethod
    def load(cls, root: Path) -> "ReportData":
        ds = Dataset(root)
        scans = ds.scans()
        houses = {s: ds.house(s).model_dump(mode="json") for s in scans if ds.house_path(s).is_file()}
        rooms = {s: ds.rooms(s).model_dump(mode="json") for s in scans if ds.rooms_path(s).is_file()}
        exported = {str(LAYOUT.r2r_path(split)): ds.episodes(split) for split in EXPORTED_SPLITS
                    if ds.r2r_path(split).is_file()}
        manifest = read_json(ds.manifest_path) if ds.manifest_path.is_file() else {}
        return cls(
            ds=ds, scans=scans, houses=houses, rooms=rooms,
            split={s: houses.get(s, {}).get("split", "unknown") for s in scans},
            graphs={s: dataset_graph(ds, s) for s in scans}, exported=exported,
            source_eps=ds.episodes("source") if ds.source_r2r_path.is_file() else [],
            generated_eps=ds.episodes("generated") if ds.generated_r2r_path.is_file() else [],
            manifest=manifest if isinstance(manifest, dict) else {},
        )

    def in_group(self, group: str) -> list[str]:
        return [s for s in self.scans if group_of(self.split[s]) == group]


@dataclass
class Report:
    """What a section builds into: the data, the QA settings, and the figures and metrics so far."""

    data: ReportData
    params: object
    encoder: str
    """The feature set's file name (features/<encoder>.hdf5)."""
    seed: int
    device: str
    pngs: dict[str, bytes] = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)

    def plot(self, name: str, png: bytes, caption: str) -> dict:
        self.pngs[name] = png
        return {"uri": html.data_uri(png), "caption": caption}


def build_report(root: Path, params, encoder: str, seed: int, device: str) -> tuple[str, dict, dict[str, bytes]]:
    """(report HTML, metrics, PNGs by name) of the dataset at ``root``."""
    from stages.qa.sections import SECTIONS

    report = Report(ReportData.load(Path(root)), params, encoder, seed, device)
    sections = [build(report) for build in SECTIONS]
    d = report.data
    header = [f"{len(d.scans)} houses ({len(d.in_group('source'))} source, {len(d.in_group('generated'))} generated)",
              f"profile {d.manifest.get('config', {}).get('profile', '?')}, seed {d.manifest.get('seed', '?')}; "
              + ", ".join(f"{k} {v}" for k, v in sorted(d.manifest.get("versions", {}).items()))]
    page = html.render_html({"title": "envdream dataset QA report", "header": header, "sections": sections})
    return page, report.metrics, report.pngs
