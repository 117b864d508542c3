"""Stage ``qa``: ``qa/report.html`` (one self-contained page), ``qa/metrics.json`` and ``qa/*.png``.

It reads whatever the other stages left and says plainly which inputs are absent. Its input key
is the other stages' completion markers (which hash every file they wrote) and the dataset's
small files, so the report is redone when the dataset changed, not when only the manifest did.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.errors import read_json
from schemas.house import HouseFile
from schemas.r2r import load_r2r
from schemas.rooms import load_rooms
from stages.export.trainer_files import (
    GENERATED_ANNOTATIONS, SOURCE_ANNOTATIONS, annotation_file, load_graph, viewpoint_rooms,
)
from stages.features import connectivity_scans, feature_name, pano_path
from stages.qa import checks as qa_checks
from stages.qa import metrics as m
from stages.qa import report

REPORT = "qa/report.html"
METRICS = "qa/metrics.json"
GROUPS = ("source", "generated")
EXPORTED_SPLITS = ("train", "heldout", "generated")


class QAConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    panorama_houses: int = Field(4, ge=0, description="Generated houses shown in the panorama grid.")
    thumbnail_width: int = Field(256, ge=32, description="Width of the panorama thumbnails, pixels.")
    grid_width: int = Field(960, ge=64, description="Width of the dreamer's image grids in the report, pixels.")
    bleu_hypotheses: int = Field(2000, ge=1, description="Generated instructions scored by BLEU against the source pool (a seeded sample).")
    usd_validate: int = Field(0, ge=0, description="Scenes run through pxr's validators (0 = every scene).")
    mcap_full_reads: int = Field(1, ge=0, description="Shards read back message by message (every shard's summary is checked).")


def _group(split: str) -> str:
    return "generated" if split == "generated" else "source"


def _finite(obj):
    """NaN and infinities as null, so that metrics.json is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _section(sid: str, title: str, **kw) -> dict:
    return {"id": sid, "title": title, "absent": kw.get("absent"), "notes": kw.get("notes", []),
            "tables": kw.get("tables", []), "images": kw.get("images", []),
            "pano_rows": kw.get("pano_rows", []), "pano_headers": kw.get("pano_headers", [])}


def _table(headers, rows, caption: str | None = None) -> dict:
    return {"headers": list(headers), "rows": [list(r) for r in rows], "caption": caption}


class QAStage(Stage):
    name = "qa"
    config_key = "qa"
    reads = "everything the other stages wrote"
    writes = f"{REPORT}, {METRICS}, qa/*.png"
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
        builder = ReportBuilder(ctx.root, self.params, self.config, ctx.seed)
        html, metrics, pngs = builder.build()
        for name, png in pngs.items():
            ctx.write_bytes(f"qa/{name}.png", png)
        ctx.write_text(METRICS, json.dumps(_finite(metrics), indent=1, sort_keys=True))
        ctx.write_text(REPORT, html)
        failed = sum(c["status"] == qa_checks.FAILED for c in metrics["checks"])
        return {"checks_failed": failed, "plots": len(pngs)}


