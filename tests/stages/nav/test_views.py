"""Per-view depth statistics and object detections: constructed views, then the tiny dataset."""
import numpy as np
import pytest

from schemas.layout import Dataset
from stages.nav.env import r2r_episodes
from stages.nav.spaces import make_env
from stages.nav.envdata import EnvData
from stages.nav.viewstats import DEPTH_STATS, ViewTables, cut_views, depth_statistics, read_png16, view_detections

H, W = 48, 64


def test_depth_statistics_of_constructed_views():
    d = np.zeros((36, H, W))
    d[0] = 2.0
    d[1, :, : W // 2] = 0.5  # the right half has no hit
    d[3, : H // 2] = 8.0
    d[3, H // 2:] = 4.0
    s = depth_statistics(d)
    col = {n: i for i, n in enumerate(DEPTH_STATS)}
    assert s[0, col["mean"]] == s[0, col["median"]] == s[0, col["min"]] == s[0, col["p90"]] == 2.0
    assert s[0, col["frac_no_hit"]] == 0.0 and s[0, col["frac_lt_1m"]] == 0.0
    assert s[1, col["mean"]] == 0.5 and s[1, col["frac_no_hit"]] == 0.5 and s[1, col["frac_lt_1m"]] == 0.5
    assert s[1, col["quad_tl"]] == 0.5 and s[1, col["quad_tr"]] == 0.0  # a quadrant with no hit
    assert s[2].tolist() == [0.0] * 7 + [1.0] + [0.0] * 4  # nothing hit at all
    assert s[3, col["frac_gt_5m"]] == 0.5 and s[3, col["quad_tl"]] == 8.0 and s[3, col["quad_br"]] == 4.0
    assert s[3, col["mean"]] == 6.0 and s[3, col["p10"]] == 4.0


def test_detections_of_constructed_views():
    inst = np.zeros((36, H, W), dtype=np.int64)
    inst[5, 10:20, 20:40] = 7   # 10 x 20 pixels
    inst[5, 30:32, 0:2] = 9     # 2 x 2
    inst[6, :, :] = 9
    inst[6, 0, 0] = 4           # an id the house does not list: ignored
    objects = {7: (11, 0, np.array([3.0, 4.0, 1.5])), 9: (3, 5, np.array([0.0, 0.0, 1.5]))}
    cls, cat, ins, geom = view_detections(inst, objects, [0.0, 0.0, 1.5])
    assert cls[5, :3].tolist() == [11, 3, -1] and cat[5, :2].tolist() == [0, 5] and ins[5, :2].tolist() == [7, 9]
    area, cx, cy, w, h, dist = geom[5, 0]
    assert area == pytest.approx(200 / (H * W)) and dist == pytest.approx(5.0)
    assert (cx, cy, w, h) == pytest.approx((30 / W, 15 / H, 20 / W, 10 / H))
    assert cls[6, 0] == 3 and cls[6, 1] == -1 and geom[6, 0, 0] == pytest.approx(1 - 1 / (H * W))
    assert (cls[[0, 1, 2, 3, 4]] == -1).all() and not geom[0].any()


def test_at_most_eight_largest_first():
    inst = np.zeros((36, H, W), dtype=np.int64)
    for k in range(10):
        inst[0, k * 4:(k * 4) + 4, : k + 1] = k + 1  # object k + 1 covers 4 (k + 1) pixels
    objects = {k: (k, k, np.zeros(3)) for k in range(1, 11)}
    cls, _, ins, geom = view_detections(inst, objects, [0, 0, 0])
    assert ins[0].tolist() == [10, 9, 8, 7, 6, 5, 4, 3]
    assert np.all(np.diff(geom[0, :, 0]) <= 0)


@pytest.fixture(scope="module")
def tables(tiny):
    ds = Dataset(tiny)
    scans = [ds.houses(["train"])[0], ds.houses(["generated"])[0]]
    return ds, scans, ViewTables.build(ds, scans)


def test_tables_on_the_tiny_dataset(tables, tmp_path):
    ds, scans, t = tables
    assert len(t.keys) == sum(len(ds.included_viewpoints(s)) for s in scans)
    # Depth: the statistics of the first view, recomputed from the PNG by hand.
    key = t.keys[0]
    scan, vp = key.split("_")
    views = cut_views(read_png16(ds.pano_path(scan, vp, "depth"))) / 1000.0
    v0 = views[0][views[0] > 0]
    assert t.depth[0, 0, 0] == pytest.approx(v0.mean(), rel=1e-5) and t.depth[0, 0, 2] == pytest.approx(v0.min())
    assert ((t.depth[..., 5:8] >= 0) & (t.depth[..., 5:8] <= 1)).all()
    # Objects: the largest detection of a view is among the instances the house file lists there.
    listed = agree = 0
    for s in scans:
        house = ds.house(s)
        for vp in house.viewpoints:
            row = t.index.get(f"{s}_{vp.id}")
            if row is None:
                continue
            for k, ids in enumerate(vp.views):
                top = int(t.obj_instance[row, k, 0])
                if top:
                    listed += 1
                    agree += top in ids
    assert listed > 0 and agree / listed > 0.95
    t.save(tmp_path / "views.npz")
    back = ViewTables.load(tmp_path / "views.npz")
    assert back.keys == t.keys and np.array_equal(back.obj_geom, t.obj_geom) and np.array_equal(back.depth, t.depth)


def test_the_environment_serves_depth_and_objects(tables):
    ds, scans, t = tables
    data = EnvData.from_dataset(ds, scans, views=t)
    eps = [e for e in r2r_episodes(ds.episodes("train")) if e.scan in scans][:3]
    env = make_env(data, "lowlevel", depth=True, objects=True)
    obs = env.reset(eps)
    assert obs.depth.shape == (3, 36, 12) and obs.objects.cls.shape == (3, 36, 8) and obs.objects.geom.shape == (3, 36, 8, 6)
    row = t.index[f"{eps[0].scan}_{eps[0].path[0]}"]
    assert np.array_equal(obs.depth[0].numpy(), t.depth[row])
    assert np.array_equal(obs.objects.instance[0].numpy(), t.obj_instance[row])
    with pytest.raises(ValueError, match="depth"):
        make_env(EnvData.from_dataset(ds, scans), "lowlevel", depth=True)
