"""``world.source: mp3d``: source houses read from a Matterport3D download.

Which houses: the scans of two R2R split files (``world.r2r``): ``R2R_<mp3d_train_split>.json``
gives the train houses and their seed instructions, ``R2R_<mp3d_heldout_split>.json`` the
held-out ones (R2R's val_unseen: houses no training stage sees). R2R's val_seen episodes, which
lie in train houses, are left out, as R2R keeps them out of training.

Per house, read from ``world.connectivity`` and the download (``world.mp3d_root``, read only):

- the simulator's connectivity file, kept but for two things: each pose's rotation becomes the
  heading-0 camera, since the panoramas are resampled world-aligned (DESIGN.md), and only the
  viewpoints with panoramas stay -- the included ones, less any left out for missing images. No
  graph uses the others, and every viewpoint of a connectivity file needs its images (the
  simulator loads them all when it preloads; the USD scenes reference each one's panorama);
- the six skybox faces of each included viewpoint (``stages.world.skybox``: the simulator's face
  order and orientation, through the viewpoint's real pose rotation) -> ``panos/<scan>/<vp>.rgb.jpg``;
  faces are first area-filtered to the panorama's resolution, or the resampling would alias;
- depth (``sources.mp3d_depth``) -> ``.depth.png``; classes and instances from the ``.house``
  object boxes (``sources.mp3d_objects``) -> ``.sem.png``, ``.inst.png``;
- ``house_segmentations/<scan>.house``: its regions are the rooms of ``houses/<scan>.json``
  (a viewpoint's room is its panorama's region), its portals the doors, its objects the objects;
- the house's R2R episodes -> ``annotations/source/<scan>.json``, each checked against the graph.

The files hashed for resuming are the connectivity, ``.house``, camera parameters and R2R
files; the images (about 12 GB for 72 scans) are not, since a download does not change: to redo a
house after replacing its images, delete ``.state/done/world/<scan>.json``.
"""
from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from pipeline.config import ConfigError
from pipeline.stage import TaskContext
from schemas.connectivity import SUFFIX, ConnectivityEntry, dump_connectivity, load_connectivity
from schemas.errors import DataError
from schemas.house import EQUIRECT_CONVENTION, DoorRecord, HouseFile, PanoInfo, RoomRecord, ViewpointRecord
from schemas.layout import LAYOUT
from schemas.mp3d_download import DepthCamera, Mp3dDownload, load_camera_parameters
from schemas.mp3d_house import REGION_TYPES, HouseSegmentation, load_house
from schemas.r2r import R2REpisode, load_r2r
from stages.lib.graphlib import Graph
from stages.world.render import Frame, encode_frame
from stages.world.skybox import faces_to_pano, pose_rotation
from stages.world.sources.mp3d_depth import skybox_depth_pano, undistorted_depth_pano
from stages.world.sources.mp3d_objects import label_panorama, object_records
from stages.world.sources.procedural import pose_matrix
from stages.world.views import visible_instances

HEADING0 = np.asarray(pose_matrix((0.0, 0.0, 0.0)), dtype=np.float64).reshape(4, 4)[:3, :3]
NO_IMAGES = ("the mp3d source needs a Matterport3D download with matterport_skybox_images, "
             "house_segmentations and depth (undistorted_depth_images + undistorted_camera_parameters, or the "
             "simulator's _skybox_depth_small.png); without one, `envdream partition CONNECTIVITY_DIR --out DIR` "
             "partitions the real graphs")


def kept_entries(entries: list[ConnectivityEntry], keep: set[str]) -> list[ConnectivityEntry]:
    """The entries of ``keep``, each pose's rotation replaced by the heading-0 camera's
    (translation kept), ``visible`` and ``unobstructed`` cut to the kept viewpoints."""
    index = [i for i, e in enumerate(entries) if e.image_id in keep]
    out = []
    for i in index:
        e = entries[i]
        pose = np.asarray(e.pose, dtype=np.float64).reshape(4, 4).copy()
        pose[:3, :3] = HEADING0
        out.append(e.model_copy(update={"pose": [float(v) for v in pose.reshape(-1)],
                                        "visible": [e.visible[j] for j in index],
                                        "unobstructed": [e.unobstructed[j] for j in index]}))
    return out


