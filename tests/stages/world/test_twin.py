"""R2R twins on real scans of ../shared/data: the graph kept, R2R's paths valid, REVERIE's objects
where their boxes say, stairs on the stair edges, nothing across an edge, cameras on floors.

17DRP5sb8fy is one storey; JF19kD82Mey has two storeys joined by stairs (22 edges climbing more
than 0.25 m). Skipped where the data is absent.
"""
from __future__ import annotations

import json
import math

import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from schemas.connectivity import load_connectivity
from schemas.errors import DataError
from schemas.house import HouseFile
from schemas.r2r import load_r2r, path_problem
from schemas.reverie import load_category_mapping, load_scan_boxes
from stages.lib.graphlib import Graph
from stages.world.catalog import MPCAT40_INDEX
from stages.world.sources.twin import TwinSource, blocked, twin_graph
from stages.world.stage import WorldConfig
from stages.world.twin import STEPS_MIN_RISE
from stages.world.twin_objects import Views, room_type

SCANS = ["17DRP5sb8fy", "JF19kD82Mey"]
STAIRS_SCAN = "JF19kD82Mey"
W, H = 256, 128


def twin_settings(shared) -> list[str]:
    return [f"world.connectivity={shared / 'mp3d' / 'connectivity'}", f"world.r2r={shared / 'r2r'}",
            f"world.reverie={shared / 'reverie' / 'bbox_by_scan'}",
            f"world.category_mapping={shared / 'knowledge' / 'matterport_metadata' / 'category_mapping.tsv'}"]


@pytest.fixture(scope="module")
def twins(shared_data, tmp_path_factory):
    root = tmp_path_factory.mktemp("twins")
    cfg = load_config("twin", overrides=twin_settings(shared_data) + [
        f"world.scans=[{','.join(SCANS)}]", f"world.pano_width={W}", f"world.pano_height={H}"])
    run_pipeline(cfg, root, ["world"], RunOptions(progress=False, workers=1), echo=lambda *_: None)
    return root


def _stats(root, scan) -> dict:
    return json.loads((root / ".state" / "done" / "world" / f"{scan}.json").read_text())["stats"]


def test_the_graph_is_matterports(twins, shared_data):
    for scan in SCANS:
        _, real = load_connectivity(shared_data / "mp3d" / "connectivity" / f"{scan}_connectivity.json")
        _, ours = load_connectivity(twins / "connectivity" / f"{scan}_connectivity.json")
        inc = [e for e in real if e.included]
        assert [e.image_id for e in ours] == [e.image_id for e in inc]
        assert np.abs(np.array([e.position for e in ours]) - np.array([e.position for e in inc])).max() <= 1e-6
        g_real, g_ours = Graph.from_connectivity(real), Graph.from_connectivity(ours)
        assert sorted(g_real.edges()) == sorted(g_ours.edges())


def test_every_r2r_path_is_valid_with_its_distance(twins, shared_data):
    r2r = {ep.path_id: ep for ep in load_r2r(shared_data / "r2r" / "R2R_train.json") if ep.scan in SCANS}
    for scan in SCANS:
        _, entries = load_connectivity(twins / "connectivity" / f"{scan}_connectivity.json")
        graph = Graph.from_connectivity(entries)
        seeds = json.loads((twins / "annotations" / "source" / f"{scan}.json").read_text())
        assert len(seeds) == sum(ep.scan == scan for ep in r2r.values()) > 0
        for e in seeds:
            ep = r2r[e["path_id"]]
            assert e["instructions"] == ep.instructions  # R2R's own people's instructions
            assert path_problem(ep, graph) is None
            assert abs(graph.path_length(ep.path) - ep.distance) < 0.01


def test_objects_reproject_onto_reveries_boxes(twins, shared_data):
    """Each placed object's box, projected into the views REVERIE lists it in, against REVERIE's
    bbox2d. The placement fits the boxes, so this measures how well one axis-aligned 3-D box
    explains them all; measured on these two scans: median IoU 0.71, 69% at 0.5 or more."""
    ious = []
    for scan in SCANS:
        house = HouseFile.load(twins / "houses" / f"{scan}.json")
        cams = {v.id: np.array(v.position) for v in house.viewpoints}
        found, _ = load_scan_boxes(shared_data / "reverie" / "bbox_by_scan", scan)
        assert house.objects and all(o.source_id in found for o in house.objects)
        for o in house.objects:
            sights = [(cams[s.viewpoint], v, b) for s in found[o.source_id].sightings if s.viewpoint in cams
                      for v, b in zip(s.views, s.boxes) if b[2] > 0 and b[3] > 0]
            views = Views(np.array([c for c, _, _ in sights]), np.array([v for _, v, _ in sights]),
                          np.array([b for _, _, b in sights]))
            ious += list(views.iou(np.array(o.center), np.array(o.size)))
    ious = np.array(ious)
    assert np.median(ious) > 0.65 and (ious >= 0.5).mean() > 0.6


