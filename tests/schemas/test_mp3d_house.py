"""Matterport3D ``.house`` files and ``<scan>.conf`` camera files: reading, writing, bad lines."""
from __future__ import annotations

import re

import numpy as np
import pytest

from schemas.errors import DataError
from schemas.mp3d_download import dump_camera_parameters, parse_camera_parameters
from schemas.mp3d_house import dump_house, load_house, parse_house

# Every record kind once or twice, spaced as Matterport's writer spaces them ("%g" numbers).
HOUSE = """ASCII 1.1
H  17DRP5sb8fy  -  2 2 4 1 1 2 2 2 1  1  0 0 0 0 0 -1.5 -2.25 -0.1  8.5 6.5 2.9  0 0 0 0 0
L  0  2  -  3.5 2.1 1.4  -1.5 -2.25 -0.1  8.5 6.5 2.9  0 0 0 0 0
R  0 0  0 0  k  1.2 0.5 0.05  -1.5 -2.25 -0.1  3.5 3 2.8  2.75  0 0 0 0
R  1 0  0 0  l  6 4 0.05  3.5 1 -0.1  8.5 6.5 2.9  2.8  0 0 0 0
P  0 0  1  door  3.5 1.2 0  3.5 2.1 2.05  0 0 0 0
S  0 1  0  floor  6 4 0.05  0 0 1  3.5 1 0.05  8.5 6.5 0.05  0 0 0 0 0
V  0 0  -  3.5 1 0.05  0 0 1  0 0 0
V  1 0  -  8.5 1 0.05  0 0 1  0 0 0
V  2 0  -  8.5 6.5 0.05  0 0 1  0 0 0
V  3 0  -  3.5 6.5 0.05  0 0 1  0 0 0
P  0f37bd0737e349de9d536263a4bdd60d  0 0  0  1.1 0.4 1.52  0 0 0 0 0
P  0e92a69a50414253a23043758f111cec  1 -1  0  6.2 3.9 1.55  0 0 0 0 0
I  0 0   0f37bd0737e349de9d536263a4bdd60d  0 0  1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1  1075 0 640 0 1075 512 0 0 1  1280 1024  1.1 0.4 1.52  0 0 0 0 0
I  1 1   0e92a69a50414253a23043758f111cec  1 5  1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1  1075 0 640 0 1075 512 0 0 1  1280 1024  6.2 3.9 1.55  0 0 0 0 0
C  0  2 kitchen#cabinet  7 cabinet  0 0 0 0 0
C  1  1 wall  1 wall  0 0 0 0 0
O  0 0 0  1 -1 0.4  1 0 0  0 1 0  0.6 0.3 0.4  0 0 0 0 0 0 0 0
O  1 1 1  8.5 4 1.4  0 1 0  -1 0 0  2.5 0.05 1.4  0 0 0 0 0 0 0 0
E  0 0 17 0.42  1 -1 0.4  0.4 -1.3 0  1.6 -0.7 0.8  0 0 0 0 0
"""


def test_reads_every_record_kind():
    h = parse_house(HOUSE, "17DRP5sb8fy.house")
    assert (h.name, h.label, h.bbox) == ("17DRP5sb8fy", "-", (-1.5, -2.25, -0.1, 8.5, 6.5, 2.9))
    assert [r.label for r in h.regions] == ["k", "l"] and h.regions[1].height == 2.8
    assert h.regions[0].bbox == (-1.5, -2.25, -0.1, 3.5, 3.0, 2.8)
    assert (h.portals[0].region0, h.portals[0].region1, h.portals[0].corner1) == (0, 1, (3.5, 2.1, 2.05))
    assert h.region_outline(1) == [(3.5, 1.0), (8.5, 1.0), (8.5, 6.5), (3.5, 6.5)] and h.region_outline(0) == []
    assert h.panorama_regions() == {"0f37bd0737e349de9d536263a4bdd60d": 0, "0e92a69a50414253a23043758f111cec": -1}
    assert h.images[1].camera == 1 and h.images[1].yaw == 5 and h.images[1].width == 1280
    assert h.categories[0].label_name == "kitchen cabinet" and h.categories[0].mpcat40_id == 7
    assert h.objects[1].radii == (2.5, 0.05, 1.4) and h.objects[1].axis1 == (-1.0, 0.0, 0.0)
    assert h.segments[0].object == 0 and h.segments[0].id == 17 and h.segments[0].area == 0.42


def test_round_trip():
    h = parse_house(HOUSE)
    text = dump_house(h)
    again = parse_house(text)
    assert again == h
    assert dump_house(again) == text
    assert text.startswith("ASCII 1.1\nH 17DRP5sb8fy - 2 2 4 1 1 2 2 2 1 1 0 0 0 0 0 ")
    assert "C 0 2 kitchen#cabinet 7 cabinet 0 0 0 0 0\n" in text


def test_load_house_reads_a_file(tmp_path):
    path = tmp_path / "x.house"
    path.write_text(HOUSE)
    assert len(load_house(path).objects) == 2
    with pytest.raises(DataError, match="cannot read"):
        load_house(tmp_path / "missing.house")


def _line_no(prefix: str) -> int:
    return next(n for n, line in enumerate(HOUSE.splitlines(), 1) if line.startswith(prefix))


