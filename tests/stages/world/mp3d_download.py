"""A synthetic Matterport3D download, in the real layout, written from tiny procedural houses.

Per house (``write_download``):

- ``mp3d/v1/scans/<scan>/matterport_skybox_images/<pano>_skybox<i>_sami.jpg``: the six faces,
  rendered by our renderer straight as cube views (``skybox.face_directions`` through the
  viewpoint's pose), so that converting them is checked against an independent rendering;
- depth as one of the two kinds the download has: the simulator's ``_skybox_depth_small.png``
  (Euclidean, 0.25 mm units), or ``undistorted_depth_images`` (z-distance, 0.25 mm) of an 18-image
  rig (3 tilts x 6 yaws, off-centre cameras and principal points) with its
  ``undistorted_camera_parameters/<scan>.conf``;
- ``house_segmentations/<scan>.house``: levels, regions with floor outlines, portals, panoramas,
  rig images, categories, object boxes (walls, floors and ceilings included, as Matterport3D
  annotates them) and one segment per object;
- ``connectivity/<scan>_connectivity.json`` with real-like poses (a random yaw and a small tilt per
  viewpoint, 32-hex ids), one extra viewpoint not included, and ``scans.txt``;
- ``r2r/R2R_train.json``, ``R2R_val_seen.json`` (in train houses) and ``R2R_val_unseen.json``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from schemas.mp3d_download import DepthCamera, Mp3dDownload, dump_camera_parameters
from schemas.mp3d_house import (
    REGION_TYPES, Category, HouseSegmentation, Image, Level, Object, Panorama, Portal, Region, Segment, Surface,
    Vertex, dump_house,
)
from stages.world.catalog import CATEGORIES, MPCAT40_INDEX
from stages.world.furnish import DOOR_H
from stages.world.house import House, _wall_pieces, generate_house
from stages.world.instructions import make_episodes
from stages.world.navgraph import CAMERA_HEIGHT, NavGraph, build_graph, line_of_sight
from stages.world.render import Renderer
from stages.world.skybox import FACE_SIZE, depth_mm_to_skybox, face_directions, faces_to_strip
from stages.world.sources.procedural import VISIBLE_RANGE, pose_matrix

ROOM_CODES = {name: code for code, name in REGION_TYPES.items()}
HEADING0 = np.asarray(pose_matrix((0, 0, 0)), dtype=np.float64).reshape(4, 4)[:3, :3]
# The rig: 3 cameras (tilted up, level, down) x 6 yaws, small images, off-centre principal point.
RIG_TILTS = (math.radians(35), 0.0, math.radians(-35))
RIG_OFFSET = 0.08  # metres from the rotation axis, along the camera's heading
UNITS = 4000.0


@dataclass(frozen=True)
class Rig:
    """The depth images' size and intrinsics (small for tests; ``REAL_RIG`` is Matterport's size)."""

    size: tuple[int, int] = (64, 80)  # h, w
    f: float = 67.0
    centre: tuple[float, float] = (40.6, 31.1)  # cx, cy (pixels, cy from the bottom row), off-centre


REAL_RIG = Rig((1024, 1280), 1075.0, (641.3, 508.6))
@dataclass
class SyntheticHouse:
    scan: str
    split: str
    house: House
    graph: NavGraph  # ids renamed to the 32-hex panorama names
    instance_ids: list[int]  # per .house object, the procedural instance id (0: walls, floors, ceilings)
    rotations: dict[str, np.ndarray]  # pose rotation of each viewpoint
    depth: str  # "skybox" or "undistorted"
    excluded: str  # the viewpoint marked not included
    episodes: list[dict]


@dataclass
class SyntheticDownload:
    root: Path
    face_size: int
    houses: list[SyntheticHouse] = field(default_factory=list)
    rig: Rig = Rig()

    @property
    def mp3d_root(self) -> Path:
        return self.root / "mp3d"

    @property
    def connectivity(self) -> Path:
        return self.root / "connectivity"

    @property
    def r2r(self) -> Path:
        return self.root / "r2r"

    def overrides(self) -> list[str]:
        """``--set`` items that point the world stage at this download."""
        return ["world.source=mp3d", f"world.mp3d_root={self.mp3d_root}", f"world.connectivity={self.connectivity}",
                f"world.r2r={self.r2r}", f"world.mp3d_face_size={self.face_size}"]


def real_like_rotation(rng: np.random.Generator) -> np.ndarray:
    """A heading-0 camera turned by a random yaw and tilted by up to 0.02 rad, as real poses are."""
    yaw = rng.uniform(0, 2 * math.pi)
    tilt = rng.normal(0, 0.01, size=2)
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(tilt[0]), -math.sin(tilt[0])], [0, math.sin(tilt[0]), math.cos(tilt[0])]])
    ry = np.array([[math.cos(tilt[1]), 0, math.sin(tilt[1])], [0, 1, 0], [-math.sin(tilt[1]), 0, math.cos(tilt[1])]])
    return rz @ rx @ ry @ HEADING0


def render_faces(renderer: Renderer, position, rotation: np.ndarray, n: int):
    """(RGB faces (6, n, n, 3), depth faces (6, n, n) mm) of the cube the simulator shows."""
    dirs = face_directions(n, rotation).astype(np.float32)
    frame = renderer.render_rays(np.asarray(position, np.float32), dirs)
    return frame.rgb, frame.depth


def rig_cameras(pano: str, position, rng: np.random.Generator, rig: Rig) -> list[DepthCamera]:
    """The 18 cameras of one panorama: canonical cameras (look -z, +y up) around the pano centre."""
    yaw0 = rng.uniform(0, 2 * math.pi)
    cams = []
    for c, tilt in enumerate(RIG_TILTS):
        for k in range(6):
            heading = yaw0 + k * math.pi / 3
            f = np.array([math.sin(heading) * math.cos(tilt), math.cos(heading) * math.cos(tilt), math.sin(tilt)])
            r = np.array([math.cos(heading), -math.sin(heading), 0.0])
            u = np.cross(r, f)
            centre = np.asarray(position) + RIG_OFFSET * np.array([math.sin(heading), math.cos(heading), 0.0]) \
                + np.array([0, 0, 0.06 * (1 - c)])
            pose = np.eye(4)
            pose[:3, :3] = np.stack([r, u, -f], axis=1)
            pose[:3, 3] = centre
            cams.append(DepthCamera(f"{pano}_d{c}_{k}.png", f"{pano}_i{c}_{k}.jpg", pano, c, k, rig.f, rig.f,
                                    rig.centre[0], rig.centre[1], tuple(float(v) for v in pose.reshape(-1))))
    return cams


def render_rig_depth(renderer: Renderer, cams: list[DepthCamera], rig: Rig) -> list[np.ndarray]:
    """The undistorted depth images of rig cameras: z-distance, 0.25 mm units, 0 = no hit.

    One cast for all of them (each ray from its own camera's centre)."""
    import open3d as o3d

    h, w = rig.size
    rows, cols = np.mgrid[0:h, 0:w]
    rays, lengths = [], []
    for cam in cams:
        y_up = h - 1 - rows
        ray = np.stack([(cols - cam.cx) / cam.fx, (y_up - cam.cy) / cam.fy, -np.ones((h, w))], axis=-1)
        pose = np.asarray(cam.camera_to_world).reshape(4, 4)
        length = np.linalg.norm(ray, axis=-1)
        dirs = (ray @ pose[:3, :3].T) / length[..., None]
        rays.append(np.concatenate([np.broadcast_to(pose[:3, 3], (h, w, 3)), dirs], axis=-1))
        lengths.append(length)
    t = renderer.scene.cast_rays(o3d.core.Tensor(np.stack(rays).astype(np.float32)))["t_hit"].numpy()
    z = t / np.stack(lengths)  # the ray is unit length; its viewing-axis component is 1 / length
    return list(np.where(np.isfinite(z), np.minimum(np.round(z * UNITS), 65535), 0).astype(np.uint16))


def _obb_of_triangles(tris: np.ndarray, yaw: float):
    """Centre, axes and radii of the box of ``tris`` in the frame turned by ``yaw`` about z."""
    a0 = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    a1 = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    axes = np.stack([a0, a1, [0.0, 0.0, 1.0]])
    local = tris.reshape(-1, 3) @ axes.T
    lo, hi = local.min(0), local.max(0)
    return tuple((axes.T @ ((lo + hi) / 2)).tolist()), tuple(a0.tolist()), tuple(a1.tolist()), tuple(((hi - lo) / 2).tolist())


def house_segmentation(scan: str, house: House, ids: list[str], positions: np.ndarray, rooms: list[int],
                       cams: dict[str, list[DepthCamera]], rig: Rig) -> tuple[HouseSegmentation, list[int]]:
    """The ``.house`` records of a procedural house (its rooms, doors, viewpoints and objects), and
    the procedural instance id of each object."""
    lo = house.soup.tris.reshape(-1, 3).min(0)
    hi = house.soup.tris.reshape(-1, 3).max(0)
    bbox = tuple(float(v) for v in (*lo, *hi))
    hs = HouseSegmentation(name=scan, label="-", bbox=bbox)
    hs.levels.append(Level(0, len(house.rooms), "-", tuple(float(v) for v in (lo + hi) / 2), bbox))
    for i, r in enumerate(house.rooms):
        assert r.id == i
        box = (r.x0, r.y0, 0.0, r.x1, r.y1, house.height)
        hs.regions.append(Region(i, 0, ROOM_CODES[r.type], (*r.center, 0.0), box, house.height))
        hs.surfaces.append(Surface(i, i, "floor", (*r.center, 0.0), (0.0, 0.0, 1.0), (r.x0, r.y0, 0.0, r.x1, r.y1, 0.0)))
        for x, y in ((r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)):
            hs.vertices.append(Vertex(len(hs.vertices), i, "-", (x, y, 0.0), (0.0, 0.0, 1.0)))
    for d in house.doors:
        (a, b) = ((d.coord, d.s0), (d.coord, d.s1)) if d.axis == "x" else ((d.s0, d.coord), (d.s1, d.coord))
        hs.portals.append(Portal(len(hs.portals), d.rooms[0], d.rooms[1], "door" if d.kind != "opening" else "opening",
                                 (*a, 0.0), (*b, DOOR_H)))
    for i, vp in enumerate(ids):
        hs.panoramas.append(Panorama(vp, i, rooms[i], tuple(float(v) for v in positions[i])))
        for cam in cams.get(vp, []):
            pose = np.asarray(cam.camera_to_world).reshape(4, 4)
            k = (cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0)
            hs.images.append(Image(len(hs.images), i, vp, cam.camera, cam.yaw,
                                   tuple(float(v) for v in np.linalg.inv(pose).reshape(-1)), k,
                                   rig.size[1], rig.size[0], tuple(float(v) for v in pose[:3, 3])))
    # categories: walls, floors and ceilings as Matterport3D annotates them, then the furniture
    names = ["wall", "floor", "ceiling"] + sorted({o.category for o in house.objects})
    for k, name in enumerate(names):
        mpcat40 = name if name in MPCAT40_INDEX and name not in CATEGORIES else CATEGORIES[name][0]
        hs.categories.append(Category(k, k + 1, name.replace("_", " "), MPCAT40_INDEX[mpcat40], mpcat40))
    cat_of = {name: k for k, name in enumerate(names)}

    instance_ids: list[int] = []

    def add_object(region: int, name: str, centre, a0, a1, radii, area: float, inst: int = 0) -> None:
        index = len(hs.objects)
        instance_ids.append(inst)
        hs.objects.append(Object(index, region, cat_of[name], centre, a0, a1, radii))
        hs.segments.append(Segment(index, index, 1000 + index, area, centre, _box(centre, radii)))

    def add_box(region: int, name: str, lo3, hi3) -> None:
        lo3, hi3 = np.asarray(lo3, float), np.asarray(hi3, float)
        size = hi3 - lo3
        add_object(region, name, tuple(((lo3 + hi3) / 2).tolist()), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                   tuple((size / 2).tolist()), float(size[0] * size[1]))

    for r in house.rooms:
        add_box(r.id, "floor", (r.x0, r.y0, -0.02), (r.x1, r.y1, 0.0))
        add_box(r.id, "ceiling", (r.x0, r.y0, house.height), (r.x1, r.y1, house.height + 0.02))
        for wlo, whi in _wall_pieces(r, house.doors, house.height):
            add_box(r.id, "wall", wlo, whi)
    soup = house.soup
    for o in house.objects:
        tris = soup.tris[soup.inst == o.id]
        if len(tris):
            add_object(o.room, o.category, *_obb_of_triangles(tris, o.yaw), float(len(tris)), o.id)
    return hs, instance_ids


def _box(centre, radii):
    c, r = np.asarray(centre), np.asarray(radii)
    return tuple(float(v) for v in (*(c - r), *(c + r)))


def _write_jpeg(path: Path, rgb: np.ndarray) -> None:
    ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    path.write_bytes(buf.tobytes())


def _write_png16(path: Path, img: np.ndarray) -> None:
    assert cv2.imwrite(str(path), img)


def write_house(dl: SyntheticDownload, scan: str, split: str, seed: int, depth: str, rng_ids,
                with_images: int | None = None) -> SyntheticHouse:
    """One house; only its first ``with_images`` viewpoints get images when that is given."""
    rng = np.random.default_rng(seed)
    house = generate_house(rng, 4, 5)
    renderer = Renderer(house, nthreads=0)
    graph = build_graph(house, renderer, rng, 2.0, 4.0, 0.6)
    visible = line_of_sight(renderer, graph.positions, VISIBLE_RANGE, heights=(CAMERA_HEIGHT,)) | graph.adjacency
    graph.ids = [rng_ids.bytes(16).hex() for _ in graph.ids]
    episodes = make_episodes(house, graph, scan, rng, 12, 3)
    # Real files list a few viewpoints that are not included (no edges, images all the same):
    # one more, half a metre from the first viewpoint.
    excluded = rng_ids.bytes(16).hex()
    n = len(graph.ids)
    ids = graph.ids + [excluded]
    positions = np.vstack([graph.positions, graph.positions[0] + [0.5, 0.0, 0.0]])
    rooms = graph.rooms + [graph.rooms[0]]
    adjacency = np.zeros((n + 1, n + 1), bool)
    adjacency[:n, :n] = graph.adjacency
    visible = np.pad(visible, ((0, 1), (0, 1)))

    download = Mp3dDownload(dl.mp3d_root)
    for folder in (download.skybox_dir(scan), download.depth_dir(scan), download.camera_parameters(scan).parent,
                   download.house_file(scan).parent):
        folder.mkdir(parents=True, exist_ok=True)
    rotations, cams, entries = {}, {}, []
    for i, vp in enumerate(ids):
        rotation = real_like_rotation(rng)
        rotations[vp] = rotation
        pose = np.eye(4)
        pose[:3, :3] = rotation
        pose[:3, 3] = positions[i]
        entries.append({"image_id": vp, "pose": [float(v) for v in pose.reshape(-1)], "included": vp != excluded,
                        "visible": [bool(v) for v in visible[i]], "unobstructed": [bool(v) for v in adjacency[i]],
                        "height": CAMERA_HEIGHT})
        if with_images is not None and i >= with_images:
            continue
        rgb, depth_mm = render_faces(renderer, positions[i], rotation, dl.face_size)
        for k, path in enumerate(download.skybox_faces(scan, vp)):
            _write_jpeg(path, rgb[k])
        if depth == "skybox":  # the simulator's depth skyboxes are 512 pixels a face at most
            step = max(1, dl.face_size // FACE_SIZE)
            _write_png16(download.skybox_depth(scan, vp), faces_to_strip(depth_mm_to_skybox(depth_mm[:, ::step, ::step])))
        else:
            cams[vp] = rig_cameras(vp, positions[i], rng, dl.rig)
            for cam, image in zip(cams[vp], render_rig_depth(renderer, cams[vp], dl.rig)):
                _write_png16(download.depth_dir(scan) / cam.depth_file, image)
    if cams:
        download.camera_parameters(scan).write_text(dump_camera_parameters([c for vp in ids for c in cams.get(vp, [])]))
    segmentation, instance_ids = house_segmentation(scan, house, ids, positions, rooms, cams, dl.rig)
    download.house_file(scan).write_text(dump_house(segmentation))
    dl.connectivity.mkdir(parents=True, exist_ok=True)
    (dl.connectivity / f"{scan}_connectivity.json").write_text(json.dumps(entries))
    return SyntheticHouse(scan, split, house, graph, instance_ids, rotations, depth, excluded, episodes)


def write_download(root: Path, face_size: int = 128, seed: int = 0,
                   houses: tuple[tuple[str, str, str], ...] = (("synthHouse0", "train", "skybox"),
                                                               ("synthHouse1", "train", "undistorted"),
                                                               ("synthHouse2", "val_unseen", "skybox")),
                   rig: Rig = Rig(), with_images: int | None = None) -> SyntheticDownload:
    """A download of ``houses`` (scan, R2R split, depth kind) under ``root``."""
    dl = SyntheticDownload(Path(root), face_size, rig=rig)
    rng_ids = np.random.default_rng(seed + 1000)
    for k, (scan, split, depth) in enumerate(houses):
        dl.houses.append(write_house(dl, scan, split, seed + k, depth, rng_ids, with_images))
    (dl.connectivity / "scans.txt").write_text("".join(f"{h.scan}\n" for h in dl.houses))
    files: dict[str, list[dict]] = {"train": [], "val_seen": [], "val_unseen": []}
    next_id = 0
    for h in dl.houses:
        for k, e in enumerate(h.episodes):
            # as in R2R, a few paths of the train houses are val_seen's
            split = "val_seen" if h.split == "train" and k < 2 else h.split
            files[split].append({**e, "path_id": next_id})
            next_id += 1
    dl.r2r.mkdir(parents=True, exist_ok=True)
    for split, episodes in files.items():
        (dl.r2r / f"R2R_{split}.json").write_text(json.dumps(episodes))
    return dl
