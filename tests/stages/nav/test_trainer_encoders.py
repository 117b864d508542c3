"""A trainer encoder (``features.encoder``) changes what the export writes for the trainers, not
what the pipeline's own stages read: with ResNet-152 or CLIP ViT-B/16 (random weights of the real
architectures, made here) the tiny dataset goes through features, filter and QA, every check
passing, and the filter reads our CLIP-like features as before. The README's recipe for the
trainer that reads each (EnvDrop, HAMT) then builds its folder layout as written, and what it
links opens with the formats' readers."""
from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import h5py
import pytest

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from tests.stages.encoders.random_weights import clip_vit_dir, resnet152_file
from tests.stages.nav.conftest import SHORT, copy_dataset


def _resnet(tmp_path) -> dict:
    return {"features.encoder": "resnet152", "features.weights": str(resnet152_file(tmp_path)),
            "features.resnet_view_size": [24, 32]}


def _clip_vit(tmp_path) -> dict:
    return {"features.encoder": "clip-vit-b16", "features.weights": str(clip_vit_dir(tmp_path))}


README = Path(__file__).resolve().parents[3] / "README.md"


def recipe(name: str) -> list[str]:
    """The shell lines of the README's ``# recipe: <name>`` block."""
    for block in re.findall(r"```sh\n(.*?)```", README.read_text(), flags=re.S):
        lines = block.strip().splitlines()
        if lines[0].startswith(f"# recipe: {name} "):
            return lines[1:]
    raise AssertionError(f"README.md has no '# recipe: {name}' block")


def run_recipe(name: str, dataset: Path, checkout: Path) -> None:
    """The recipe's folder lines (mkdir, ln) in ``checkout`` with DIR=``dataset``; the others
    run the trainer itself (python, or cd into its source and python), which is not here."""
    lines = recipe(name)
    layout = [line for line in lines if line.startswith(("mkdir ", "ln "))]
    assert all(line.startswith(("python ", "cd ")) for line in lines if line not in layout), lines
    script = "\n".join(layout)
    checkout.mkdir(parents=True, exist_ok=True)
    subprocess.run(["bash", "-euc", script], cwd=checkout, env={**os.environ, "DIR": str(dataset)}, check=True)


def check_envdrop_layout(checkout: Path) -> None:
    from schemas.connectivity import load_connectivity
    from schemas.r2r import load_r2r
    from stages.features.stage import read_tsv

    scans = (checkout / "connectivity" / "scans.txt").read_text().split()
    for scan in scans:
        load_connectivity(checkout / "connectivity" / f"{scan}_connectivity.json")
    assert load_r2r(checkout / "tasks/R2R/data/R2R_train.json")
    assert (checkout / "tasks/R2R/data/train_vocab.txt").is_file()
    rows = list(read_tsv(checkout / "img_features/ResNet-152-imagenet.tsv"))
    assert rows and rows[0]["features"].shape == (36, 2048) and {r["scanId"] for r in rows} <= set(scans)


def check_hamt_layout(checkout: Path) -> None:
    from schemas.connectivity import PROBE_SCAN, load_connectivity
    from schemas.r2r import load_r2r

    data = checkout / "datasets" / "R2R"
    scan = next(s for s in (data / "connectivity" / "scans.txt").read_text().split() if s != PROBE_SCAN)
    _, entries = load_connectivity(data / "connectivity" / f"{scan}_connectivity.json")
    assert load_r2r(data / "annotations" / "R2R_train.json")
    with h5py.File(data / "features" / "pth_vit_base_patch16_224_imagenet.hdf5", "r") as h5:
        key = next(k for k in h5 if k.startswith(f"{scan}_"))
        assert h5[key].shape[0] == 36 and key.split("_", 1)[1] in {e.image_id for e in entries}


@pytest.mark.parametrize("encoder,settings,name,dim,trainer", [
    ("resnet152", _resnet, "ResNet-152-imagenet", 2048, "envdrop"),
    ("clip-vit-b16", _clip_vit, "CLIP-ViT-B-16-views", 24, "hamt"),
])
def test_a_trainer_encoder_runs_features_filter_and_qa(tiny, tmp_path, encoder, settings, name, dim, trainer):
    root = copy_dataset(tiny, tmp_path / "ds")
    with h5py.File(tiny / "features" / "clip.hdf5", "r") as h5:
        clip_keys = sorted(h5)
    overrides = SHORT + [f"{k}={json.dumps(v)}" for k, v in settings(tmp_path).items()] + [
        "filter.follower_updates=6", "filter.batch_size=8"]
    summaries = run_pipeline(load_config("tiny", overrides=overrides), root, ["features", "filter", "qa"],
                             RunOptions(progress=False, workers=1), echo=lambda *_: None)
    assert [s.ran > 0 for s in summaries] == [True, True, True]
    for enc, width in ((name, dim), ("clip", None)):
        with h5py.File(root / "features" / f"{enc}.hdf5", "r") as h5:
            assert sorted(h5) == clip_keys
            assert width is None or h5[clip_keys[0]].shape == (36, width)
    assert (root / "features" / f"{name}.tsv").stat().st_size > 0
    assert json.loads((root / "features" / f"{name}.json").read_text())["encoder"] == encoder
    qa = json.loads((root / "qa" / "metrics.json").read_text())
    failed = [c for c in qa["checks"] if c["status"] == "failed"]
    assert not failed and any(c["status"] == "passed" for c in qa["checks"]), failed
    assert (root / "annotations" / "R2R_generated_filtered.json").is_file()

    checkout = tmp_path / trainer
    run_recipe(trainer, root, checkout)
    {"envdrop": check_envdrop_layout, "hamt": check_hamt_layout}[trainer](checkout)