def _replace_line(prefix: str, new: str | None) -> str:
    lines = HOUSE.splitlines()
    n = _line_no(prefix) - 1
    if new is None:
        del lines[n]
    else:
        lines[n] = new
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("text, line, field, message", [
    (HOUSE.replace("ASCII 1.1", "ASCII 1.0"), 1, "version", "version 1.0"),
    (HOUSE.replace("ASCII 1.1\n", ""), 1, None, "must start with 'ASCII 1.1'"),
    (_replace_line("R  1 0", "R  1 0  0 0  l  6 4 0.05  3.5 1 -0.1  8.5 6.5 2.9  2.8  0 0 0"), "R  1 0", None, "has 19 fields, expected 20"),
    (_replace_line("R  1 0", "R  1 0  0 0  l  6 four 0.05  3.5 1 -0.1  8.5 6.5 2.9  2.8  0 0 0 0"), "R  1 0", "position", "'four' is not a number"),
    (_replace_line("R  1 0", "R  1 0  0 0  l  6 nan 0.05  3.5 1 -0.1  8.5 6.5 2.9  2.8  0 0 0 0"), "R  1 0", "position", "NaN"),
    (_replace_line("R  1 0", "R  1 0  0 0  q  6 4 0.05  3.5 1 -0.1  8.5 6.5 2.9  2.8  0 0 0 0"), "R  1 0", "label", "unknown region label 'q'"),
    (_replace_line("R  1 0", "R  2 0  0 0  l  6 4 0.05  3.5 1 -0.1  8.5 6.5 2.9  2.8  0 0 0 0"), "R  1 0", "index", "is 2, but this is regions record 1"),
    (_replace_line("R  1 0", "R  1 3  0 0  l  6 4 0.05  3.5 1 -0.1  8.5 6.5 2.9  2.8  0 0 0 0"), "R  1 0", "level", "3 is not one of the 1 levels"),
    (_replace_line("O  1 1 1", "O  1 1 9  8.5 4 1.4  0 1 0  -1 0 0  2.5 0.05 1.4  0 0 0 0 0 0 0 0"), "O  1 1 1", "category", "9 is not one of the 2 categories"),
    (_replace_line("O  1 1 1", "O  1 x 1  8.5 4 1.4  0 1 0  -1 0 0  2.5 0.05 1.4  0 0 0 0 0 0 0 0"), "O  1 1 1", "region", "'x' is not an integer"),
    (_replace_line("C  1  1 wall", "X  1  1 wall  1 wall  0 0 0 0 0"), "C  1  1 wall", None, "expected categories record 1 ('C ...'), found 'X'"),
    (_replace_line("E  0 0 17", None), None, None, "file ends after 0 of the 1 segments"),
    (HOUSE + "E  1 0 18 0.1  1 -1 0.4  0.4 -1.3 0  1.6 -0.7 0.8  0 0 0 0 0\n", 21, None, "unexpected 'E' line"),
])
def test_a_bad_line_names_the_file_and_line(text, line, field, message):
    with pytest.raises(DataError) as err:
        parse_house(text, "scans/x/house_segmentations/x.house")
    e = err.value
    assert e.file == "scans/x/house_segmentations/x.house"
    if isinstance(line, str):
        line = _line_no(line)
    if line is not None:
        assert e.record == f"line {line}", str(e)
    assert e.field == field and message in e.message, str(e)


CONF = """dataset matterport
n_images 2
depth_directory undistorted_depth_images
color_directory undistorted_color_images
intrinsics_matrix 1075.1 0 629.7  0 1075.2 522.3  0 0 1
scan 0f37bd0737e349de9d536263a4bdd60d_d0_0.png 0f37bd0737e349de9d536263a4bdd60d_i0_0.jpg 1 0 0 1.5 0 1 0 2.5 0 0 1 1.2 0 0 0 1
intrinsics_matrix 1076.0 0 631.0  0 1076.5 520.0  0 0 1
scan 0f37bd0737e349de9d536263a4bdd60d_d1_0.png 0f37bd0737e349de9d536263a4bdd60d_i1_0.jpg 0 -1 0 1.5 1 0 0 2.5 0 0 1 1.4 0 0 0 1
"""


def test_camera_parameters_read_and_round_trip():
    cams = parse_camera_parameters(CONF, "x.conf")
    (pano, [a, b]), = cams.items()
    assert pano == "0f37bd0737e349de9d536263a4bdd60d"
    assert (a.camera, a.yaw, a.fx, a.cx, a.fy, a.cy) == (0, 0, 1075.1, 629.7, 1075.2, 522.3)
    assert (b.camera, b.fx, b.cy) == (1, 1076.0, 520.0)
    assert np.asarray(b.camera_to_world).reshape(4, 4)[:3, 3].tolist() == [1.5, 2.5, 1.4]
    assert parse_camera_parameters(dump_camera_parameters([a, b])) == cams


@pytest.mark.parametrize("old, new, line, message", [
    ("n_images 2", "n_images 3", "-", "says 3 images but the file has 2"),
    ("intrinsics_matrix 1075.1 0 629.7  0 1075.2 522.3  0 0 1", "intrinsics_matrix 1075.1 0 629.7  0 1075.2", "line 5", "has 5 numbers, expected 9"),
    ("_d0_0.png", "_depth.png", "line 6", "is not named <pano>_d<camera>_<yaw>.png"),
    ("0 0 1 1.2 0 0 0 1", "0 0 1 1.2 0 0 0", "line 6", "has 15 numbers, expected 16"),
    ("dataset matterport", "datset matterport", "line 1", "unknown command 'datset'"),
])
def test_camera_parameters_bad_line(old, new, line, message):
    with pytest.raises(DataError) as err:
        parse_camera_parameters(CONF.replace(old, new, 1), "x.conf")
    assert err.value.record == line and re.search(re.escape(message), err.value.message), str(err.value)
