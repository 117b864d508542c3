"""MCAP shards of instruction-trajectory episodes, readable by any MCAP reader.

Three channels, JSON-encoded, their JSON Schemas in ``schemas/mcap/``:
  /episode     envdream.Episode: the instruction, the path, scan and path ids
  /trajectory  envdream.TrajectoryStep: each viewpoint of the path with its pose and heading
  /camera      foxglove.CompressedImage: the JPEG view the agent sees at that step
An episode owns one second of log time (episode ``e`` starts at ``e`` s) and step ``s`` is at
``(s + 1)`` ms into it, so a reader can regroup messages from their times alone, and the
files play back in order in Foxglove. Files are chunked, zstd-compressed, indexed and carry a
summary section (the mcap writer's defaults, spelled out here so that they cannot drift).
"""
from __future__ import annotations

import base64
import io
import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SCHEMA_DIR = Path(__file__).resolve().parents[2] / "schemas" / "mcap"
EPISODE_TOPIC, STEP_TOPIC, CAMERA_TOPIC = "/episode", "/trajectory", "/camera"
CHANNELS = (
    (EPISODE_TOPIC, "envdream.Episode"),
    (STEP_TOPIC, "envdream.TrajectoryStep"),
    (CAMERA_TOPIC, "foxglove.CompressedImage"),
)
EPISODE_NS = 1_000_000_000
STEP_NS = 1_000_000
MAX_STEPS = EPISODE_NS // STEP_NS - 1


def schema_bytes(name: str) -> bytes:
    return (SCHEMA_DIR / f"{name}.json").read_bytes()


@dataclass
class Step:
    viewpoint: str
    pose: list[float]
    heading: float
    elevation: float
    view_index: int
    jpeg: bytes


@dataclass
class Episode:
    episode: int
    split: str
    scan: str
    path_id: int
    instruction_index: int
    instruction: str
    path: list[str]
    heading: float
    distance: float
    steps: list[Step] = field(default_factory=list)

    def header(self) -> dict:
        return {"episode": self.episode, "split": self.split, "scan": self.scan, "path_id": self.path_id,
                "instruction_index": self.instruction_index, "instruction": self.instruction,
                "path": self.path, "heading": self.heading, "distance": self.distance, "steps": len(self.steps)}


def _dumps(obj: dict) -> bytes:
    return json.dumps(obj, separators=(",", ":"), ensure_ascii=False).encode("utf-8")