class ReportBuilder:
    def __init__(self, root: Path, params: QAConfig, config, seed: int):
        self.root = Path(root)
        self.p = params
        self.config = config
        self.seed = seed
        self.pngs: dict[str, bytes] = {}
        self.metrics: dict = {}

    def plot(self, name: str, png: bytes, caption: str) -> dict:
        self.pngs[name] = png
        return {"uri": report.data_uri(png), "caption": caption}

    # ------------------------------------------------------------ inputs

    def _load(self) -> None:
        root = self.root
        self.scans = connectivity_scans(root)
        # Read once, through their schemas, so a bad file stops with its name, record and field.
        # Either may be absent (a folder of real connectivity files has neither).
        self.houses: dict[str, dict] = {}
        self.rooms: dict[str, dict] = {}
        for s in self.scans:
            house, rooms = root / "houses" / f"{s}.json", root / "rooms" / f"{s}.json"
            if house.is_file():
                self.houses[s] = HouseFile.load(house).model_dump(mode="json")
            if rooms.is_file():
                self.rooms[s] = load_rooms(rooms).model_dump(mode="json")
        self.split = {s: self.houses.get(s, {}).get("split", "unknown") for s in self.scans}
        self.graphs = {s: load_graph(root, s) for s in self.scans}
        self.exported = {}
        for split in EXPORTED_SPLITS:
            path = root / annotation_file(split)
            if path.is_file():
                self.exported[annotation_file(split)] = load_r2r(path)
        src = root / SOURCE_ANNOTATIONS
        self.source_eps = load_r2r(src) if src.is_file() else []
        gen = root / GENERATED_ANNOTATIONS
        self.generated_eps = load_r2r(gen) if gen.is_file() else []

    def build(self) -> tuple[str, dict, dict[str, bytes]]:
        self._load()
        sections = [self.checks(), self.counts(), self.graph(), self.partition(), self.panoramas(),
                    self.dreamer(), self.models(), self.instructions(), self.trajectories()]
        manifest = self._manifest()
        header = [f"{len(self.scans)} houses "
                  f"({sum(_group(v) == 'source' for v in self.split.values())} source, "
                  f"{sum(v == 'generated' for v in self.split.values())} generated)",
                  f"profile {manifest.get('config', {}).get('profile', '?')}, seed {manifest.get('seed', '?')}; "
                  + ", ".join(f"{k} {v}" for k, v in sorted(manifest.get("versions", {}).items()))]
        html = report.render_html({"title": "envdream dataset QA report", "header": header, "sections": sections})
        return html, self.metrics, self.pngs

    def _manifest(self) -> dict:
        path = self.root / "manifest.json"
        if not path.is_file():
            return {}
        rec = read_json(path)
        return rec if isinstance(rec, dict) else {}

    # ------------------------------------------------------------ sections

    def checks(self) -> dict:
        root = self.root
        annotated = {ep.scan for eps in self.exported.values() for ep in eps}
        enc = feature_name(getattr(getattr(self.config, "features", None), "encoder", "clip"))
        results = qa_checks.path_checks(self.exported, self.graphs)
        results += [
            qa_checks.feature_check(root, self.graphs, enc),
            qa_checks.scans_check(root, self.scans, annotated),
            qa_checks.candidates_check(root, self.graphs),
            qa_checks.usd_check(root, self.scans, self.p.usd_validate),
            qa_checks.mcap_check(root, self.p.mcap_full_reads),
        ]
        self.metrics["checks"] = [c.as_dict() for c in results]
        rows = [[c.name, {"cls": c.status, "text": c.status}, c.detail] for c in results]
        failed = sum(c.status == qa_checks.FAILED for c in results)
        note = f"{failed} failed." if failed else "No check failed."
        return _section("checks", "Export checks", notes=[note + " Absent means the input is not in the dataset."],
                        tables=[_table(["check", "status", "detail"], rows)])

    def counts(self) -> dict:
        stages = self._manifest().get("stages", {})
        self.metrics["counts"] = {k: {"tasks": v.get("tasks"), "stats": v.get("stats", {})} for k, v in stages.items()}
        if not stages:
            return _section("counts", "Counts per stage", absent="No manifest.json (or no stage has run).")
        rows = []
        for name, st in stages.items():
            stats = ", ".join(f"{k} {report._num(v, 1)}" for k, v in sorted(st.get("stats", {}).items()))
            rows.append([name, st.get("tasks", 0), stats])
        # No timings and no "ran this time": the report of a dataset is the same bytes however
        # its run went (killed and resumed or not); stats are totals over every task's marker.
        return _section("counts", "Counts per stage", tables=[_table(["stage", "tasks", "stats"], rows)])

    def graph(self) -> dict:
        if not self.scans:
            self.metrics["graph"] = {}
            return _section("graph", "Navigation graphs", absent="No connectivity files.")
        stats = {g: m.graph_statistics([self.graphs[s] for s in self.scans if _group(self.split[s]) == g]) for g in GROUPS}
        stats["mp3d_reference"] = m.MP3D_REFERENCE
        self.metrics["graph"] = stats
        keys = [("houses", "houses"), ("viewpoints_per_house", "viewpoints per house"), ("mean_edge_m", "mean edge (m)"),
                ("median_edge_m", "median edge (m)"), ("mean_degree", "mean degree"), ("connected_fraction", "connected houses")]
        rows = [[label] + [stats[g].get(k) for g in (*GROUPS, "mp3d_reference")] for k, label in keys]
        lengths = {g: np.concatenate([[w for _, _, w in self.graphs[s].edges()] for s in self.scans
                                      if _group(self.split[s]) == g] or [[]]) for g in GROUPS}
        degrees = {g: np.concatenate([self.graphs[s].degrees() for s in self.scans if _group(self.split[s]) == g] or [[]])
                   for g in GROUPS}
        images = [
            self.plot("edge_lengths", report.histogram(lengths, "edge length (m)", "Edge lengths",
                      {"MP3D mean 2.27 m": 2.27, "MP3D median 2.06 m": 2.06}), "Edge lengths against Matterport3D's."),
            self.plot("degrees", report.histogram(degrees, "degree", "Viewpoint degree", {"MP3D mean 4.06": 4.06},
                      integer=True), "Degrees of the included viewpoints."),
        ]
        for g in GROUPS:
            first = next((s for s in self.scans if _group(self.split[s]) == g), None)
            if first is not None:
                images.append(self.plot(f"map_{g}", report.graph_map(self.graphs[first], self.rooms.get(first),
                                        f"{first} ({g})"), f"{first}: the graph seen from above, viewpoints coloured by partition room, key nodes starred."))
        return _section("graph", "Navigation graphs",
                        notes=["Edges: unobstructed pairs of included viewpoints, Euclidean length (as trainers load them)."],
                        tables=[_table(["", "source", "generated", "Matterport3D"], rows)], images=images)

    def partition(self) -> dict:
        per_group: dict[str, list] = {g: [] for g in GROUPS}
        for s in self.scans:
            if s in self.rooms:
                truth = viewpoint_rooms(self.houses.get(s, {}))
                per_group[_group(self.split[s])].append((self.rooms[s], truth))
        stats = {g: m.partition_statistics(per_group[g]) for g in GROUPS}
        self.metrics["partition"] = stats
        if not any(per_group.values()):
            return _section("partition", "Partition", absent="No rooms/<scan>.json (the partition stage has not run).")
        keys = [("houses", "houses"), ("key_node_fraction", "key-node fraction (KED: 0.10)"), ("rooms_per_house", "rooms per house"),
                ("viewpoints_per_room", "viewpoints per room"), ("purity", "purity vs ground-truth rooms"),
                ("adjusted_rand_index", "adjusted Rand index vs ground truth"), ("houses_with_truth", "houses with ground truth")]
        rows = [[label] + [stats[g].get(k) for g in GROUPS] for k, label in keys]
        return _section("partition", "Partition (key nodes and rooms)",
                        notes=["Purity: share of viewpoints whose room's majority ground-truth room is their own. "
                               "ARI: 1 for the ground truth's partition, about 0 for chance."],
                        tables=[_table(["", "source", "generated"], rows)])

    def panoramas(self) -> dict:
        headers = ["layout source (house A)", "texture source (house B)", "generated"]
        rows = []
        width = self.p.thumbnail_width
        cell = lambda scan, vp: {"uri": self._thumb(scan, vp, width), "caption": f"{scan} / {vp}"}  # noqa: E731
        gens = [s for s in self.scans if self.split[s] == "generated"][: self.p.panorama_houses]
        for g in gens:
            dream = self.houses[g].get("dream") or {}
            vp_map = dream.get("vp_mapping") or {}
            vp = self._shown_viewpoint(g)
            a, b = dream.get("house_a"), dream.get("house_b")
            a_vp = vp_map.get(vp)
            b_vp = self._texture_source(a, a_vp, dream)
            rows.append([cell(a, a_vp) if a and a_vp else {"uri": None, "caption": "unknown"},
                         cell(b, b_vp) if b and b_vp else {"uri": None, "caption": "unknown"}, cell(g, vp)])
        self.metrics["panoramas"] = {"rows": len(rows)}
        if rows:
            return _section("panoramas", "Panoramas", pano_headers=headers, pano_rows=rows,
                            notes=["Each row: a generated panorama, the source panorama whose layout (depth, semantics) it keeps, "
                                   "and the panorama whose room texture it took."])
        sources = [s for s in self.scans if _group(self.split[s]) == "source"][: max(1, self.p.panorama_houses)]
        src_rows = [[cell(s, self._shown_viewpoint(s))] for s in sources if self.graphs[s].n]
        return _section("panoramas", "Panoramas", absent="No generated houses: source panoramas only.",
                        pano_headers=["source"], pano_rows=src_rows)

    def _thumb(self, scan: str, vp: str, width: int) -> str | None:
        png = report.thumbnail(pano_path(self.root, scan, vp), width)
        return report.data_uri(png) if png else None

    def _shown_viewpoint(self, scan: str) -> str | None:
        keys = self.rooms.get(scan, {}).get("key_nodes") or []
        if keys:
            return keys[0]
        g = self.graphs.get(scan)
        return g.ids[0] if g is not None and g.n else None

    def _texture_source(self, a: str | None, a_vp: str | None, dream: dict) -> str | None:
        for k in dream.get("key_node_mapping") or []:
            if k.get("viewpoint") == a_vp:
                return k.get("source_viewpoint")
        if a in self.rooms:
            for idx, members in enumerate(self.rooms[a]["rooms"]):
                if a_vp in members:
                    for r in dream.get("room_mapping") or []:
                        if r.get("room") == idx:
                            return r.get("source_viewpoint")
        mapping = dream.get("room_mapping") or []
        return mapping[0].get("source_viewpoint") if mapping else None

    def dreamer(self) -> dict:
        images = self._dreamer_figures()
        try:
            from stages.dreamer.metrics import compute_dreamer_metrics
        except ImportError:
            self.metrics["dreamer"] = None
            return _section("dreamer", "Dreamer", absent="The dreamer's metrics module is not built.", images=images)
        try:
            values = compute_dreamer_metrics(self.root)
        except Exception as exc:  # noqa: BLE001 - the report states why the section is empty
            self.metrics["dreamer"] = None
            return _section("dreamer", "Dreamer", absent=f"Could not compute: {type(exc).__name__}: {exc}", images=images)
        flat = _flatten(values or {})
        self.metrics["dreamer"] = values
        if not flat:
            return _section("dreamer", "Dreamer", absent="No generated houses to measure.", images=images)
        return _section("dreamer", "Dreamer", tables=[_table(["metric", "value"], flat)], images=images)

    def _dreamer_figures(self) -> list[dict]:
        """Per training run (the full model, the ablation): its last image grid and its losses."""
        from stages.dreamer.train import FIGURES

        figures = self.root / FIGURES
        images = []
        for tag, label in (("full", "full model"), ("noreg", "without L_reg")):
            grids = sorted(figures.glob(f"{tag}_grid_*.png"))
            png = report.thumbnail(grids[-1], self.p.grid_width) if grids else None
            if png:
                step = int(grids[-1].stem.rsplit("_", 1)[1])
                images.append(self.plot(f"dreamer_{tag}_grid", png,
                                        f"{label}, step {step}: each row I_A, I_B, I_C = G([f_B^T, f_A^S]) "
                                        "(B's texture on A's semantics), I_D = G([f_A^T, f_B^S])."))
            losses = figures / f"{tag}_losses.png"
            if losses.is_file():
                images.append(self.plot(f"dreamer_{tag}_losses", losses.read_bytes(), f"{label}: training losses."))
        return images

    def models(self) -> dict:
        files = sorted((self.root / "checkpoints").glob("*_metrics.json"))
        self.metrics["models"] = {}
        if not files:
            return _section("models", "CLIP retrieval and speaker", absent="No checkpoints/*_metrics.json.")
        tables = []
        for f in files:
            values = read_json(f)
            self.metrics["models"][f.stem] = values
            tables.append(_table(["metric", "value"], _flatten(values if isinstance(values, dict) else {"value": values}), f.stem))
        return _section("models", "CLIP retrieval and speaker", tables=tables)

    def instructions(self) -> dict:
        from stages.world.catalog import CATEGORIES, ROOM_TYPES

        landmarks = [v[1] for v in CATEGORIES.values()] + list(ROOM_TYPES)
        texts = {"source": [t for e in self.source_eps for t in e.instructions],
                 "generated": [t for e in self.generated_eps for t in e.instructions]}
        stats = {g: m.instruction_statistics(texts[g], landmarks) for g in GROUPS}
        if texts["generated"] and texts["source"]:
            rng = np.random.default_rng(self.seed)
            k = min(self.p.bleu_hypotheses, len(texts["generated"]))
            sample = [texts["generated"][i] for i in sorted(rng.choice(len(texts["generated"]), k, replace=False))]
            stats["generated"]["bleu4_vs_source_pool"] = m.pooled_bleu(sample, texts["source"])
            stats["generated"]["bleu_hypotheses"] = k
        self.metrics["instructions"] = stats
        if not any(texts.values()):
            return _section("instructions", "Instructions", absent="No annotations (R2R_source.json, R2R_generated.json).")
        keys = [("instructions", "instructions"), ("mean_words", "mean words (R2R: 29 in the paper, 26.3 by whitespace)"),
                ("median_words", "median words"), ("vocabulary", "vocabulary (words and marks)"),
                ("duplicate_rate", "duplicate rate"), ("bleu4_vs_source_pool", "BLEU-4 against the source pool")]
        rows = [[label] + [stats[g].get(k) for g in GROUPS] for k, label in keys]
        top = [[g, ", ".join(f"{w} ({c})" for w, c in stats[g].get("top_landmarks", [])) or "none of the catalogue's landmarks"]
               for g in GROUPS if texts[g]]
        lengths = {g: np.array([len(m.words(t)) for t in texts[g]]) for g in GROUPS}
        img = self.plot("instruction_lengths", report.histogram(lengths, "words", "Instruction length",
                        {"R2R paper mean 29": 29.0, "R2R whitespace mean 26.3": 26.3}, integer=True),
                        "Words per instruction against Room-to-Room.")
        return _section("instructions", "Instructions", tables=[_table(["", "source", "generated"], rows),
                        _table(["", "most common landmarks"], top, "Landmarks")], images=[img],
                        notes=["BLEU against the source pool scores phrasing overlap with the seed instructions, not fit to the path."])

    def trajectories(self) -> dict:
        eps = {"source": self.source_eps, "generated": self.generated_eps}
        stats = {g: m.trajectory_statistics(eps[g]) for g in GROUPS}
        self.metrics["trajectories"] = stats
        if not any(eps.values()):
            return _section("trajectories", "Trajectories", absent="No trajectories with annotations.")
        keys = [("paths", "paths"), ("houses", "houses"), ("mean_viewpoints", "viewpoints per path (R2R: 5-7)"),
                ("share_5_to_7_viewpoints", "share with 5-7 viewpoints"), ("mean_distance_m", "mean length (m; R2R about 10)"),
                ("median_distance_m", "median length (m)"), ("instructions_per_path", "instructions per path"),
                ("distinct_start_goal", "distinct (start, goal) share")]
        rows = [[label] + [stats[g].get(k) for g in GROUPS] for k, label in keys]
        steps = {g: np.array([len(e.path) for e in eps[g]]) for g in GROUPS}
        dist = {g: np.array([e.distance or 0.0 for e in eps[g]]) for g in GROUPS}
        images = [self.plot("path_viewpoints", report.histogram(steps, "viewpoints", "Viewpoints per path", integer=True),
                            "Viewpoints per path."),
                  self.plot("path_lengths", report.histogram(dist, "metres", "Path length", {"R2R about 10 m": 10.0}),
                            "Path lengths against Room-to-Room's.")]
        return _section("trajectories", "Trajectories", tables=[_table(["", "source", "generated"], rows)], images=images)


def _flatten(values: dict, prefix: str = "") -> list[list]:
    rows = []
    for k, v in values.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            rows += _flatten(v, key + ".")
        elif isinstance(v, (int, float, str, bool)) or v is None:
            rows.append([key, v])
        elif isinstance(v, (list, tuple)) and len(v) <= 8:
            rows.append([key, ", ".join(report._num(x) for x in v)])
    return rows
