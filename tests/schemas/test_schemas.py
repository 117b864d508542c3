import json
import math
from pathlib import Path

import pytest

from schemas.connectivity import dump_connectivity, load_connectivity, validate_entries
from schemas.errors import DataError
from schemas.manifest import dump_manifest, load_manifest
from schemas.r2r import R2REpisode, dump_r2r, load_r2r

IDENTITY = [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 1.5, 0, 0, 0, 1.0]


def entry(i: int, n: int, edges: set[tuple[int, int]]) -> dict:
    pose = list(IDENTITY)
    pose[3] = 2.0 * i
    return {
        "image_id": f"vp{i:03d}", "pose": pose, "included": True,
        "visible": [(i, j) in edges or (j, i) in edges for j in range(n)],
        "unobstructed": [(i, j) in edges or (j, i) in edges for j in range(n)],
        "height": 1.5,
    }


def write(path: Path, records) -> Path:
    path.write_text(json.dumps(records))
    return path


@pytest.fixture
def good(tmp_path) -> Path:
    edges = {(0, 1), (1, 2)}
    return write(tmp_path / "house1_connectivity.json", [entry(i, 3, edges) for i in range(3)])


def test_connectivity_round_trip(good, tmp_path):
    scan, entries = load_connectivity(good)
    assert scan == "house1" and len(entries) == 3
    assert entries[1].position == (2.0, 0.0, 1.5)
    again = tmp_path / "again_connectivity.json"
    again.write_text(dump_connectivity(entries))
    assert load_connectivity(again)[1] == entries
    assert json.loads(again.read_text()) == json.loads(good.read_text())


def test_the_column_checks_give_what_the_model_gives(good):
    """A good file is validated on whole columns; the result equals validating each record."""
    from schemas.connectivity import _validate_each, validate_arrays

    raw = json.loads(good.read_text())
    raw[0]["pose"][3], raw[0]["height"] = 1, 2  # ints become floats, as the model makes them
    assert validate_entries(raw, good) == _validate_each(raw, good)
    entries = validate_entries(raw, good)
    assert all(type(x) is float for e in entries for x in e.pose) and type(entries[0].height) is float
    arrays = validate_arrays(raw, good)
    assert arrays.ids == [r["image_id"] for r in raw] and arrays.positions[0].tolist() == [1.0, 0.0, 1.5]


@pytest.mark.parametrize("mutate, record, field", [
    (lambda r: r[1]["unobstructed"].__setitem__(0, False), 0, "unobstructed[1]"),
    (lambda r: r[2]["pose"].__setitem__(3, math.nan), 2, "pose"),
    (lambda r: r[1]["visible"].pop(), 1, "visible"),
    (lambda r: r[0].__setitem__("image_id", "a_b"), 0, "image_id"),
    (lambda r: r[2].__setitem__("image_id", "vp000"), 2, "image_id"),
    (lambda r: r[1].__setitem__("pose", [0.0] * 16), 1, "pose"),
    (lambda r: r[1]["pose"].__setitem__(0, -1.0), 1, "pose"),  # a mirror is not a rotation
    (lambda r: r[0].pop("height"), 0, "height"),
    (lambda r: r[0].__setitem__("included", "maybe"), 0, "included"),
    # Strict types: nothing is coerced from strings or numbers.
    (lambda r: r[0].__setitem__("included", "yes"), 0, "included"),
    (lambda r: r[1].__setitem__("included", 1), 1, "included"),
    (lambda r: r[2].__setitem__("pose", [str(x) for x in r[2]["pose"]]), 2, "pose.0"),
    (lambda r: r[2]["pose"].__setitem__(5, True), 2, "pose.5"),  # a bool is no number here
    (lambda r: r[1]["unobstructed"].__setitem__(0, 0), 1, "unobstructed.0"),
    (lambda r: r[1].__setitem__("height", -1.5), 1, "height"),
    (lambda r: r[1].__setitem__("height", "1.5"), 1, "height"),
    (lambda r: r[0]["visible"].__setitem__(1, 1), 0, "visible.1"),
])
def test_connectivity_bad_input_names_file_record_field(good, mutate, record, field):
    records = json.loads(good.read_text())
    mutate(records)
    write(good, records)
    with pytest.raises(DataError) as err:
        load_connectivity(good)
    assert err.value.file == str(good)
    assert err.value.record == record
    assert err.value.field == field
    assert str(good) in str(err.value) and field in str(err.value)


