"""``world.source: mp3d`` on a synthetic download in the real layout (tests/stages/world/mp3d_download.py).

The faces and depth images are rendered from procedural houses, so every panorama the reader
makes is checked against the same house rendered straight as a panorama.
"""
from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.config import ConfigError, RunOptions, load_config
from pipeline.runner import run_pipeline
from schemas.connectivity import load_connectivity
from schemas.errors import DataError
from schemas.house import HouseFile
from schemas.mp3d_download import DepthCamera
from schemas.mp3d_house import REGION_TYPES
from schemas.r2r import load_r2r
from stages.world.render import Renderer
from stages.world.skybox import faces_to_pano
from stages.world.sources.mp3d import HEADING0, locate_room
from stages.world.sources.mp3d_depth import undistorted_depth_pano
from tests.stages.world.mp3d_download import real_like_rotation, render_faces

PANO = ["world.pano_width=128", "world.pano_height=64"]


def world_config(download, extra=()):
    return load_config("tiny", overrides=download.overrides() + PANO + list(extra))


def run_world(download, root: Path, extra=()) -> Path:
    run_pipeline(world_config(download, extra), root, ["world"], RunOptions(progress=False, workers=1), echo=lambda *_: None)
    return root


def tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode() + p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def world(mp3d_download, tmp_path_factory):
    before = tree_hash(mp3d_download.root)
    root = run_world(mp3d_download, tmp_path_factory.mktemp("mp3d-world"))
    assert tree_hash(mp3d_download.root) == before, "the download must only be read"
    return root


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0 ** 2 / mse))


def test_skybox_to_equirect_matches_a_direct_rendering(mp3d_download):
    """Six 1024-pixel faces rendered as the simulator's cube views, converted, against the same
    viewpoint rendered straight as a 1024x512 panorama."""
    h = mp3d_download.houses[0]
    renderer = Renderer(h.house)
    position = h.graph.positions[2]
    rotation = real_like_rotation(np.random.default_rng(7))
    faces, _ = render_faces(renderer, position, rotation, 1024)
    direct = renderer.pano(position, 1024, 512)
    assert psnr(faces_to_pano(faces, rotation, (512, 1024)), direct.rgb) > 35.0
    # the same faces read as if the camera had not turned: the check can fail
    assert psnr(faces_to_pano(faces, HEADING0, (512, 1024)), direct.rgb) < 20.0


def test_heading_zero_looks_along_plus_y(mp3d_download, world):
    """In the reader's panoramas (poses turned by a random yaw), the centre column at elevation 0
    sees what a ray along world +y hits, and heading 90 degrees what a ray along +x hits."""
    for h in mp3d_download.houses[:2]:
        renderer = Renderer(h.house)
        for i in range(3):
            vp, position = h.graph.ids[i], h.graph.positions[i].astype(np.float32)
            depth = cv2.imread(str(world / "panos" / h.scan / f"{vp}.depth.png"), cv2.IMREAD_UNCHANGED).astype(float)
            rows = depth[31:33]  # the two rows either side of elevation 0
            for heading, axis in ((0.0, [0.0, 1.0, 0.0]), (math.pi / 2, [1.0, 0.0, 0.0])):
                col = int((heading / (2 * math.pi) + 0.5) * 128)
                dirs = np.array([axis], np.float32)
                truth = float(renderer.render_rays(position, dirs).depth[0])
                # the ray lies between the two columns' centres: one of them sees what it hits
                # (their mean would not where an edge of the house falls between them)
                near = np.abs(rows[:, col - 1:col + 1] - truth).min()
                assert near < 0.05 * truth, (h.scan, vp, heading)


def _direct(h, vp: str, size=(64, 128)):
    i = h.graph.ids.index(vp)
    return Renderer(h.house).pano(h.graph.positions[i], size[1], size[0])


