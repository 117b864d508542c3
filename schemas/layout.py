"""``Dataset(root)``: every path of the dataset layout and its typed reader, in one place.

A stage reads earlier stages' outputs through ``Dataset(ctx.root)`` and names its own outputs
with the same object rooted at its staging folder (``Dataset(ctx.staging)``), so the layout is
written down once (docs/design.md lists it). Readers validate through the schemas: a bad file
stops with a ``DataError`` naming the file, record and field.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

from schemas.connectivity import SUFFIX, ConnectivityEntry, dataset_scans, load_connectivity
from schemas.errors import DataError, read_json
from schemas.house import HouseFile
from schemas.r2r import R2REpisode, load_r2r
from schemas.rooms import RoomsFile, load_rooms

if TYPE_CHECKING:
    from stages.lib.graphlib import Graph

PanoKind = Literal["rgb", "depth", "sem", "inst"]
_SPLITS: dict[tuple, str] = {}
"""House file (path and stat) -> its split, remembered per process: the dream stage lists the
train houses once per task, and parsing 340 house files 270 times took 2.5 minutes of planning."""
PANO_SUFFIX = {"rgb": ".rgb.jpg", "depth": ".depth.png", "sem": ".sem.png", "inst": ".inst.png"}
Split = Literal["train", "heldout", "generated"]


class Dataset:
    """One envdream dataset directory (or a task's staging folder laid out the same way)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r})"

    # ------------------------------------------------------------------ paths

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    @property
    def connectivity_dir(self) -> Path:
        return self.root / "connectivity"

    def connectivity_path(self, scan: str) -> Path:
        return self.connectivity_dir / f"{scan}{SUFFIX}"

    @property
    def scans_txt(self) -> Path:
        return self.connectivity_dir / "scans.txt"

    def pano_path(self, scan: str, vp: str, kind: PanoKind = "rgb") -> Path:
        return self.root / "panos" / scan / f"{vp}{PANO_SUFFIX[kind]}"

    def house_path(self, scan: str) -> Path:
        return self.root / "houses" / f"{scan}.json"

    def rooms_path(self, scan: str) -> Path:
        return self.root / "rooms" / f"{scan}.json"

    def mesh_path(self, scan: str) -> Path:
        return self.root / "meshes" / f"{scan}.glb"

    @property
    def annotations_dir(self) -> Path:
        return self.root / "annotations"

    def r2r_path(self, split: str) -> Path:
        """``annotations/R2R_<split>.json`` (split: source, train, heldout, generated, ...)."""
        return self.annotations_dir / f"R2R_{split}.json"

    @property
    def candidates_path(self) -> Path:
        return self.annotations_dir / "scanvp_candview_relangles.json"

    def features_path(self, encoder: str, ext: Literal["hdf5", "tsv"] = "hdf5") -> Path:
        return self.root / "features" / f"{encoder}.{ext}"

    def scene_path(self, scan: str) -> Path:
        return self.root / "scenes" / f"{scan}.usdc"

    def checkpoint_path(self, name: str) -> Path:
        """``checkpoints/<name>.pt`` (clip, speaker, dreamer)."""
        return self.root / "checkpoints" / f"{name}.pt"

    @property
    def qa_dir(self) -> Path:
        return self.root / "qa"

    # ------------------------------------------------------------------ listings

    def scans(self) -> list[str]:
        """Every scan with a connectivity file, source and generated alike, sorted (not the
        export's probe graph, schemas.connectivity.PROBE_SCAN)."""
        return dataset_scans(self.connectivity_dir)

    def split_of(self, scan: str) -> str:
        """The split ``houses/<scan>.json`` gives its house (read without the whole schema, so
        listing 300 houses stays cheap; ``house()`` validates everything)."""
        return self._read_split(scan)

    def houses(self, splits: "list[str] | tuple[str, ...] | None" = None) -> list[str]:
        """Scan ids of ``houses/*.json`` (whose split is in ``splits``, when given), sorted."""
        found = self._splits()
        return sorted(s for s, sp in found.items() if splits is None or sp in set(splits))

    def _splits(self) -> dict[str, str]:
        return {p.stem: self._read_split(p.stem) for p in sorted((self.root / "houses").glob("*.json"))}

    def _read_split(self, scan: str) -> str:
        path = self.house_path(scan)
        try:
            st = path.stat()
        except FileNotFoundError:
            st = None  # read_json names the missing file
        key = (str(path), st.st_ino, st.st_size, st.st_mtime_ns) if st is not None else None
        if key in _SPLITS:
            return _SPLITS[key]
        rec = read_json(path)
        split = rec.get("split") if isinstance(rec, dict) else None
        if not isinstance(split, str) or not split:
            raise DataError(path, scan, "split", "missing or not a string")
        if key is not None:
            _SPLITS[key] = split
        return split

    # ------------------------------------------------------------------ typed readers

    def connectivity(self, scan: str) -> list[ConnectivityEntry]:
        """Validated entries of ``connectivity/<scan>_connectivity.json``."""
        return load_connectivity(self.connectivity_path(scan))[1]

    def included_viewpoints(self, scan: str) -> list[str]:
        return [e.image_id for e in self.connectivity(scan) if e.included]

    def graph(self, scan: str) -> "Graph":
        """The navigation graph of a house (edges where unobstructed and both ends included)."""
        from stages.lib.graphlib import Graph  # schemas stay importable without the stages

        path = self.connectivity_path(scan)
        return Graph.from_connectivity(load_connectivity(path)[1], file=path)

    def house(self, scan: str) -> HouseFile:
        return HouseFile.load(self.house_path(scan))

    def rooms(self, scan: str) -> RoomsFile:
        return load_rooms(self.rooms_path(scan))

    def episodes(self, split: str) -> list[R2REpisode]:
        return load_r2r(self.r2r_path(split))