def test_connectivity_empty_malformed_and_bad_scan(tmp_path):
    empty = tmp_path / "e_connectivity.json"
    empty.write_text("")
    with pytest.raises(DataError, match="empty file"):
        load_connectivity(empty)
    bad = tmp_path / "m_connectivity.json"
    bad.write_text("[{")
    with pytest.raises(DataError, match="malformed JSON"):
        load_connectivity(bad)
    odd = tmp_path / "a_b_connectivity.json"
    odd.write_text("[]")
    with pytest.raises(DataError) as err:
        load_connectivity(odd)
    assert err.value.field == "scan"


def test_r2r_round_trip_and_errors(tmp_path):
    ep = R2REpisode(path_id=3, scan="house1", path=["vp000", "vp001"], heading=1.0,
                    distance=2.0, instructions=["walk to the sofa and stop."])
    path = tmp_path / "R2R_x.json"
    path.write_text(dump_r2r([ep]))
    assert load_r2r(path) == [ep]
    bad = json.loads(path.read_text())
    bad[0]["instructions"] = ["ok", "  "]
    path.write_text(json.dumps(bad))
    with pytest.raises(DataError) as err:
        load_r2r(path)
    assert err.value.record == 0 and err.value.field == "instructions"
    bad[0] = {k: v for k, v in ep.model_dump().items() if k != "heading"}
    path.write_text(json.dumps(bad))
    with pytest.raises(DataError) as err:
        load_r2r(path)
    assert err.value.field == "heading"


def test_manifest_round_trip(tmp_path):
    from tests.pipeline import toy_stages

    toy_stages.run(tmp_path, workers=1)
    manifest = load_manifest(tmp_path / "manifest.json")
    assert manifest.stages["make"].tasks == 6
    again = tmp_path / "again.json"
    again.write_text(dump_manifest(manifest))
    assert load_manifest(again) == manifest
    data = json.loads(again.read_text())
    data["stages"]["make"]["tasks"] = "six"
    again.write_text(json.dumps(data))
    with pytest.raises(DataError) as err:
        load_manifest(again)
    assert err.value.field == "stages.make.tasks"


def test_real_matterport_connectivity_validates(shared_data):
    files = sorted((shared_data / "mp3d" / "connectivity").glob("*_connectivity.json"))
    assert len(files) == 90
    included = 0
    for f in files:
        scan, entries = load_connectivity(f)
        included += sum(e.included for e in entries)
    assert included == 10567  # PROVENANCE.md


@pytest.mark.parametrize("split, paths", [("train", 4675), ("val_seen", 340), ("val_unseen", 783), ("test", 1391)])
def test_real_r2r_validates(shared_data, split, paths):
    episodes = load_r2r(shared_data / "r2r" / f"R2R_{split}.json")
    assert len(episodes) == paths


@pytest.mark.parametrize("field, value", [("path_id", "7"), ("heading", "0.5"), ("instructions", "go"),
                                          ("path", "vp000"), ("distance", True)])
def test_r2r_refuses_coerced_types(tmp_path, field, value):
    rec = {"path_id": 7, "scan": "house1", "path": ["vp000", "vp001"], "heading": 0.5, "distance": 2.0,
           "instructions": ["go"]}
    path = write(tmp_path / "R2R_x.json", [rec, {**rec, field: value}])
    with pytest.raises(DataError) as err:
        load_r2r(path)
    assert err.value.record == 1 and err.value.field == field
