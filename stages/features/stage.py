"""Per-view features: a frozen image encoder over the 36 views of every viewpoint.

Our CLIP-like features are always written, since the pipeline's own consumers (the filter and
validate stages, the QA report's agents) read them; ``features.encoder`` adds another encoder for
the trainers. Encoders, each written under the name trainers look for:
  ``clip``          our CLIP-like encoder (checkpoints/clip.pt), ``features/clip.*``
  ``resnet152``     torchvision's ImageNet ResNet-152, pooled 2,048-d (a local weights file),
                    ``features/ResNet-152-imagenet.*``, the features EnvDrop and Recurrent-VLN-BERT
                    (whose width is fixed at 2,048) were built on
  ``clip-vit-b16``  CLIP ViT-B/16 image embeddings (a local transformers directory),
                    ``features/CLIP-ViT-B-16-views.*``, as HAMT and DUET were released with

Each house is one task and writes its own shard (``features/<name>/<scan>.npy`` with a JSON
index), so a changed house recomputes only itself; ``finish`` merges the shards into the two
forms trainers read: ``features/<name>.hdf5`` (one ``(36, D)`` dataset per ``"<scan>_<vp>"``)
and the EnvDrop / VLN-BERT TSV ``features/<name>.tsv``.
"""
from __future__ import annotations

import base64
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError, read_json
from schemas.layout import LAYOUT, Dataset
from schemas.views import N_VIEWS

TSV_FIELDS = ["scanId", "viewpointId", "image_w", "image_h", "vfov", "features"]
VFOV_DEG = 60  # docs/design.md: every view keeps the 60 degree vertical field of view
VIEW_CHUNK = 72  # views per encoder call


class FeaturesConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    encoder: Literal["clip", "resnet152", "clip-vit-b16"] = Field("clip", description="The trainers' image encoder: our CLIP-like one, torchvision's ImageNet ResNet-152 or CLIP ViT-B/16 (module docstring); our CLIP-like features are written besides, for the pipeline's own stages.")
    checkpoint: str = Field(str(LAYOUT.checkpoint_path("clip")), description="Our CLIP-like encoder's checkpoint, relative to the dataset root (encoder clip).")
    weights: str | None = Field(None, description="resnet152: a torchvision ImageNet weights file (.pth); clip-vit-b16: a local transformers model directory.")
    resnet_view_size: list[int] = Field([224, 224], min_length=2, max_length=2, description="View size (h, w) fed to ResNet-152: 224 x 224 (a 60 deg square view), the size the trainers' users extract at and ResNet's own (R2R's were 480 x 640, 4:3).")
    batch_viewpoints: int = Field(32, ge=1, description="Viewpoints per encoder batch (36 views each).")
    dtype: Literal["float16", "float32"] = Field("float32", description="Storage type in the HDF5 file (the TSV is float32, as trainers expect).")


FEATURE_NAMES = {"clip": "clip", "resnet152": "ResNet-152-imagenet", "clip-vit-b16": "CLIP-ViT-B-16-views"}


def feature_name(encoder: str) -> str:
    """The file name (features/<name>.hdf5, .tsv) trainers expect for an encoder's features."""
    return FEATURE_NAMES.get(encoder, encoder)


def encoders(params: FeaturesConfig) -> list[str]:
    """The encoders the stage runs: our CLIP-like one, then ``features.encoder`` if it is another."""
    return ["clip"] if params.encoder == "clip" else ["clip", params.encoder]


def load_encoder(params: FeaturesConfig, root: Path, device: str, encoder: str):
    """Image encoder ``encoder`` with ``params``' weights: ``image_size`` (h, w) of its views,
    ``encode_image``."""
    if encoder == "clip":
        from stages.clip.model import load_clip

        ckpt = Path(root) / params.checkpoint
        if not ckpt.is_file():
            raise DataError(ckpt, "-", None, "the image encoder checkpoint is missing (run train-clip first)")
        return load_clip(ckpt, device)
    if not params.weights:
        raise DataError(Path(root), "-", "features.weights",
                        f"encoder {encoder!r} needs its weights: set features.weights to a local "
                        + ("torchvision resnet152 .pth file" if encoder == "resnet152" else "CLIP ViT-B/16 directory"))
    if encoder == "resnet152":
        from stages.encoders.resnet import load_resnet152

        return load_resnet152(params.weights, tuple(params.resnet_view_size), device)
    from stages.encoders.clip_vit import load_clip_vit

    return load_clip_vit(params.weights, device)


