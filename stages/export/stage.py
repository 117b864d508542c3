"""Stage ``export``: the dataset in the formats downstream trainers and tools read.

Four kinds of task, so that the heavy parts run in parallel and each redoes only what changed:
  ``trainer``       connectivity/scans.txt, annotations/R2R_{train,heldout}.json (the generated
                    split's R2R_generated.json is the caption stage's, checked here),
                    annotations/scanvp_candview_relangles.json, shards/index.json, the probe
                    graph (with skyboxes on, its placeholder skybox), the vocabularies and, with
                    a BERT tokenizer, R2R_<split>_enc.json (stages/export/trainer_files.py says
                    which trainer reads which)
  ``scene.<scan>``  scenes/<scan>.usdc, with texture files under scenes/textures/<scan>/
  ``skybox.<scan>`` sim/<scan>/matterport_skybox_images/<vp>_skybox_small.jpg and
                    _skybox_depth_small.png, Matterport3DSimulator's cube faces (stages/world/skybox.py)
  ``shard.<k>``     shards/episodes-<k>.mcap: episodes k*S .. (k+1)*S-1 of the episode order
The episode order is: source train, source held-out (file order of R2R_source.json), then the
generated houses in scan order (file order of annotations/generated/<scan>.json); one episode
per (path, instruction). Every path is checked against the trainers' graph before it is written.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.connectivity import PROBE_SCAN, PROBE_VIEWPOINT
from schemas.errors import DataError, read_json
from schemas.house import HouseFile
from schemas.layout import LAYOUT, Dataset
from schemas.r2r import R2REpisode, dump_r2r, load_r2r
from schemas.rooms import load_rooms
from stages.export.trainer_files import (
    CANDIDATES, GENERATED_ANNOTATIONS, PROBE_GRAPH, SCANS_TXT, SOURCE_ANNOTATIONS, VOCABS, annotation_file,
    build_vocab, candidates, check_paths, check_unique_path_ids, enc_file, encoded_record, load_bert_tokenizer,
    probe_graph,
)
from stages.lib.graphlib import dataset_graph

TRAINER = "trainer"
SHARD_INDEX = str(LAYOUT.shard_index_path)
GENERATED_DIR = str(LAYOUT.generated_dir)
SOURCE_ORDER = ("train", "heldout")
PROBE_SKYBOX_SIZE = 64
"""Face size of the probe's placeholder skybox when ``export.skybox_size`` is 0 (no panorama to
take it from)."""


class ExportConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    shard_episodes: int = Field(2000, ge=1, description="Episodes (instruction-trajectory pairs) per MCAP shard.")
    mcap_chunk_bytes: int = Field(4 << 20, ge=1024, description="Uncompressed size of an MCAP chunk.")
    view_width: int = Field(160, ge=8, description="Width of the JPEG views in the MCAP shards (4:3, 60 degree vertical FOV).")
    jpeg_quality: int = Field(85, ge=1, le=100, description="JPEG quality of the MCAP views.")
    scenes: bool = Field(True, description="Write USD scenes (scenes/<scan>.usdc).")
    skyboxes: bool = Field(True, description="Write Matterport3DSimulator skyboxes (sim/<scan>/matterport_skybox_images/).")
    skybox_size: int = Field(0, ge=0, description="Skybox face size in pixels; 0 = a quarter of the panorama width (its own resolution; Matterport3D's are 512).")
    skybox_jpeg_quality: int = Field(95, ge=1, le=100, description="JPEG quality of the skybox images.")
    lift_width: int = Field(256, ge=0, description="A house without a mesh (a dreamt one) is lifted from every k-th pixel of its depth panoramas, k = their width // lift_width (or the largest k below that divides their size), the texture staying whole (stages/export/lift.py); 0 lifts every pixel. On two default dreamt houses (512 x 256) 98.4% and 97.8% of the panoramas' rays meet the surface their depth says at 256, 99.2% and 98.7% at 0, for twice the triangles and 2.3 times the time.")
    bert_tokenizer: str | None = Field(None, description="Local directory of a BERT tokenizer (transformers, local files only): writes annotations/R2R_<split>_enc.json.")


@dataclass(frozen=True)
class EpisodeFile:
    """One annotation file's share of the episode order."""

    split: str
    rel: str
    scans: frozenset[str] | None  # keep only these houses' episodes (the source file mixes splits)
    pairs: int


_ORDER_CACHE: dict[tuple, list[EpisodeFile]] = {}


def _signature(root: Path, rels: list[str]) -> tuple:
    out = [str(root)]
    for rel in rels:
        try:
            st = os.stat(root / rel)
            out.append((rel, st.st_size, st.st_mtime_ns))
        except OSError:
            out.append((rel, None))
    return tuple(out)