def room_records(house: HouseSegmentation) -> list[RoomRecord]:
    """One room per region: its type, bounding box and floor outline (counter-clockwise)."""
    rooms = []
    for r in house.regions:
        x0, y0, _, x1, y1, _ = r.bbox
        # a degenerate box (a junk region of one point) still needs a non-empty one
        x0, x1 = (x0, x1) if x1 > x0 else (x0 - 0.005, x0 + 0.005)
        y0, y1 = (y0, y1) if y1 > y0 else (y0 - 0.005, y0 + 0.005)
        outline = house.region_outline(r.index) or [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        area = sum(ax * by - bx * ay for (ax, ay), (bx, by) in zip(outline, outline[1:] + outline[:1]))
        if area < 0:
            outline = outline[::-1]
        rooms.append(RoomRecord(id=r.index, type=REGION_TYPES[r.label], bbox=[x0, y0, x1, y1],
                                polygon=[[round(x, 4), round(y, 4)] for x, y in outline]))
    return rooms


def door_records(house: HouseSegmentation) -> list[DoorRecord]:
    doors = []
    for p in house.portals:
        (ax, ay, _), (bx, by, _) = p.corner0, p.corner1
        width = math.hypot(bx - ax, by - ay)
        if width > 0:
            doors.append(DoorRecord(id=p.index, rooms=[p.region0, p.region1],
                                    center=[round((ax + bx) / 2, 4), round((ay + by) / 2, 4)], width=round(width, 4),
                                    kind="door" if "door" in p.label.lower() else "opening"))
    return doors


def locate_room(house: HouseSegmentation, position) -> int:
    """The region whose box holds ``position`` (the smallest), else the one whose centre is nearest."""
    x, y, z = position
    holding = [r for r in house.regions
               if r.bbox[0] <= x <= r.bbox[3] and r.bbox[1] <= y <= r.bbox[4] and r.bbox[2] - 0.5 <= z <= r.bbox[5] + 0.5]
    if holding:
        return min(holding, key=lambda r: (r.bbox[3] - r.bbox[0]) * (r.bbox[4] - r.bbox[1])).index
    return min(house.regions, key=lambda r: math.dist(position, r.position)).index


class Mp3dSource:
    """The R2R scans of a Matterport3D download (see the module docstring)."""

    def __init__(self, params):
        self.p = params

    # ------------------------------------------------------------ what runs without images

    def _folder(self, key: str) -> Path:
        value = getattr(self.p, key)
        if not value:
            raise ConfigError(f"world.{key} is not set; {NO_IMAGES}" if key == "mp3d_root" else
                              f"world.{key} is not set (world.source mp3d reads the "
                              f"{'connectivity files' if key == 'connectivity' else 'R2R JSON files'} from it)")
        path = Path(value).expanduser()
        if not path.is_dir():
            raise DataError(path, "-", None, f"world.{key}: no such folder")
        return path

    def r2r_file(self, split: str) -> Path:
        return self._folder("r2r") / f"R2R_{split}.json"

    @cached_property
    def _episodes(self) -> dict[str, dict[str, list[R2REpisode]]]:
        """Split ('train', 'heldout') -> scan -> its R2R episodes, in file order."""
        out: dict[str, dict[str, list[R2REpisode]]] = {}
        splits = [("train", self.p.mp3d_train_split)] + ([("heldout", self.p.mp3d_heldout_split)] if self.p.mp3d_heldout_split else [])
        for ours, theirs in splits:
            path = self.r2r_file(theirs)
            if not path.is_file():
                raise DataError(path, "-", None, f"missing R2R file (world.mp3d_{ours}_split is {theirs!r})")
            by_scan: dict[str, list[R2REpisode]] = {}
            for ep in load_r2r(path):
                by_scan.setdefault(ep.scan, []).append(ep)
            out[ours] = by_scan
        both = sorted(set(out["train"]) & set(out.get("heldout", {})))
        if both:
            raise DataError(self.r2r_file(self.p.mp3d_heldout_split), "-", "scan",
                            f"scans {both[:3]} are in both the train and the held-out split")
        return out

    def scans(self) -> list[tuple[str, str]]:
        """(scan, split): the train split's scans, then the held-out split's, each sorted."""
        rows = [(scan, split) for split in ("train", "heldout") for scan in sorted(self._episodes.get(split, {}))]
        if self.p.scans:
            known = {scan for scan, _ in rows}
            unknown = [s for s in self.p.scans if s not in known]
            if unknown:
                raise ConfigError(f"world.scans: {unknown[:3]} are in neither R2R split "
                                  f"({self.p.mp3d_train_split}, {self.p.mp3d_heldout_split or 'none'})")
            rows = [(scan, split) for scan, split in rows if scan in set(self.p.scans)]
        return rows

    def connectivity_path(self, scan: str) -> Path:
        return self._folder("connectivity") / f"{scan}{SUFFIX}"

    def connectivity(self, scan: str) -> list[ConnectivityEntry]:
        return load_connectivity(self.connectivity_path(scan))[1]

    def seed_episodes(self, scan: str, entries: list[ConnectivityEntry], left_out: set[str] = frozenset()) -> tuple[list[dict], dict]:
        """(R2R records of the house checked against its graph, counts of those dropped).

        A path through a viewpoint left out is dropped, and so is one that is not a shortest
        path: the dataset's paths are shortest paths (DESIGN.md; export and QA check it), and 8 of
        val_unseen's 783 are not on the simulator's current graphs (R2R's train paths all are).
        Any other fault -- a viewpoint not in the graph, a step that is no edge, a wrong
        distance -- stops with the R2R file and path_id.
        """
        from schemas.r2r import path_problem

        split = next(sp for sc, sp in self.scans() if sc == scan)
        path = self.r2r_file(self.p.mp3d_train_split if split == "train" else self.p.mp3d_heldout_split)
        graph = Graph.from_connectivity(entries, file=self.connectivity_path(scan))
        kept, counts = [], {"episodes_dropped": 0, "episodes_not_shortest": 0}
        for ep in self._episodes[split][scan]:
            if left_out.intersection(ep.path):
                counts["episodes_dropped"] += 1
                continue
            problem = path_problem(ep, graph)
            if problem is not None and problem[0] == "path":  # path_problem's field for "not shortest"
                counts["episodes_not_shortest"] += 1
                continue
            if problem is not None:
                raise DataError(path, f"path_id {ep.path_id}", *problem)
            kept.append(ep.model_dump(mode="json", exclude_none=True))
        return kept, counts

    # ------------------------------------------------------------ the stage's interface

    def check(self) -> None:
        """Everything a run needs before its first house: the three folders and the R2R splits."""
        root = self._folder("mp3d_root")
        if not Mp3dDownload(root).scans_dir.is_dir():
            raise DataError(Mp3dDownload(root).scans_dir, "-", None, f"world.mp3d_root has no v1/scans folder; {NO_IMAGES}")
        self._folder("connectivity")
        self.scans()

    def inputs(self, scan: str) -> list[Path]:
        dl = Mp3dDownload(self.p.mp3d_root)
        files = [self.connectivity_path(scan), dl.house_file(scan), dl.camera_parameters(scan),
                 self.r2r_file(self.p.mp3d_train_split)]
        if self.p.mp3d_heldout_split:
            files.append(self.r2r_file(self.p.mp3d_heldout_split))
        return files

    def build(self, ctx: TaskContext, scan: str, split: str) -> dict[str, float]:
        p = self.p
        dl = Mp3dDownload(p.mp3d_root)
        if not dl.scan_dir(scan).is_dir():
            raise DataError(dl.scan_dir(scan), scan, None, f"no such scan folder in the download (world.mp3d_root {p.mp3d_root})")
        entries = self.connectivity(scan)
        house_path = dl.house_file(scan)
        if not house_path.is_file():
            raise DataError(house_path, scan, None, "missing .house file (download house_segmentations)")
        house = load_house(house_path)
        if not house.regions:
            raise DataError(house_path, scan, "regions", "the house has no regions")
        rooms = room_records(house)
        objects, boxes, counts = object_records(house, {r.id for r in rooms}, house_path)

        reader = _ImageReader(dl, scan, p)
        left_out = []
        for e in entries:
            if e.included and (missing := reader.missing(e.image_id)):
                if p.on_missing_viewpoint == "stop":
                    raise DataError(missing, e.image_id, None,
                                    "missing image of an included viewpoint (world.on_missing_viewpoint=skip leaves such viewpoints out)")
                ctx.log.warning("world: %s: leaving out viewpoint %s, missing %s", scan, e.image_id, missing)
                left_out.append(e.image_id)
        keep = {e.image_id for e in entries if e.included and e.image_id not in left_out}
        out_entries = kept_entries(entries, keep)
        if not out_entries:
            raise DataError(self.connectivity_path(scan), scan, "included", "no included viewpoint has its images")
        ctx.write_text(ctx.out.connectivity_path(scan), dump_connectivity(out_entries))

        region_of = house.panorama_regions()
        size = (p.pano_height, p.pano_width)
        viewpoints, guessed, depth_kinds = [], 0, {"skybox": 0, "undistorted": 0}
        for e in entries:
            if e.image_id not in keep:
                continue
            vp, rotation = e.image_id, pose_rotation(e.pose)  # the download's pose: how its faces lie
            rgb = reader.rgb(vp, rotation, size)
            kind, depth = reader.depth(vp, rotation, e.position, size)
            depth_kinds[kind] += 1
            sem, inst = label_panorama(depth, e.position, boxes)
            for suffix, data in encode_frame(Frame(rgb, depth, sem, inst), p.jpeg_quality).items():
                ctx.write_bytes(ctx.out.panos_dir(scan) / f"{vp}.{suffix}", data)
            room = region_of.get(vp, -1)
            if room < 0:
                room, guessed = locate_room(house, e.position), guessed + 1
            viewpoints.append(ViewpointRecord(id=vp, room=room, doorway=-1, position=[round(v, 4) for v in e.position],
                                              views=visible_instances(inst, tuple(p.view_size))))
        heights = [r.height for r in house.regions if r.height > 0]
        record = HouseFile(scan=scan, split=split, source="mp3d", seed=ctx.seed,
                           ceiling_height=float(np.median(heights)) if heights else 2.5,
                           camera_height=float(np.median([e.height for e in out_entries])),
                           rooms=rooms, doors=door_records(house), objects=objects, viewpoints=viewpoints,
                           pano=PanoInfo(width=p.pano_width, height=p.pano_height, convention=EQUIRECT_CONVENTION))
        ctx.write_text(ctx.out.house_path(scan), record.check(LAYOUT.house_path(scan)).dumps())

        episodes, dropped = self.seed_episodes(scan, out_entries, set(left_out))
        if dropped["episodes_not_shortest"]:
            ctx.log.warning("world: %s: %d R2R paths are not shortest paths of the graph; left out",
                            scan, dropped["episodes_not_shortest"])
        ctx.write_json(ctx.out.source_episodes_path(scan), episodes)
        graph = Graph.from_connectivity(out_entries)
        return {"houses": 1, "rooms": len(rooms), "objects": len(objects), "viewpoints": len(viewpoints),
                "edges": graph.num_edges, "edge_length_sum": float(sum(w for _, _, w in graph.edges())),
                "episodes": len(episodes), "instructions": sum(len(e["instructions"]) for e in episodes),
                "viewpoints_skipped": len(left_out), "viewpoints_not_included": sum(not e.included for e in entries),
                **dropped, "viewpoints_room_guessed": guessed,
                "depth_from_skybox": depth_kinds["skybox"], "depth_from_undistorted": depth_kinds["undistorted"],
                **counts}


class _ImageReader:
    """The skybox and depth images of one scan, with the errors that name a bad file."""

    def __init__(self, dl: Mp3dDownload, scan: str, params):
        self.dl, self.scan, self.p = dl, scan, params

    @cached_property
    def cameras(self) -> dict[str, list[DepthCamera]]:
        conf = self.dl.camera_parameters(self.scan)
        return load_camera_parameters(conf) if conf.is_file() else {}

    def _depth_source(self, vp: str) -> tuple[str, Path | None]:
        """("skybox" | "undistorted", None) or ("", the first missing file)."""
        skybox = self.dl.skybox_depth(self.scan, vp)
        if self.p.mp3d_depth != "undistorted" and skybox.is_file():
            return "skybox", None
        if self.p.mp3d_depth == "skybox":
            return "", skybox
        conf = self.dl.camera_parameters(self.scan)
        if not conf.is_file():
            return "", conf if self.p.mp3d_depth == "undistorted" else skybox
        cams = self.cameras.get(vp)
        if not cams:
            return "", self.dl.depth_dir(self.scan) / f"{vp}_d*.png"
        for cam in cams:
            if not (self.dl.depth_dir(self.scan) / cam.depth_file).is_file():
                return "", self.dl.depth_dir(self.scan) / cam.depth_file
        return "undistorted", None

    def missing(self, vp: str) -> Path | None:
        """The first missing file of a viewpoint (a face or its depth), or None."""
        for path in self.dl.skybox_faces(self.scan, vp):
            if not path.is_file():
                return path
        return self._depth_source(vp)[1]

    def rgb(self, vp: str, rotation: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        n = self.p.mp3d_face_size
        # area-filtered to the panorama's resolution at the face centres (a face spans pi/2 in
        # 2/n-radian pixels there, a panorama pixel is 2 pi / width), so the remap cannot alias
        target = min(n, math.ceil(size[1] / math.pi))
        faces = []
        for path in self.dl.skybox_faces(self.scan, vp):
            bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if bgr is None:
                raise DataError(path, vp, None, "unreadable JPEG")
            if bgr.shape[:2] != (n, n):
                raise DataError(path, vp, None, f"skybox face is {bgr.shape[1]}x{bgr.shape[0]}, expected {n}x{n} (world.mp3d_face_size)")
            if target != n:
                bgr = cv2.resize(bgr, (target, target), interpolation=cv2.INTER_AREA)
            faces.append(bgr[:, :, ::-1])
        return faces_to_pano(np.ascontiguousarray(np.stack(faces)), rotation, size)

    def depth(self, vp: str, rotation: np.ndarray, position, size: tuple[int, int]) -> tuple[str, np.ndarray]:
        kind, _ = self._depth_source(vp)
        if kind == "skybox":
            return kind, skybox_depth_pano(self.dl.skybox_depth(self.scan, vp), rotation, size)
        return kind, undistorted_depth_pano(self.cameras[vp], self.dl.depth_dir(self.scan), position, size)