def encoder_inputs(params: FeaturesConfig, root: Path) -> list[Path]:
    """The files the encoders' outputs depend on (for the runner's fingerprints)."""
    files = [Path(root) / params.checkpoint]
    if params.encoder == "clip" or not params.weights:
        return files
    w = Path(params.weights)
    return files + (sorted(p for p in w.glob("*") if p.is_file()) if w.is_dir() else [w])


def read_pano(path: Path) -> np.ndarray:
    """An RGB panorama as (H, W, 3) uint8; DataError when it is missing or not an image."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            return np.array(im.convert("RGB"))
    except (OSError, UnidentifiedImageError) as exc:
        raise DataError(path, path.stem.split(".")[0], None, f"unreadable panorama: {exc}") from None


def _pano_batches(paths: list[Path], size: int) -> Iterator[np.ndarray]:
    """Stacked panoramas, ``size`` at a time; the next batch decodes while the encoder runs."""
    chunks = [paths[i : i + size] for i in range(0, len(paths), size)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        load = lambda chunk: np.stack(list(map(read_pano, chunk)))  # noqa: E731
        pending = pool.submit(load, chunks[0]) if chunks else None
        for k in range(len(chunks)):
            batch = pending.result()
            pending = pool.submit(load, chunks[k + 1]) if k + 1 < len(chunks) else None
            yield batch


def encode_viewpoints(model, paths: list[Path], batch_viewpoints: int, device: str) -> np.ndarray:
    """(N, 36, D) float32 features of the panoramas at ``paths``, rows in view order."""
    import torch

    from stages.world.views import pano_to_views

    out = []
    with torch.inference_mode():
        for batch in _pano_batches(paths, batch_viewpoints):
            panos = torch.from_numpy(batch).to(device).permute(0, 3, 1, 2).float().div_(255)
            views = pano_to_views(panos, model.image_size)
            b, v = views.shape[:2]
            flat = views.reshape(b * v, *views.shape[2:])
            # A ResNet-152 or ViT holds large activations per view: a few views at a time.
            feats = torch.cat([model.encode_image(chunk) for chunk in flat.split(VIEW_CHUNK)])
            out.append(feats.reshape(b, v, -1).float().cpu().numpy())
    if not out:
        return np.zeros((0, N_VIEWS, 0), dtype=np.float32)
    return np.concatenate(out)


def read_shard(root: Path, encoder: str, scan: str) -> tuple[dict, np.ndarray]:
    npy, index = Dataset(root).feature_shard_paths(encoder, scan)
    meta = read_json(index)
    feats = np.load(npy, allow_pickle=False)
    if feats.shape[:2] != (len(meta["viewpoints"]), N_VIEWS):
        raise DataError(npy, scan, "shape",
                        f"{feats.shape} does not match {len(meta['viewpoints'])} viewpoints x {N_VIEWS} views")
    return meta, feats


def stored_views(root: Path, scan: str, vps: list[str], encoder: str = "clip") -> np.ndarray:
    """[len(vps), 36, D] float32: the stored features of viewpoints ``vps`` of one house."""
    npy, _ = Dataset(root).feature_shard_paths(encoder, scan)
    if not npy.is_file():
        raise DataError(npy, scan, None, "the house's view features are missing (run the features stage first)")
    meta, feats = read_shard(root, encoder, scan)
    row = {vp: i for i, vp in enumerate(meta["viewpoints"])}
    missing = [vp for vp in vps if vp not in row]
    if missing:
        raise DataError(npy, missing[0], "viewpoints", f"viewpoint {missing[0]!r} has no stored features")
    return np.ascontiguousarray(feats[[row[vp] for vp in vps]], dtype=np.float32)


def tsv_line(scan: str, vp: str, image_w: int, image_h: int, vfov: int, feats: np.ndarray) -> str:
    blob = base64.b64encode(np.ascontiguousarray(feats, dtype=np.float32).tobytes()).decode("ascii")
    return f"{scan}\t{vp}\t{image_w}\t{image_h}\t{vfov}\t{blob}\n"


class FeaturesStage(Stage):
    name = "features"
    needs = ("world", "dream", "train-clip")
    config_key = "features"
    uses_gpu = True
    reads = "connectivity/*, panos/<scan>/<vp>.rgb.jpg, checkpoints/clip.pt or features.weights"
    writes = "features/<name>/<scan>.npy|.json, features/<name>.hdf5, features/<name>.tsv"

    def tasks(self, root: Path) -> list[str]:
        return Dataset(root).scans()

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        paths = [ds.connectivity_path(task), *encoder_inputs(self.params, root)]
        try:
            paths += [ds.pano_path(task, vp) for vp in ds.included_viewpoints(task)]
        except DataError:
            pass  # run() reports the bad file with its record and field
        return paths

    def run(self, ctx: TaskContext) -> dict:
        vps = ctx.data.included_viewpoints(ctx.task)
        paths = [ctx.data.pano_path(ctx.task, vp) for vp in vps]
        for encoder in encoders(self.params):
            model = load_encoder(self.params, ctx.root, ctx.device, encoder)
            feats = encode_viewpoints(model, paths, self.params.batch_viewpoints, ctx.device)
            image_h, image_w = model.image_size
            npy, index = ctx.out.feature_shard_paths(feature_name(encoder), ctx.task)
            np.save(ctx.output(npy), feats)
            ctx.write_json(index, {"scan": ctx.task, "viewpoints": vps, "image_w": int(image_w),
                                   "image_h": int(image_h), "vfov": VFOV_DEG, "dim": int(feats.shape[-1])})
            ctx.log.info("%s: %s, %d viewpoints, %d features each", ctx.task, encoder, len(vps), feats.shape[-1])
        return {"viewpoints": len(vps)}

    def finish(self, ctx: TaskContext) -> dict:
        rows = 0
        for encoder in encoders(self.params):
            rows = self._merge(ctx, encoder)
        return {"rows": rows}

    def _merge(self, ctx: TaskContext, encoder: str) -> int:
        """One encoder's house shards merged into ``features/<name>.hdf5`` and ``.tsv``."""
        import h5py

        enc = feature_name(encoder)
        rows = 0
        # Stream house by house so that memory holds one house's features, never the whole set.
        with h5py.File(ctx.output(ctx.out.features_path(enc)), "w", libver="v110") as h5, \
                open(ctx.output(ctx.out.features_path(enc, "tsv")), "w", encoding="ascii", newline="") as tsv:
            for scan in self.tasks(ctx.root):
                meta, feats = read_shard(ctx.root, enc, scan)
                for vp, f in zip(meta["viewpoints"], feats):
                    ds = h5.create_dataset(f"{scan}_{vp}", data=f.astype(self.params.dtype), track_times=False)
                    ds.attrs["scanId"] = scan
                    ds.attrs["viewpointId"] = vp
                    ds.attrs["image_w"] = meta["image_w"]
                    ds.attrs["image_h"] = meta["image_h"]
                    ds.attrs["vfov"] = meta["vfov"]
                    tsv.write(tsv_line(scan, vp, meta["image_w"], meta["image_h"], meta["vfov"], f))
                    rows += 1
        ctx.write_json(ctx.out.features_meta_path(enc), {"encoder": encoder, "rows": rows, "views": N_VIEWS,
                                                         "dtype": self.params.dtype, "view_order": "ix = 12*e + h"})
        return rows


def read_tsv(path: Path) -> Iterator[dict]:
    """Rows of a features TSV the way EnvDrop reads it: (36, D) float32 under ``features``."""
    import csv
    import sys

    csv.field_size_limit(sys.maxsize)
    with open(path, newline="") as f:
        for item in csv.DictReader(f, delimiter="\t", fieldnames=TSV_FIELDS):
            feats = np.frombuffer(base64.b64decode(item["features"]), dtype=np.float32)
            yield {**item, "image_w": int(item["image_w"]), "image_h": int(item["image_h"]),
                   "vfov": int(item["vfov"]), "features": feats.reshape(N_VIEWS, -1)}