@pytest.mark.parametrize("house, coverage", [(0, 0.99), (1, 0.6)])
def test_depth_units_of_both_kinds(mp3d_download, world, house, coverage):
    """House 0 has the simulator's depth skyboxes (Euclidean, 0.25 mm), house 1 undistorted depth
    images (z-distance, 0.25 mm, off-centre cameras): both end as our ray distance in mm."""
    h = mp3d_download.houses[house]
    rel, covered = [], []
    for vp in h.graph.ids[:6]:
        ours = cv2.imread(str(world / "panos" / h.scan / f"{vp}.depth.png"), cv2.IMREAD_UNCHANGED).astype(float)
        truth = _direct(h, vp).depth.astype(float)
        both = (ours > 0) & (truth > 0)
        covered.append(both.mean())
        rel.append(np.abs(ours - truth)[both] / truth[both])
    rel = np.concatenate(rel)
    assert np.median(rel) < 0.01 and np.mean(rel < 0.02) > 0.95
    # the undistorted rig (tilts of 35 degrees, 51-degree fields) sees elevations up to about 60
    assert np.mean(covered) > coverage


def test_undistorted_depth_units_on_a_plane():
    """One camera looking along +y at a wall 2 m away (z-depth 8000 units everywhere): the
    panorama holds 2000 mm straight ahead and 2 / cos(a) m at heading a."""
    pose = np.eye(4)
    pose[:3, :3] = np.stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]], axis=1)  # right, up, back
    cam = DepthCamera("p_d1_0.png", "p_i1_0.jpg", "p", 1, 0, 100.0, 100.0, 63.5, 47.5, tuple(pose.reshape(-1)))

    def depth_dir(tmp: Path) -> Path:
        cv2.imwrite(str(tmp / cam.depth_file), np.full((96, 128), 8000, np.uint16))
        return tmp

    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        pano = undistorted_depth_pano([cam], depth_dir(Path(tmp)), (0.0, 0.0, 0.0), (64, 128)).astype(float)
    heading = ((np.arange(128) + 0.5) / 128 - 0.5) * 2 * math.pi
    row = 31  # elevation just above 0: 1.4 degrees
    elev = (0.5 - (row + 0.5) / 64) * math.pi
    seen = pano[row] > 0
    expect = 2000.0 / (np.cos(heading) * math.cos(elev))
    assert seen[64] and seen.sum() >= 20  # about 65 degrees of heading
    np.testing.assert_allclose(pano[row][seen], expect[seen], rtol=0.002, atol=1)


def test_classes_and_instances_from_the_object_boxes(mp3d_download, world):
    """The labels taken from the .house boxes against the renderer's exact ones."""
    h = mp3d_download.houses[0]
    sem_ok, inst_ok = [], []
    to_procedural = np.array([0] + h.instance_ids)  # our instance id (O index + 1) -> procedural id
    for vp in h.graph.ids[:6]:
        sem = cv2.imread(str(world / "panos" / h.scan / f"{vp}.sem.png"), cv2.IMREAD_UNCHANGED)
        inst = cv2.imread(str(world / "panos" / h.scan / f"{vp}.inst.png"), cv2.IMREAD_UNCHANGED)
        truth = _direct(h, vp)
        sem_ok.append((sem == truth.sem).mean())
        inst_ok.append((to_procedural[inst] == truth.inst)[truth.inst > 0].mean())
    assert np.mean(sem_ok) > 0.9 and np.mean(inst_ok) > 0.7, (np.mean(sem_ok), np.mean(inst_ok))