def test_stairs_along_the_stair_edges(twins):
    """From the low end of every edge climbing half a metre or more, the panorama shows stairs in the
    edge's direction (the view of R2R's heading towards the next viewpoint)."""
    _, entries = load_connectivity(twins / "connectivity" / f"{STAIRS_SCAN}_connectivity.json")
    graph = twin_graph(entries)
    floors = graph.floors
    checked = 0
    for i, j in graph.edges:
        lo, hi = (i, j) if floors[i] < floors[j] else (j, i)
        if floors[hi] - floors[lo] < 0.5:
            continue
        d = graph.cameras[hi] - graph.cameras[lo]
        heading = math.atan2(d[0], d[1])
        sem = cv2.imread(str(twins / "panos" / STAIRS_SCAN / f"{graph.ids[lo]}.sem.png"), cv2.IMREAD_UNCHANGED)
        col = int(((heading / (2 * math.pi) + 0.5) % 1.0) * W)
        window = np.take(sem, range(col - W // 12, col + W // 12), axis=1, mode="wrap")
        assert (window == MPCAT40_INDEX["stairs"]).mean() > 0.02, (graph.ids[lo], graph.ids[hi])
        checked += 1
    assert checked >= 3
    assert _stats(twins, STAIRS_SCAN)["stair_edges"] == int((np.abs(floors[graph.edges[:, 0]] - floors[graph.edges[:, 1]]) > STEPS_MIN_RISE).sum())


def test_no_wall_or_object_across_an_edge(twins):
    """The exported mesh, ray-cast along every edge (the camera line and the line a metre above
    the floors): nothing before the far end."""
    for scan in SCANS:
        _, entries = load_connectivity(twins / "connectivity" / f"{scan}_connectivity.json")
        graph = twin_graph(entries)
        mesh = trimesh.load(twins / "meshes" / f"{scan}.glb", force="mesh")
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
        h0, h1 = blocked(scene, graph)
        assert (h0 < 0).all() and (h1 < 0).all(), scan
        assert _stats(twins, scan)["edges_blocked"] == 0 and _stats(twins, scan)["cameras_blocked"] == 0


def test_cameras_stand_on_their_floor_under_a_ceiling(twins):
    """Straight down, each panorama's depth is the viewpoint's connectivity height; straight up
    there is a ceiling above the camera."""
    for scan in SCANS:
        _, entries = load_connectivity(twins / "connectivity" / f"{scan}_connectivity.json")
        for e in entries:
            depth = cv2.imread(str(twins / "panos" / scan / f"{e.image_id}.depth.png"), cv2.IMREAD_UNCHANGED) / 1000.0
            down, up = depth[-1], depth[0]
            elevation = (0.5 - (H - 0.5) / H) * math.pi  # the bottom row's rays: a hair off vertical
            assert np.median(down) * -math.sin(elevation) == pytest.approx(e.height, abs=0.03), (scan, e.image_id)
            assert (up > 0.3).all(), (scan, e.image_id)


def test_every_room_has_a_type_and_objects_keep_their_reverie_id(twins):
    house = HouseFile.load(twins / "houses" / f"{STAIRS_SCAN}.json")
    assert {r.level for r in house.rooms} >= {0, 1}
    assert all(r.type for r in house.rooms)
    stats = _stats(twins, STAIRS_SCAN)
    assert stats["objects"] == len(house.objects)
    assert stats["objects_reverie"] == stats["objects"] + stats["objects_unmapped"] + stats["objects_structure"] \
        + stats["objects_unplaced"] + stats["objects_blocking"]


def test_room_type_rules():
    assert room_type([("toilet", "toilet"), ("towel", "towel")])[0] == "bathroom"
    assert room_type([("bed", "bed"), ("desk", "table")])[0] == "bedroom"  # the bed rule comes first
    assert room_type([("bath cabinet", "cabinet")], hallway=True)[0] == "hallway"  # a cabinet types nothing
    assert room_type([("refrigerator", "appliances"), ("chair", "chair")])[0] == "kitchen"
    assert room_type([("bed sheet", "misc")])[0] == "other room"  # the head noun decides: a sheet
    assert room_type([("sofa", "sofa")], stairs=True)[0] == "stairs"
    assert room_type([("washing machine", "appliances")])[0] == "laundry room"
    # most objects decide: one toilet in a large room with a sofa group
    assert room_type([("toilet", "toilet"), ("sofa", "sofa"), ("couch", "sofa"), ("coffee table", "table")])[0] == "living room"


def test_both_reverie_layouts_read_the_same(shared_data, tmp_path):
    scan = SCANS[0]
    per_scan = json.loads((shared_data / "reverie" / "bbox_by_scan" / f"{scan}.json").read_text())
    for vp, objs in per_scan.items():  # the REVERIE repository's BBox/<scan>_<viewpoint>.json
        (tmp_path / f"{scan}_{vp}.json").write_text(json.dumps({vp: objs}))
    a, _ = load_scan_boxes(shared_data / "reverie" / "bbox_by_scan", scan)
    b, files = load_scan_boxes(tmp_path, scan)
    assert len(files) == len(per_scan)
    assert {k: (o.name, sorted((s.viewpoint, s.views, s.boxes) for s in o.sightings)) for k, o in a.items()} == \
        {k: (o.name, sorted((s.viewpoint, s.views, s.boxes) for s in o.sightings)) for k, o in b.items()}


def test_bad_input_names_file_record_and_field(shared_data, tmp_path):
    bad = tmp_path / "boxes"
    bad.mkdir()
    (bad / "17DRP5sb8fy.json").write_text(json.dumps({"vp1": {"7": {"name": "chair", "visible_pos": [3], "bbox2d": []}}}))
    with pytest.raises(DataError) as err:
        load_scan_boxes(bad, "17DRP5sb8fy")
    assert err.value.record == "vp1/7" and err.value.field == "bbox2d" and "17DRP5sb8fy.json" in err.value.file
    tsv = tmp_path / "mapping.tsv"
    tsv.write_text("index\traw_category\tmpcat40\tmpcat40index\n1\tchair\tchair\tthree\n")
    with pytest.raises(DataError) as err:
        load_category_mapping(tsv)
    assert err.value.record == "line 2" and err.value.field == "mpcat40index"
    # an R2R scan without a connectivity file stops before any house
    conn = tmp_path / "connectivity"
    conn.mkdir()
    src = TwinSource(WorldConfig(source="twin", connectivity=str(conn), r2r=str(shared_data / "r2r"), scans=["17DRP5sb8fy"]))
    with pytest.raises(DataError) as err:
        src.check()
    assert "17DRP5sb8fy" in str(err.value) and "connectivity" in str(err.value)


def test_fidelity_report(twins, shared_data, tmp_path):
    from stages.world.twin_fidelity import main

    out = tmp_path / "fidelity.json"
    main([str(twins), "--connectivity", str(shared_data / "mp3d" / "connectivity"), "--r2r", str(shared_data / "r2r"),
          "--reverie", str(shared_data / "reverie" / "bbox_by_scan"), "--out", str(out)])
    s = json.loads(out.read_text())["summary"]
    assert s["scans"] == 2 and s["position_max_dev"] <= 1e-6 and s["scans_same_edges"] == 2
    assert s["r2r_valid"] == s["r2r_distance_ok"] == s["r2r_paths"] > 0
    assert s["stair_edges"] > 0 and s["stair_edges_seen"] == s["stair_edges"]
    assert s["visibilities_reproduced"] > 0.5 * s["visibilities"]


def test_qa_twins_section(twins):
    """The report's twin section: the world stage's counts and, with the public files the run
    read still at hand, the fidelity measures."""
    from stages.qa.builder import Report, ReportData
    from stages.qa.sections import twins as twins_section

    r = Report(ReportData.load(twins), None, "clip", 0, "cpu")
    out = twins_section.build(r)
    assert out["absent"] is None and len(out["tables"]) == 2
    m = r.metrics["twins"]
    assert m["built"]["twins"] == len(SCANS) and m["built"]["edges_blocked"] == 0
    assert m["fidelity"]["r2r_distance_ok"] == m["fidelity"]["r2r_paths"] > 0


def test_r2r_val_seen_on_the_twins(twins, shared_data):
    """validation.val_seen_r2r: R2R val_seen's episodes of the twins' train houses, checked on
    their graphs; a file with none of them stops naming it."""
    from schemas.layout import Dataset
    from stages.nav.data import r2r_val_seen

    eps = r2r_val_seen(Dataset(twins), shared_data / "r2r" / "R2R_val_seen.json")
    assert eps and {e.scan for e in eps} <= set(SCANS)
    with pytest.raises(DataError) as err:
        r2r_val_seen(Dataset(twins), shared_data / "r2r" / "R2R_val_unseen.json")
    assert "val_seen_r2r" in str(err.value)
