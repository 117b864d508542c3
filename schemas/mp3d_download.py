"""A Matterport3D download: where each file of a scan is, and its camera parameters file.

``Mp3dDownload(root)`` names the paths under ``root/v1/scans/<scan>/`` (the layout of
Matterport's download script, unzipped in place, as Matterport3DSimulator's scripts read it):

    matterport_skybox_images/<pano>_skybox<i>_sami.jpg   six cube faces, i = 0..5 (1024x1024)
    matterport_skybox_images/<pano>_skybox_depth_small.png  the simulator's depth faces, side by side
    undistorted_depth_images/<pano>_d<camera>_<yaw>.png   16-bit depth of the 18 rig images
    undistorted_camera_parameters/<scan>.conf            their intrinsics and camera-to-world poses
    house_segmentations/<scan>.house                      regions, panoramas, objects

The download is only ever read.

``<scan>.conf`` (Matterport's ``data_organization.md``) is one command a line:

    dataset matterport
    n_images <n>
    depth_directory undistorted_depth_images
    color_directory undistorted_color_images
    intrinsics_matrix <fx> 0 <cx>  0 <fy> <cy>  0 0 1
    scan <depth file> <color file> <camera-to-world matrix, 16 numbers, row-major>

An ``intrinsics_matrix`` line holds for the ``scan`` lines after it. The canonical camera looks
along -z with +y up, and image coordinates start at the bottom-left corner of the image.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from schemas.errors import DataError

N_FACES = 6
DEPTH_FILE = re.compile(r"^(?P<pano>[^_/]+)_d(?P<camera>\d+)_(?P<yaw>\d+)\.png$")


class Mp3dDownload:
    """The files of a Matterport3D download under ``root`` (the folder holding ``v1/scans``)."""

    def __init__(self, root: str | Path):
        self.root = Path(root).expanduser()

    @property
    def scans_dir(self) -> Path:
        return self.root / "v1" / "scans"

    def scan_dir(self, scan: str) -> Path:
        return self.scans_dir / scan

    def skybox_dir(self, scan: str) -> Path:
        return self.scan_dir(scan) / "matterport_skybox_images"

    def skybox_face(self, scan: str, pano: str, face: int) -> Path:
        return self.skybox_dir(scan) / f"{pano}_skybox{face}_sami.jpg"

    def skybox_faces(self, scan: str, pano: str) -> list[Path]:
        return [self.skybox_face(scan, pano, i) for i in range(N_FACES)]

    def skybox_depth(self, scan: str, pano: str) -> Path:
        return self.skybox_dir(scan) / f"{pano}_skybox_depth_small.png"

    def depth_dir(self, scan: str) -> Path:
        return self.scan_dir(scan) / "undistorted_depth_images"

    def camera_parameters(self, scan: str) -> Path:
        return self.scan_dir(scan) / "undistorted_camera_parameters" / f"{scan}.conf"

    def house_file(self, scan: str) -> Path:
        return self.scan_dir(scan) / "house_segmentations" / f"{scan}.house"


@dataclass(frozen=True)
class DepthCamera:
    """One undistorted depth image of a panorama's rig and its camera."""

    depth_file: str
    color_file: str
    pano: str
    camera: int
    yaw: int
    fx: float
    fy: float
    cx: float
    cy: float
    camera_to_world: tuple[float, ...]  # 16, row-major


def _numbers(tokens: list[str], count: int, path: Path, where: str, field: str) -> list[float]:
    if len(tokens) != count:
        raise DataError(path, where, field, f"has {len(tokens)} numbers, expected {count}")
    try:
        values = [float(t) for t in tokens]
    except ValueError as exc:
        raise DataError(path, where, field, f"not a number: {exc}") from None
    if not all(math.isfinite(v) for v in values):
        raise DataError(path, where, field, "has a NaN or infinite value")
    return values


def parse_camera_parameters(text: str, path: str | Path = "<conf>") -> dict[str, list[DepthCamera]]:
    """Panorama name -> its depth cameras, in file order."""
    path = Path(path)
    out: dict[str, list[DepthCamera]] = {}
    intrinsics: list[float] | None = None
    declared, seen = None, 0
    for n, line in enumerate(text.splitlines(), start=1):
        tokens = line.split()
        if not tokens:
            continue
        where, cmd = f"line {n}", tokens[0]
        if cmd in ("dataset", "depth_directory", "color_directory"):
            continue
        if cmd == "n_images":
            try:
                declared = int(tokens[1])
            except (IndexError, ValueError):
                raise DataError(path, where, "n_images", "expected one integer") from None
        elif cmd == "intrinsics_matrix":
            intrinsics = _numbers(tokens[1:], 9, path, where, "intrinsics_matrix")
            if intrinsics[0] <= 0 or intrinsics[4] <= 0:
                raise DataError(path, where, "intrinsics_matrix", "focal lengths must be positive")
        elif cmd == "scan":
            if intrinsics is None:
                raise DataError(path, where, None, "a 'scan' line before any 'intrinsics_matrix' line")
            if len(tokens) < 3:
                raise DataError(path, where, None, "expected 'scan <depth file> <color file> <16 numbers>'")
            match = DEPTH_FILE.match(tokens[1])
            if match is None:
                raise DataError(path, where, "depth file", f"{tokens[1]!r} is not named <pano>_d<camera>_<yaw>.png")
            pose = _numbers(tokens[3:], 16, path, where, "camera-to-world")
            fx, _, cx, _, fy, cy = intrinsics[:6]
            cam = DepthCamera(tokens[1], tokens[2], match["pano"], int(match["camera"]), int(match["yaw"]),
                              fx, fy, cx, cy, tuple(pose))
            out.setdefault(cam.pano, []).append(cam)
            seen += 1
        else:
            raise DataError(path, where, None, f"unknown command {cmd!r}")
    if declared is not None and declared != seen:
        raise DataError(path, "-", "n_images", f"says {declared} images but the file has {seen} 'scan' lines")
    return out


def load_camera_parameters(path: str | Path) -> dict[str, list[DepthCamera]]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataError(path, "-", None, f"cannot read: {exc.strerror or exc}") from None
    return parse_camera_parameters(text, path)


def dump_camera_parameters(cameras: list[DepthCamera]) -> str:
    """The text of a ``<scan>.conf`` file; one ``intrinsics_matrix`` line before each change."""
    lines = ["dataset matterport", f"n_images {len(cameras)}",
             "depth_directory undistorted_depth_images", "color_directory undistorted_color_images"]
    current = None
    for c in cameras:
        k = (c.fx, c.fy, c.cx, c.cy)
        if k != current:
            lines.append(f"intrinsics_matrix {c.fx!r} 0 {c.cx!r} 0 {c.fy!r} {c.cy!r} 0 0 1")
            current = k
        lines.append(f"scan {c.depth_file} {c.color_file} " + " ".join(repr(float(v)) for v in c.camera_to_world))
    return "\n".join(lines) + "\n"