def test_houses_rooms_objects_and_connectivity(mp3d_download, world):
    for h in mp3d_download.houses:
        house = HouseFile.load(world / "houses" / f"{h.scan}.json")
        assert house.source == "mp3d" and house.split == ("heldout" if h.split == "val_unseen" else "train")
        # rooms are the .house regions, typed as the procedural house typed them
        assert [r.type for r in house.rooms] == [r.type for r in h.house.rooms]
        assert set(REGION_TYPES.values()) >= {r.type for r in house.rooms}
        assert all(len(r.polygon) == 4 for r in house.rooms) and len(house.doors) == len(h.house.doors)
        # a viewpoint's room is its panorama's region; the excluded viewpoint has no record
        assert [v.id for v in house.viewpoints] == h.graph.ids
        assert [v.room for v in house.viewpoints] == h.graph.rooms
        cats = {o.category for o in house.objects}
        assert "wall" not in cats and "floor" not in cats and len(house.objects) > 10
        seen = {i for v in house.viewpoints for view in v.views for i in view}
        assert len(seen) > 10
        # the download's connectivity less its viewpoint that is not included (the last one)
        _, entries = load_connectivity(world / "connectivity" / f"{h.scan}_connectivity.json")
        src = json.loads((mp3d_download.connectivity / f"{h.scan}_connectivity.json").read_text())
        assert src[-1]["image_id"] == h.excluded and not src[-1]["included"]
        assert [e.image_id for e in entries] == [s["image_id"] for s in src[:-1]] == h.graph.ids
        for e, s in zip(entries, src):
            pose = np.array(e.pose).reshape(4, 4)
            assert np.allclose(pose[:3, :3], HEADING0), "panoramas are world-aligned, so are the poses"
            assert pose[:3, 3].tolist() == np.array(s["pose"]).reshape(4, 4)[:3, 3].tolist()
            assert (e.included, e.visible, e.unobstructed, e.height) == (True, s["visible"][:-1], s["unobstructed"][:-1], s["height"])
        assert not (world / "panos" / h.scan / f"{h.excluded}.rgb.jpg").exists()
        for vp in h.graph.ids[:2]:
            for kind, shape in (("rgb.jpg", (64, 128, 3)), ("depth.png", (64, 128)), ("sem.png", (64, 128)), ("inst.png", (64, 128))):
                img = cv2.imread(str(world / "panos" / h.scan / f"{vp}.{kind}"), cv2.IMREAD_UNCHANGED)
                assert img.shape == shape


def test_seed_episodes_are_r2r_train_and_val_unseen(mp3d_download, world):
    source = load_r2r(world / "annotations" / "R2R_source.json")
    train = load_r2r(mp3d_download.r2r / "R2R_train.json")
    unseen = load_r2r(mp3d_download.r2r / "R2R_val_unseen.json")
    # R2R's val_seen paths lie in train houses and stay out of the seed episodes
    key = lambda e: (e.scan, tuple(e.path), tuple(e.instructions))  # noqa: E731
    assert sorted(map(key, source)) == sorted(map(key, train + unseen))
    assert [e.path_id for e in source] == list(range(len(source)))


def test_locate_room_for_a_panorama_without_region(mp3d_download):
    from schemas.mp3d_house import load_house
    from schemas.mp3d_download import Mp3dDownload

    h = mp3d_download.houses[0]
    house = load_house(Mp3dDownload(mp3d_download.mp3d_root).house_file(h.scan))
    for i, vp in enumerate(h.graph.ids):
        if h.graph.doorways[i] < 0:
            assert locate_room(house, tuple(h.graph.positions[i])) == h.graph.rooms[i]


# ---------------------------------------------------------------- bad input


ONE_HOUSE = ["world.scans=[synthHouse0]", "world.mp3d_heldout_split=''"]


@pytest.fixture
def copy(mp3d_download, tmp_path):
    """A copy of the download to break (only the first house's scan folder)."""
    from tests.stages.world.mp3d_download import SyntheticDownload

    dl = SyntheticDownload(tmp_path / "download", mp3d_download.face_size, mp3d_download.houses)
    shutil.copytree(mp3d_download.connectivity, dl.connectivity)
    shutil.copytree(mp3d_download.r2r, dl.r2r)
    scan = mp3d_download.houses[0].scan
    shutil.copytree(mp3d_download.mp3d_root / "v1" / "scans" / scan, dl.mp3d_root / "v1" / "scans" / scan)
    return dl


def _faces(dl, vp_index=0):
    h = dl.houses[0]
    return sorted((dl.mp3d_root / "v1" / "scans" / h.scan / "matterport_skybox_images").glob(f"{h.graph.ids[vp_index]}_skybox*_sami.jpg"))


def _fails(dl, tmp_path, extra=()) -> DataError:
    out = tmp_path / "out"
    with pytest.raises(DataError) as err:
        run_world(dl, out, ONE_HOUSE + list(extra))
    assert not (out / "houses").exists() and not (out / "panos").exists(), "nothing partial is left"
    return err.value


