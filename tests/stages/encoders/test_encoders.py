"""ResNet-152 and CLIP ViT-B/16 feature encoders: random weights of the real architectures."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
import torch

from schemas.errors import DataError
from stages.encoders.resnet import ResNet
from tests.stages.encoders.random_weights import clip_vit_dir, resnet152_file
from tests.stages.export import export_fixtures as fx


def test_resnet152_has_torchvision_parameter_names():
    keys = list(ResNet().state_dict())
    # torchvision resnet152: 3, 8, 36, 3 bottlenecks; the first block of each stage downsamples.
    for k in ("conv1.weight", "bn1.running_mean", "layer1.0.downsample.0.weight", "layer1.2.conv3.weight",
              "layer2.7.bn2.num_batches_tracked", "layer3.35.bn3.running_var", "layer4.0.downsample.1.bias",
              "layer4.2.conv2.weight", "fc.weight", "fc.bias"):
        assert k in keys, k
    assert not any(k.startswith("layer3.36") or k.startswith("layer2.0.downsample.2") for k in keys)
    assert sum(v.numel() for k, v in ResNet().state_dict().items() if "running" not in k and "num_batches" not in k) == 60_192_808
    assert ResNet().pooled(torch.zeros(1, 3, 64, 64)).shape == (1, 2048)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return fx.make_dataset(tmp_path_factory.mktemp("enc"))


def _rows(path):
    with h5py.File(path, "r") as h5:
        return {k: h5[k][...] for k in h5}


def test_resnet152_features_are_2048_wide_under_their_usual_name(dataset, tmp_path):
    weights = resnet152_file(tmp_path)
    fx.run_stages(dataset, ["features"], features={"encoder": "resnet152", "weights": str(weights),
                                                    "resnet_view_size": [24, 32], "batch_viewpoints": 4})
    rows = _rows(dataset / "features/ResNet-152-imagenet.hdf5")
    assert len(rows) == 18 and all(v.shape == (36, 2048) for v in rows.values())
    assert set(_rows(dataset / "features/clip.hdf5")) == set(rows)  # ours too, for the pipeline's own stages
    from stages.features.stage import read_tsv

    tsv = {f"{r['scanId']}_{r['viewpointId']}": r["features"] for r in read_tsv(dataset / "features/ResNet-152-imagenet.tsv")}
    assert set(tsv) == set(rows)
    k = next(iter(rows))
    np.testing.assert_allclose(tsv[k], rows[k], rtol=1e-6)
    assert np.std(rows[k], axis=0).mean() > 0  # views differ


def test_encoders_without_weights_say_so(dataset):
    with pytest.raises(DataError, match="features.weights"):
        fx.run_stages(dataset, ["features"], features={"encoder": "resnet152"})
    with pytest.raises(DataError, match="not torchvision ResNet-152 weights"):
        bad = dataset / "not-resnet.pth"
        torch.save({"conv1.weight": torch.zeros(1)}, bad)
        fx.run_stages(dataset, ["features"], features={"encoder": "resnet152", "weights": str(bad)})


def test_clip_vit_b16_features_from_a_local_directory(dataset, tmp_path):
    fx.run_stages(dataset, ["features"], features={"encoder": "clip-vit-b16", "weights": str(clip_vit_dir(tmp_path))})
    rows = _rows(dataset / "features/CLIP-ViT-B-16-views.hdf5")
    assert len(rows) == 18 and all(v.shape == (36, 24) for v in rows.values())
    assert np.std(next(iter(rows.values())), axis=0).mean() > 0
