"""Per-view features: HDF5 and TSV agree, and rows are the encoder's features of the 36 views in order."""
import h5py
import numpy as np
import torch

from stages.features.stage import read_pano, read_tsv
from tests.stages.export import export_fixtures as fx


def test_hdf5_rows_are_the_encoders_views_in_order(exported):
    from stages.clip.model import load_clip
    from stages.world.views import pano_to_views

    model = load_clip(exported / "checkpoints" / "clip.pt")
    vp = fx.vp_id("gen-0000", 4)
    pano = torch.from_numpy(read_pano(exported / "panos" / "gen-0000" / f"{vp}.rgb.jpg")).permute(2, 0, 1)[None].float() / 255
    with torch.inference_mode():
        want = model.encode_image(pano_to_views(pano, model.image_size)[0]).numpy()
    with h5py.File(exported / "features" / "clip.hdf5", "r") as h5:
        ds = h5[f"gen-0000_{vp}"]
        assert ds.shape == (36, 16) and ds.dtype == np.float32
        assert (ds.attrs["image_w"], ds.attrs["image_h"], ds.attrs["vfov"]) == (32, 24, 60)
        np.testing.assert_allclose(ds[...], want, atol=1e-5)
        assert len(h5.keys()) == 18  # included viewpoints only: 6 per house


def test_tsv_matches_hdf5(exported):
    rows = list(read_tsv(exported / "features" / "clip.tsv"))
    with h5py.File(exported / "features" / "clip.hdf5", "r") as h5:
        assert [f"{r['scanId']}_{r['viewpointId']}" for r in rows] == sorted(h5.keys())
        for r in rows:
            np.testing.assert_array_equal(r["features"], h5[f"{r['scanId']}_{r['viewpointId']}"][...])