def generated_files(root: Path) -> list[str]:
    per_house = sorted(Dataset(root).generated_dir.glob("*.json"))
    if per_house:
        return [f"{GENERATED_DIR}/{p.name}" for p in per_house]
    return [GENERATED_ANNOTATIONS] if (Path(root) / GENERATED_ANNOTATIONS).is_file() else []


def source_house_splits(root: Path) -> dict[str, str]:
    """Scan -> split of the houses in R2R_source.json."""
    path = Dataset(root).source_r2r_path
    if not path.is_file():
        return {}
    out = {}
    for i, rec in enumerate(_raw_list(path)):
        scan = rec.get("scan") if isinstance(rec, dict) else None
        if isinstance(scan, str) and scan not in out:
            out[scan] = Dataset(root).split_of(scan)
            if out[scan] not in SOURCE_ORDER:
                raise DataError(path, i, "scan", f"house {scan!r} has split {out[scan]!r}; "
                                f"source houses are {' or '.join(SOURCE_ORDER)}")
    return out


def _raw_list(path: Path) -> list:
    raw = read_json(path)
    if not isinstance(raw, list):
        raise DataError(path, "-", None, "expected a JSON list of episodes")
    return raw


def _pairs(raw: list, scans: frozenset[str] | None) -> int:
    return sum(len(r.get("instructions") or []) for r in raw
               if isinstance(r, dict) and (scans is None or r.get("scan") in scans))


def episode_files(root: Path) -> list[EpisodeFile]:
    """The annotation files in episode order with their pair counts (cached on their sizes and times)."""
    root = Path(root)
    gen = generated_files(root)
    houses_dir = Dataset(root).houses_dir
    houses = sorted(p.name for p in houses_dir.glob("*.json")) if houses_dir.is_dir() else []
    key = _signature(root, [SOURCE_ANNOTATIONS, *gen, *(str(LAYOUT.houses_dir / h) for h in houses)])
    if key not in _ORDER_CACHE:
        files = []
        splits = source_house_splits(root)
        if splits:
            raw = _raw_list(root / SOURCE_ANNOTATIONS)
            for split in SOURCE_ORDER:
                scans = frozenset(s for s, sp in splits.items() if sp == split)
                files.append(EpisodeFile(split, SOURCE_ANNOTATIONS, scans, _pairs(raw, scans)))
        for rel in gen:
            files.append(EpisodeFile("generated", rel, None, _pairs(_raw_list(root / rel), None)))
        _ORDER_CACHE.clear()
        _ORDER_CACHE[key] = files
    return _ORDER_CACHE[key]


def episodes_in_range(root: Path, start: int, stop: int) -> list[tuple[int, str, R2REpisode, int, str]]:
    """(episode index, split, R2R record, instruction index, file) for episodes start..stop-1."""
    out = []
    offset = 0
    for f in episode_files(root):
        if offset + f.pairs <= start or offset >= stop:
            offset += f.pairs
            continue
        eps = [e for e in load_r2r(Path(root) / f.rel) if f.scans is None or e.scan in f.scans]
        for ep in eps:
            for k in range(len(ep.instructions)):
                if start <= offset < stop:
                    out.append((offset, f.split, ep, k, f.rel))
                offset += 1
    return out


def shard_ranges(root: Path, shard_episodes: int) -> list[tuple[int, int]]:
    total = sum(f.pairs for f in episode_files(root))
    n = math.ceil(total / shard_episodes)
    return [(k * shard_episodes, min(total, (k + 1) * shard_episodes)) for k in range(n)]


def read_depth_mm(path: Path) -> np.ndarray:
    """A 16-bit depth panorama (mm); DataError when it is unreadable or not 16-bit."""
    import cv2

    depth = cv2.imread(str(path), cv2.IMREAD_ANYDEPTH)
    if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
        raise DataError(path, path.name.split(".")[0], None, "unreadable or not a 16-bit depth panorama")
    return depth


