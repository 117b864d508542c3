"""Stage ``truth``: features of the dreamt houses' ground-truth re-renders (validation's S+T).

A dreamt house is house A's geometry dressed by the dreamer with the look of house B. Its right
answer, the one the QA report's fidelity measures compare against (``stages.dreamer.truth``), is
A rendered with the materials of the room of B each panorama's texture came from. Condition S+T
of the validate stage (a perfect dreamer: docs/validation.md section 5) trains on those
re-renders instead of the dreamer's images, on the same paths with the same instructions; the
agents read view features, so this stage renders every included viewpoint of every dreamt house
from its recorded plan (``houses/<scan>.json`` ``dream``), passes it through the world's JPEG
encoding (``world.jpeg_quality``, as the source panoramas were saved) and our CLIP-like encoder
(``features.checkpoint``, as the ``features`` stage does), and writes
``features/clip-truth/<scan>.npy`` (one task per dreamt house) and, in ``finish``,
``features/clip-truth.hdf5`` keyed ``<dreamt scan>_<its viewpoint>`` like ``features/clip.hdf5``.
The panoramas themselves are not kept. Opt-in (procedural houses only: a house is rebuilt from
its seed and the run's world settings): run it before ``validate`` when S+T is among the
conditions (``make validate ARGS=...`` or ``envdream run --stages truth,views,validate,qa``).
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict

from pipeline.stage import CheckFailed, Stage, TaskContext
from schemas.errors import DataError, read_json
from schemas.layout import Dataset
from schemas.views import N_VIEWS

TRUTH_FEATURES = "clip-truth"
"""The feature name: ``features/clip-truth.hdf5`` and ``features/clip-truth/<scan>.npy``."""


class TruthConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")


def texture_sources(ds: Dataset, scan: str) -> dict[str, str]:
    """{A's viewpoint: the viewpoint of B whose texture dresses it} of dreamt house ``scan``, from
    its record (the room mapping, then the key nodes and uncovered viewpoints, as the dream stage
    planned them)."""
    from stages.dreamer.data import load_house

    meta = ds.house(scan).dream
    if meta is None:
        raise DataError(ds.house_path(scan), scan, "dream", "not a dreamt house (no dream record)")
    a = load_house(ds.root, meta.house_a)
    out = {}
    for src in meta.room_mapping:
        for vp in a.rooms[src.room]:
            out[vp] = src.source_viewpoint
    for k in meta.key_node_mapping:
        out[k.viewpoint] = k.source_viewpoint
    return out


def truth_panoramas(ds: Dataset, scan: str, truth, jpeg_quality: int) -> dict[str, np.ndarray]:
    """{viewpoint of dreamt house ``scan`` (its own ids): the ground-truth swap of that panorama,
    uint8 RGB after a JPEG round trip at ``jpeg_quality``}; ``truth`` is a
    ``stages.dreamer.truth.GroundTruth`` of the dataset."""
    from PIL import Image

    meta = ds.house(scan).dream
    frames = truth.swaps(meta.house_a, meta.house_b, texture_sources(ds, scan))
    out = {}
    for new, old in meta.vp_mapping.items():
        if old not in frames:
            raise DataError(ds.house_path(scan), new, "dream", f"A's viewpoint {old} has no texture source")
        buf = io.BytesIO()
        Image.fromarray(frames[old].rgb).save(buf, format="JPEG", quality=jpeg_quality)
        buf.seek(0)
        with Image.open(buf) as im:
            out[new] = np.array(im.convert("RGB"))
    return out


def encode_panoramas(model, panos: list[np.ndarray], batch: int, device: str) -> np.ndarray:
    """(N, 36, D) features of in-memory panoramas, as ``stages.features.stage.encode_viewpoints``
    computes them from files."""
    import torch

    from stages.world.views import pano_to_views

    out = []
    with torch.inference_mode():
        for lo in range(0, len(panos), batch):
            x = torch.from_numpy(np.stack(panos[lo:lo + batch])).to(device).permute(0, 3, 1, 2).float().div_(255)
            views = pano_to_views(x, model.image_size)
            b, v = views.shape[:2]
            feats = model.encode_image(views.reshape(b * v, *views.shape[2:]))
            out.append(feats.reshape(b, v, -1).float().cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, N_VIEWS, 0), dtype=np.float32)


class TruthStage(Stage):
    name = "truth"
    needs = ("world", "dream", "train-clip")
    config_key = "truth"
    uses_gpu = True
    reads_config = ("world.jpeg_quality", "features.checkpoint", "features.batch_viewpoints")
    reads = "manifest.json (world settings), houses/<scan>.json, rooms/<scan>.json, checkpoints/clip.pt"
    writes = f"features/{TRUTH_FEATURES}/<scan>.npy|.json, features/{TRUTH_FEATURES}.hdf5"

    def tasks(self, root: Path) -> list[str]:
        return Dataset(root).houses(["generated"])

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        paths = [ds.house_path(task), ds.manifest_path, Path(root) / self.setting("features.checkpoint")]
        try:
            meta = ds.house(task).dream
            if meta is not None:
                paths += [ds.house_path(meta.house_a), ds.house_path(meta.house_b), ds.rooms_path(meta.house_a),
                          ds.connectivity_path(meta.house_a)]
        except DataError:
            pass  # run() reports the bad file
        return paths

    def run(self, ctx: TaskContext) -> dict:
        from stages.clip.model import load_clip
        from stages.dreamer.truth import GroundTruth

        truth = GroundTruth(ctx.root, threads=ctx.threads)
        meta = ctx.data.house(ctx.task).dream
        why = truth.available([meta.house_a, meta.house_b]) if meta is not None else "it has no dream record"
        if why is not None:
            raise CheckFailed(f"{ctx.task}: no ground-truth re-render: {why}")
        panos = truth_panoramas(ctx.data, ctx.task, truth, int(self.setting("world.jpeg_quality")))
        vps = ctx.data.included_viewpoints(ctx.task)
        missing = [vp for vp in vps if vp not in panos]
        if missing:
            raise CheckFailed(f"{ctx.task}: viewpoint {missing[0]} has no ground-truth re-render")
        model = load_clip(ctx.root / self.setting("features.checkpoint"), ctx.device)
        feats = encode_panoramas(model, [panos[vp] for vp in vps], int(self.setting("features.batch_viewpoints")),
                                 ctx.device)
        npy, index = ctx.out.feature_shard_paths(TRUTH_FEATURES, ctx.task)
        np.save(ctx.output(npy), feats)
        ctx.write_json(index, {"scan": ctx.task, "viewpoints": vps, "dim": int(feats.shape[-1]),
                               "house_a": meta.house_a, "house_b": meta.house_b})
        return {"viewpoints": len(vps)}

    def finish(self, ctx: TaskContext) -> dict:
        import h5py

        rows = 0
        with h5py.File(ctx.output(ctx.out.features_path(TRUTH_FEATURES)), "w", libver="v110") as h5:
            for scan in self.tasks(ctx.root):
                npy, index = ctx.data.feature_shard_paths(TRUTH_FEATURES, scan)
                meta, feats = read_json(index), np.load(npy, allow_pickle=False)
                for vp, f in zip(meta["viewpoints"], feats):
                    h5.create_dataset(f"{scan}_{vp}", data=f, track_times=False)
                    rows += 1
        return {"rows": rows}

    def verify(self, root: Path) -> None:
        if not Dataset(root).features_path(TRUTH_FEATURES).is_file():
            raise CheckFailed(f"features/{TRUTH_FEATURES}.hdf5 missing after the truth stage")