def test_missing_scan_folder(copy, tmp_path):
    shutil.rmtree(copy.mp3d_root / "v1" / "scans" / "synthHouse0")
    err = _fails(copy, tmp_path)
    assert err.file.endswith("v1/scans/synthHouse0") and "no such scan folder" in err.message


def test_missing_viewpoint_stops_or_is_skipped(copy, tmp_path, caplog):
    h = copy.houses[0]
    face = _faces(copy, 4)[2]
    face.unlink()
    err = _fails(copy, tmp_path)
    assert err.file == str(face) and err.record == h.graph.ids[4] and "on_missing_viewpoint=skip" in err.message

    out = run_world(copy, tmp_path / "skipped", ONE_HOUSE + ["world.on_missing_viewpoint=skip"])
    stats = json.loads((out / "manifest.json").read_text())["stages"]["world"]["stats"]
    assert stats["viewpoints_skipped"] == 1
    dropped = sum(h.graph.ids[4] in e["path"] for e in h.episodes[2:])  # the first two are val_seen's
    assert stats["episodes_dropped"] == dropped and stats["episodes"] == len(h.episodes) - 2 - dropped
    assert any("leaving out viewpoint" in r.getMessage() for r in caplog.records)
    _, entries = load_connectivity(out / "connectivity" / "synthHouse0_connectivity.json")
    assert [e.image_id for e in entries] == [vp for vp in h.graph.ids if vp != h.graph.ids[4]]
    assert [v.id for v in HouseFile.load(out / "houses" / "synthHouse0.json").viewpoints] == [e.image_id for e in entries]


def test_face_of_the_wrong_size(copy, tmp_path):
    face = _faces(copy)[3]
    cv2.imwrite(str(face), np.zeros((100, 128, 3), np.uint8))
    err = _fails(copy, tmp_path)
    assert err.file == str(face) and "128x100, expected 128x128" in err.message


def test_unreadable_jpeg(copy, tmp_path):
    face = _faces(copy)[1]
    face.write_bytes(b"\xff\xd8 not a jpeg")
    err = _fails(copy, tmp_path)
    assert err.file == str(face) and err.message == "unreadable JPEG"


def test_bad_house_line(copy, tmp_path):
    path = copy.mp3d_root / "v1" / "scans" / "synthHouse0" / "house_segmentations" / "synthHouse0.house"
    lines = path.read_text().splitlines()
    n = next(i for i, line in enumerate(lines) if line.startswith("O "))
    lines[n] = lines[n].rsplit(" ", 2)[0]  # two fields short
    path.write_text("\n".join(lines) + "\n")
    err = _fails(copy, tmp_path)
    assert err.file == str(path) and err.record == f"line {n + 1}" and "expected 24" in err.message


def test_missing_depth(copy, tmp_path):
    h = copy.houses[0]
    depth = copy.mp3d_root / "v1" / "scans" / h.scan / "matterport_skybox_images" / f"{h.graph.ids[0]}_skybox_depth_small.png"
    depth.unlink()
    err = _fails(copy, tmp_path, ["world.mp3d_depth=skybox"])
    assert err.file == str(depth)


def test_without_a_download_the_stage_says_what_runs(mp3d_download, tmp_path):
    cfg = load_config("tiny", overrides=mp3d_download.overrides() + ["world.mp3d_root=''"])
    with pytest.raises(ConfigError, match="world.mp3d_root is not set.*envdream partition"):
        run_pipeline(cfg, tmp_path / "out", ["world"], RunOptions(progress=False, workers=1), echo=lambda *_: None)
    (tmp_path / "empty").mkdir()
    cfg = load_config("tiny", overrides=mp3d_download.overrides() + [f"world.mp3d_root={tmp_path / 'empty'}"])
    with pytest.raises(DataError, match="no v1/scans folder"):
        run_pipeline(cfg, tmp_path / "out", ["world"], RunOptions(progress=False, workers=1), echo=lambda *_: None)