def write_shard(path: Path, episodes: Iterable[Episode], chunk_size: int = 4 << 20) -> int:
    """Write ``episodes`` to an MCAP file at ``path``; returns how many."""
    from mcap.writer import CompressionType, IndexType, Writer

    n = 0
    with open(path, "wb") as f:
        writer = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                        use_chunking=True, use_statistics=True, use_summary_offsets=True)
        writer.start(profile="", library="envdream")
        channel = {}
        for topic, schema in CHANNELS:
            sid = writer.register_schema(name=schema, encoding="jsonschema", data=schema_bytes(schema))
            channel[topic] = writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        for ep in episodes:
            if not 1 <= len(ep.steps) <= MAX_STEPS:
                raise ValueError(f"episode {ep.episode} has {len(ep.steps)} steps (1..{MAX_STEPS})")
            t0 = ep.episode * EPISODE_NS
            writer.add_message(channel[EPISODE_TOPIC], log_time=t0, publish_time=t0, data=_dumps(ep.header()),
                               sequence=ep.episode)
            for s, step in enumerate(ep.steps):
                t = t0 + (s + 1) * STEP_NS
                writer.add_message(channel[STEP_TOPIC], log_time=t, publish_time=t, sequence=ep.episode, data=_dumps({
                    "episode": ep.episode, "step": s, "scan": ep.scan, "viewpoint": step.viewpoint,
                    "pose": step.pose, "heading": step.heading, "elevation": step.elevation,
                    "view_index": step.view_index}))
                writer.add_message(channel[CAMERA_TOPIC], log_time=t, publish_time=t, sequence=ep.episode, data=_dumps({
                    "timestamp": {"sec": t // EPISODE_NS, "nsec": t % EPISODE_NS},
                    "frame_id": f"{ep.scan}/{step.viewpoint}",
                    "data": base64.b64encode(step.jpeg).decode("ascii"), "format": "jpeg"}))
            n += 1
        writer.finish()
    return n


def read_shard(path: Path, decode_images: bool = False) -> Iterator[dict]:
    """Episodes of an MCAP shard through the indexed reader, in log-time order.

    Each is the /episode record plus ``steps`` (the /trajectory records) and ``images`` (JPEG
    bytes, or (h, w, 3) uint8 arrays with ``decode_images``), one per step.
    """
    from mcap.reader import make_reader

    current: dict | None = None
    with open(path, "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages(log_time_order=True):
            key, offset = divmod(msg.log_time, EPISODE_NS)
            obj = json.loads(msg.data)
            if channel.topic == EPISODE_TOPIC:
                if current is not None:
                    yield _complete(current, path)
                current = {**obj, "steps": [None] * obj["steps"], "images": [None] * obj["steps"]}
                continue
            if current is None or current["episode"] != key:
                raise ValueError(f"{path}: a {channel.topic} message at {msg.log_time} ns has no /episode before it")
            s = offset // STEP_NS - 1
            if channel.topic == STEP_TOPIC:
                current["steps"][s] = obj
            elif channel.topic == CAMERA_TOPIC:
                jpeg = base64.b64decode(obj["data"])
                current["images"][s] = decode_jpeg(jpeg) if decode_images else jpeg
    if current is not None:
        yield _complete(current, path)


def read_headers(path: Path) -> Iterator[dict]:
    """The /episode records of a shard alone, in log-time order: what a trainer that reads its
    own features needs. It skips parsing the steps and the camera's base64 JPEGs, which are
    nearly all of a full read."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=[EPISODE_TOPIC], log_time_order=True):
            yield json.loads(msg.data)


def _complete(ep: dict, path: Path) -> dict:
    for what in ("steps", "images"):
        if any(x is None for x in ep[what]):
            raise ValueError(f"{path}: episode {ep['episode']} is missing some of its {what}")
    return ep


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="JPEG", quality=quality, optimize=False)
    return buf.getvalue()


def decode_jpeg(data: bytes) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"))


def shard_name(k: int) -> str:
    from schemas.layout import LAYOUT

    return str(LAYOUT.shard_path(k))


class EpisodeBuilder:
    """Turns R2R records into MCAP episodes: poses from connectivity, views from the panoramas.

    At each step the agent faces the next viewpoint and sees the discrete view that best shows
    it (the candidate file's view); at the goal it keeps its last heading. A house's graph and
    panoramas are kept while consecutive episodes stay in the same house (the episode order
    groups them), and each (viewpoint, view) is sampled and JPEG-encoded once.
    """

    def __init__(self, root: Path, view_width: int, jpeg_quality: int, device: str = "cpu"):
        self.root = Path(root)
        self.size = (view_width * 3 // 4, view_width)
        self.quality = jpeg_quality
        self.device = device
        self.scan: str | None = None
        self.encoded = 0

    def _enter(self, scan: str) -> None:
        from schemas.layout import Dataset
        from stages.export.trainer_files import candidates
        from stages.lib.graphlib import Graph

        ds = Dataset(self.root)
        entries = ds.connectivity(scan)
        self.scan = scan
        self.graph = Graph.from_connectivity(entries, file=ds.connectivity_path(scan))
        self.poses = {e.image_id: [float(x) for x in e.pose] for e in entries}
        self.cands = candidates(self.graph)
        self.panos: dict[str, np.ndarray] = {}  # viewpoint -> its panorama, (H, W, 3) uint8
        self.jpegs: dict[tuple[str, int], bytes] = {}

    def _view(self, vp: str, ix: int) -> bytes:
        key = (vp, ix)
        if key not in self.jpegs:
            self.jpegs[key] = encode_jpeg(self._render(vp, ix), self.quality)
            self.encoded += 1
        return self.jpegs[key]

    def _render(self, vp: str, ix: int) -> np.ndarray:
        """(h, w, 3) uint8: view ``ix`` of one panorama. Paths show about 3 of a viewpoint's 36
        views, so each is sampled on its own when first needed."""
        import torch

        from schemas.layout import Dataset
        from stages.features.stage import read_pano
        from stages.world.views import pano_to_views

        if vp not in self.panos:  # kept as uint8: a float copy of every panorama of a big house is GBs
            self.panos[vp] = read_pano(Dataset(self.root).pano_path(self.scan, vp))
        with torch.inference_mode():
            x = torch.from_numpy(self.panos[vp]).to(self.device).permute(2, 0, 1)[None].float().div_(255)
            view = pano_to_views(x, self.size, views=[ix])[0, 0]
            return view.mul(255).round_().clamp_(0, 255).to(torch.uint8).permute(1, 2, 0).cpu().numpy()

    def build(self, index: int, split: str, ep, instruction_index: int, source: str = "annotations") -> Episode:
        from schemas.errors import DataError
        from schemas.r2r import path_problem
        from schemas.views import VIEW_ELEVATION, VIEW_HEADING, view_index, wrap_2pi

        if ep.scan != self.scan:
            self._enter(ep.scan)
        problem = path_problem(ep, self.graph)
        if problem is not None:
            raise DataError(source, f"path_id {ep.path_id}", *problem)
        headings, elevations = VIEW_HEADING, VIEW_ELEVATION
        heading = float(ep.heading)
        steps = []
        for s, vp in enumerate(ep.path):
            if s + 1 < len(ep.path):
                ix, _, rel_h, _ = self.cands[vp][ep.path[s + 1]]
                ix = int(ix)
                heading = float(wrap_2pi(headings[ix] + rel_h))
            else:
                ix = int(view_index(heading))  # level, ahead
            steps.append(Step(vp, self.poses[vp], heading, float(elevations[ix]), ix, self._view(vp, ix)))
        return Episode(index, split, ep.scan, ep.path_id, instruction_index, ep.instructions[instruction_index],
                       list(ep.path), float(ep.heading), float(ep.distance if ep.distance is not None else 0.0), steps)
