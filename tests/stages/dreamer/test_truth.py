"""Ground-truth swaps: a procedural house rebuilt from its seed is the one the world stage
rendered, and a swap takes B's materials while keeping A's depth and semantics exactly."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from schemas.errors import DataError
from schemas.layout import PANO_SUFFIX, Dataset
from stages.dreamer.data import read_pano
from stages.dreamer.truth import SURFACES, GroundTruth, swapped_house
from stages.world.catalog import MPCAT40_INDEX
from stages.world.render import Renderer, encode_frame

WORLD = ["world.num_train_houses=2", "world.num_heldout_houses=0", "world.min_rooms=4", "world.max_rooms=5",
         "world.pano_width=128", "world.pano_height=64", "world.episodes_per_house=2", "world.write_mesh=false"]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("truth")
    run_pipeline(load_config("tiny", overrides=WORLD), root, ["world"], RunOptions(progress=False, workers=1),
                 echo=lambda *_: None)
    return root


def png16(path):
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def test_the_rebuilt_house_renders_what_the_world_stage_wrote(world):
    ds = Dataset(world)
    scan = ds.houses(["train"])[0]
    truth = GroundTruth(world)
    a = truth.house(scan)
    assert list(a.positions) == ds.included_viewpoints(scan)
    h, w = a.size
    renderer = Renderer(a.house)
    quality = json.loads(ds.manifest_path.read_text())["config"]["world"]["jpeg_quality"]
    for vp, pos in a.positions.items():
        files = encode_frame(renderer.pano(pos, w, h), quality)
        for kind in ("rgb", "depth", "sem", "inst"):
            assert files[PANO_SUFFIX[kind][1:]] == ds.pano_path(scan, vp, kind).read_bytes(), (vp, kind)


def chroma(rgb: np.ndarray) -> np.ndarray:
    rgb = rgb.reshape(-1, 3).astype(np.float64) + 1.0
    return (rgb / rgb.sum(1, keepdims=True)).mean(0)[:2]


def test_a_swap_takes_b_s_materials_and_keeps_a_s_depth_and_semantics_exactly(world):
    ds = Dataset(world)
    scan_a, scan_b = ds.houses(["train"])
    truth = GroundTruth(world)
    a, b = truth.house(scan_a), truth.house(scan_b)
    vp_a = list(a.positions)[0]
    room_a = a.rooms[vp_a]
    floor_a = a.house.bank.materials[a.house.room_materials[room_a]["floor"]]
    # B's viewpoint whose room's floor looks least like A's floor, so the swap is visible.
    vp_b = max(b.positions, key=lambda vp: np.abs(chroma(b.house.bank.materials[b.house.room_materials[b.rooms[vp]]["floor"]].texture)
                                                   - chroma(floor_a.texture)).sum())
    room_b = b.rooms[vp_b]

    swapped = swapped_house(a.house, b.house, room_b)
    soup = swapped.soup
    for cls, key in SURFACES.items():
        sel = (soup.inst == 0) & (soup.sem == cls)
        assert {swapped.bank.materials[m].name for m in np.unique(soup.material[sel])} == \
            {b.house.bank.materials[b.house.room_materials[room_b][key]].name}
        assert all(swapped.bank.materials[m] is b.house.bank.materials[b.house.room_materials[room_b][key]]
                   for m in np.unique(soup.material[sel]))
    objects = soup.inst > 0
    assert all(swapped.bank.materials[m] in b.house.bank.materials for m in np.unique(soup.material[objects]))
    assert np.array_equal(soup.tris, a.house.soup.tris) and np.array_equal(swapped.lights, a.house.lights)

    frame = truth.swaps(scan_a, scan_b, {vp_a: vp_b})[vp_a]
    assert np.array_equal(frame.depth, png16(ds.pano_path(scan_a, vp_a, "depth")))
    assert np.array_equal(frame.sem, png16(ds.pano_path(scan_a, vp_a, "sem")))
    assert frame.rgb.shape == read_pano(ds.pano_path(scan_a, vp_a)).shape
    # Shading is grey, so the floor's chromaticity is its material's: B's, not A's.
    floor_b = b.house.bank.materials[b.house.room_materials[room_b]["floor"]]
    floor_px = frame.rgb[frame.sem == MPCAT40_INDEX["floor"]]
    got = chroma(floor_px)
    assert np.abs(got - chroma(floor_b.texture)).sum() < 0.03
    assert np.abs(got - chroma(floor_b.texture)).sum() < np.abs(got - chroma(floor_a.texture)).sum()


def test_a_house_that_is_not_its_seed_is_refused(world, tmp_path):
    import shutil

    shutil.copytree(world, tmp_path / "ds")
    ds = Dataset(tmp_path / "ds")
    scan = ds.houses(["train"])[0]
    record = json.loads(ds.house_path(scan).read_text())
    record["seed"] += 1
    ds.house_path(scan).write_text(json.dumps(record))
    with pytest.raises(DataError, match="seed"):
        GroundTruth(tmp_path / "ds").house(scan)


@pytest.fixture(scope="module")
def two_level_world(tmp_path_factory):
    root = tmp_path_factory.mktemp("truth_levels")
    run_pipeline(load_config("tiny", overrides=WORLD + ["world.max_levels=2", "world.level_shares=[0.0,1.0,0.0]"]),
                 root, ["world"], RunOptions(progress=False, workers=1), echo=lambda *_: None)
    return root


def test_a_swap_of_two_level_houses_renders_their_stairs(two_level_world):
    """Houses of two levels rebuild from their seeds, and a swap dresses their stair halls (treads,
    railings) too, from a texture source that stands in a stair hall or anywhere else."""
    ds = Dataset(two_level_world)
    scan_a, scan_b = ds.houses(["train"])
    truth = GroundTruth(two_level_world)
    a, b = truth.house(scan_a), truth.house(scan_b)
    halls_a = {r.id for r in a.house.rooms if r.type == "stairs"}
    halls_b = {r.id for r in b.house.rooms if r.type == "stairs"}
    assert halls_a and halls_b and halls_b <= set(b.house.room_materials)
    stair_a = [vp for vp, r in a.rooms.items() if r in halls_a]
    stair_b = [vp for vp, r in b.rooms.items() if r in halls_b]
    other_b = next(vp for vp, r in b.rooms.items() if r not in halls_b)
    source = {stair_a[0]: stair_b[0], stair_a[1]: other_b}
    frames = truth.swaps(scan_a, scan_b, source)
    assert set(frames) == set(source)
    for vp, frame in frames.items():
        assert np.array_equal(frame.depth, png16(ds.pano_path(scan_a, vp, "depth")))
        assert np.array_equal(frame.sem, png16(ds.pano_path(scan_a, vp, "sem")))
    swapped = swapped_house(a.house, b.house, b.rooms[stair_b[0]])
    treads = (swapped.soup.inst == 0) & (swapped.soup.sem == MPCAT40_INDEX["stairs"])
    floor_b = b.house.bank.materials[b.house.room_materials[b.rooms[stair_b[0]]]["floor"]]
    assert treads.any() and {swapped.bank.materials[m].name for m in np.unique(swapped.soup.material[treads])} == {floor_b.name}