class ExportStage(Stage):
    name = "export"
    needs = ("world", "partition", "dream", "caption")
    config_key = "export"
    reads = "connectivity/, houses/, rooms/, panos/, meshes/, annotations/"
    writes = (f"{SCANS_TXT}, {PROBE_GRAPH}, {LAYOUT.annotations_dir}/R2R_<split>[_enc].json, "
              f"{LAYOUT.vocab_path('*')}, {CANDIDATES}, {LAYOUT.scene_path('<scan>')}, "
              f"{LAYOUT.sim_dir}/<scan>/matterport_skybox_images/, {LAYOUT.shards_dir}/*.mcap")
    params: ExportConfig

    def tasks(self, root: Path) -> list[str]:
        root = Path(root)
        scans = Dataset(root).scans()
        tasks = [TRAINER]
        if self.params.scenes:
            tasks += [f"scene.{s}" for s in scans]
        if self.params.skyboxes:
            tasks += [f"skybox.{s}" for s in scans]
        tasks += [f"shard.{k:05d}" for k in range(len(shard_ranges(root, self.params.shard_episodes)))]
        return tasks

    def inputs(self, root: Path, task: str) -> list[Path]:
        root = Path(root)
        ds = Dataset(root)
        conn = lambda s: [ds.connectivity_path(s), ds.house_path(s)]  # noqa: E731
        if task == TRAINER:
            files = [ds.source_r2r_path, ds.generated_r2r_path]
            if self.params.bert_tokenizer:  # its files decide the encodings
                files += sorted(p for p in Path(self.params.bert_tokenizer).glob("*") if p.is_file())
            for s in Dataset(root).scans():
                files += conn(s)
            return files
        kind, arg = task.split(".", 1)
        if kind == "skybox":
            return [ds.connectivity_path(arg), *sorted(ds.panos_dir(arg).glob("*.rgb.jpg")),
                    *sorted(ds.panos_dir(arg).glob("*.depth.png"))]
        if kind == "scene":
            files = conn(arg) + [ds.rooms_path(arg), ds.mesh_path(arg)]
            files += sorted(ds.panos_dir(arg).glob("*.rgb.jpg")) + sorted(ds.panos_dir(arg).glob("*.depth.png"))
            return files
        start, stop = shard_ranges(root, self.params.shard_episodes)[int(arg)]
        rels, offset = set(), 0
        for f in episode_files(root):
            if offset < stop and offset + f.pairs > start:
                rels.add(f.rel)
            offset += f.pairs
        files = [root / rel for rel in sorted(rels)]
        for s in sorted({ep.scan for _, _, ep, _, _ in episodes_in_range(root, start, stop)}):
            files += conn(s)
        return files

    def run(self, ctx: TaskContext) -> dict:
        if ctx.task == TRAINER:
            return self._trainer_files(ctx)
        kind, arg = ctx.task.split(".", 1)
        if kind == "scene":
            return self._scene(ctx, arg)
        if kind == "skybox":
            return self._skyboxes(ctx, arg)
        return self._shard(ctx, int(arg))

    # ------------------------------------------------------------ trainer files

    def _trainer_files(self, ctx: TaskContext) -> dict:
        root, ds = ctx.root, ctx.data
        scans = ds.scans()
        graphs = {s: dataset_graph(ds, s) for s in scans}
        listed = scans
        stats = {"scans": len(scans)}
        if PROBE_SCAN not in scans:  # a real Matterport3D ZMojNkEp431 already holds the probe
            ctx.write_json(PROBE_GRAPH, probe_graph())
            listed = sorted([*scans, PROBE_SCAN])  # the current simulator loads every listed scan
            stats["probe_graph"] = 1
            if self.params.skyboxes:
                stats["probe_skyboxes"] = self._probe_skybox(ctx)
        ctx.write_text(SCANS_TXT, "".join(f"{s}\n" for s in listed))
        by_split: dict[str, list[R2REpisode]] = {}
        splits = source_house_splits(root)
        if splits:
            source = load_r2r(ds.source_r2r_path)
            check_paths(source, graphs, ds.source_r2r_path)
            for split in SOURCE_ORDER:
                by_split[split] = [e for e in source if splits[e.scan] == split]
                ctx.write_text(annotation_file(split), dump_r2r(by_split[split]))
                stats[f"{split}_paths"] = len(by_split[split])
        gen_path = ds.generated_r2r_path
        if gen_path.is_file():
            by_split["generated"] = load_r2r(gen_path)
            check_paths(by_split["generated"], graphs, gen_path)
            stats["generated_paths"] = len(by_split["generated"])
        check_unique_path_ids([(gen_path if sp == "generated" else ds.source_r2r_path, eps)
                               for sp, eps in by_split.items()])
        for rel, vocab_splits in VOCABS.items():
            words = build_vocab([t for sp in vocab_splits for e in by_split.get(sp, []) for t in e.instructions])
            ctx.write_text(rel, "".join(f"{w}\n" for w in words))
            stats[f"{Path(rel).stem}_words"] = len(words)
        if self.params.bert_tokenizer:
            tokenizer = load_bert_tokenizer(self.params.bert_tokenizer)
            for split, eps in by_split.items():
                ctx.write_json(enc_file(split), [encoded_record(e, tokenizer) for e in eps])
            stats["encoded_splits"] = len(by_split)
        else:
            ctx.log.info("no export.bert_tokenizer: R2R_<split>_enc.json (HAMT, DUET, VLN-BERT augmentation) skipped")
            stats["encoded_splits_skipped"] = len(by_split)
        cands = {}
        for s in scans:
            cands.update({f"{s}_{vp}": c for vp, c in candidates(graphs[s]).items()})
        ctx.write_json(CANDIDATES, cands)
        ranges = shard_ranges(root, self.params.shard_episodes)
        ctx.write_json(SHARD_INDEX, {
            "episodes": ranges[-1][1] if ranges else 0, "shard_episodes": self.params.shard_episodes,
            "shards": [{"file": LAYOUT.shard_path(k).name, "first": a, "episodes": b - a} for k, (a, b) in enumerate(ranges)],
        }, indent=1)
        return stats

    # ------------------------------------------------------------ USD

    def _scene(self, ctx: TaskContext, scan: str) -> dict:
        from schemas.connectivity import load_connectivity
        from stages.export.usd import SceneInputs, write_scene

        ds = ctx.data
        _, entries = load_connectivity(ds.connectivity_path(scan))
        house, rooms = ds.house_path(scan), ds.rooms_path(scan)
        inp = SceneInputs(  # both optional (real connectivity has neither), validated when there
            scan=scan, entries=entries,
            house=HouseFile.load(house).model_dump(mode="json") if house.is_file() else None,
            rooms=load_rooms(rooms).model_dump(mode="json") if rooms.is_file() else None,
            mesh=ds.mesh_path(scan),
            panos_dir=ds.panos_dir(scan),
            lift_width=self.params.lift_width,
        )
        stats = write_scene(ctx.output(ctx.out.scene_path(scan)), inp,
                            texture_dir=ctx.out.scene_textures_dir(scan), texture_rel=f"./textures/{scan}")
        return {"scenes": 1, "scene_triangles": stats["triangles"]}

    # ------------------------------------------------------------ simulator skyboxes

    def _probe_skybox(self, ctx: TaskContext) -> int:
        """A placeholder skybox for the probe viewpoint: mid-grey faces, every depth 2 m. The
        simulator with preloading opens the skybox of every graph that ``scans.txt`` lists (and
        aborts on a missing one), and HAMT's feature extractor renders each listed viewpoint; the
        trainers read only the probe's heading and elevation, so what it shows is never used."""
        from stages.world import skybox

        size = self.params.skybox_size or PROBE_SKYBOX_SIZE
        rgb = np.full((6, size, size, 3), 128, dtype=np.uint8)
        depth = skybox.depth_mm_to_skybox(np.full((6, size, size), 2000, dtype=np.int64))
        skybox.write_skybox(ctx.out.sim_dir / PROBE_SCAN / skybox.SKYBOX_DIR, PROBE_VIEWPOINT, rgb, depth,
                            self.params.skybox_jpeg_quality)
        return 1

    def _skyboxes(self, ctx: TaskContext, scan: str) -> dict:
        """Every viewpoint's cube faces: the simulator preloads the skybox of each graph entry."""
        from schemas.connectivity import load_connectivity
        from stages.features.stage import read_pano
        from stages.world import skybox

        _, entries = load_connectivity(ctx.data.connectivity_path(scan))
        folder = ctx.out.sim_dir / scan / skybox.SKYBOX_DIR  # write_skybox makes it
        written = 0
        for e in entries:
            rgb_path = ctx.data.pano_path(scan, e.image_id, "rgb")
            if not rgb_path.is_file() and not e.included:
                continue  # an excluded viewpoint without a panorama is never visited
            rgb = read_pano(rgb_path)
            size = self.params.skybox_size or max(8, rgb.shape[1] // 4)
            rot = skybox.pose_rotation(e.pose)
            faces = skybox.pano_to_faces(rgb, rot, size)
            depth = None
            depth_path = ctx.data.pano_path(scan, e.image_id, "depth")
            if depth_path.is_file():
                depth = skybox.pano_to_faces(skybox.depth_mm_to_skybox(read_depth_mm(depth_path)), rot, size, nearest=True)
            skybox.write_skybox(folder, e.image_id, faces, depth, self.params.skybox_jpeg_quality)
            written += 1
        return {"skyboxes": written}

    # ------------------------------------------------------------ MCAP

    def _shard(self, ctx: TaskContext, k: int) -> dict:
        from stages.export.mcap_shards import EpisodeBuilder, shard_name, write_shard

        start, stop = shard_ranges(ctx.root, self.params.shard_episodes)[k]
        builder = EpisodeBuilder(ctx.root, self.params.view_width, self.params.jpeg_quality, ctx.device)
        episodes = (builder.build(i, split, ep, j, str(ctx.root / rel))
                    for i, split, ep, j, rel in episodes_in_range(ctx.root, start, stop))
        n = write_shard(ctx.output(shard_name(k)), episodes, self.params.mcap_chunk_bytes)
        return {"episodes": n, "views": builder.encoded}

