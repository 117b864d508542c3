"""``Dataset(root)``: every path of the dataset layout and its typed reader, in one place.

A stage reads earlier stages' outputs through ``Dataset(ctx.root)`` and names its own outputs
with the same object rooted at its staging folder (``Dataset(ctx.staging)``), so the layout is
written down once (docs/design.md lists it). Readers validate through the schemas: a bad file
stops with a ``DataError`` naming the file, record and field.
"""
from __future__ import annotations

from pathlib import Path
from typing import Literal

from schemas.connectivity import SUFFIX, ConnectivityEntry, dataset_scans, load_connectivity
from schemas.errors import DataError, read_json
from schemas.house import HouseFile
from schemas.r2r import R2REpisode, load_r2r
from schemas.rooms import RoomsFile, load_rooms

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
        return self.panos_dir(scan) / f"{vp}{PANO_SUFFIX[kind]}"

    def house_path(self, scan: str) -> Path:
        return self.houses_dir / f"{scan}.json"

    @property
    def rooms_dir(self) -> Path:
        """``rooms/`` (the partition stage's rooms of each house)."""
        return self.root / "rooms"

    def rooms_path(self, scan: str) -> Path:
        return self.rooms_dir / f"{scan}.json"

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

    def scene_textures_dir(self, scan: str) -> Path:
        """``scenes/textures/<scan>/`` (the textures a house's USD scene refers to)."""
        return self.scene_path(scan).parent / "textures" / scan

    def checkpoint_path(self, name: str) -> Path:
        """``checkpoints/<name>.pt`` (clip, speaker, dreamer)."""
        return self.root / "checkpoints" / f"{name}.pt"

    @property
    def qa_dir(self) -> Path:
        return self.root / "qa"

    @property
    def partition_purity_path(self) -> Path:
        """``partition_purity.json``: ``envdream partition --regions``'s purity of each house."""
        return self.root / "partition_purity.json"

    @property
    def houses_dir(self) -> Path:
        """``houses/`` (one ``<scan>.json`` per house)."""
        return self.root / "houses"

    def panos_dir(self, scan: str) -> Path:
        """``panos/<scan>/`` (the panoramas of one house)."""
        return self.root / "panos" / scan

    @property
    def source_r2r_path(self) -> Path:
        """``annotations/R2R_source.json``: the world's episodes of every source house."""
        return self.r2r_path("source")

    @property
    def generated_r2r_path(self) -> Path:
        """``annotations/R2R_generated.json``: the caption stage's merged episodes."""
        return self.r2r_path("generated")

    def r2r_enc_path(self, split: str) -> Path:
        """``annotations/R2R_<split>_enc.json`` (a split's episodes with BERT token ids, for the trainers)."""
        return self.annotations_dir / f"R2R_{split}_enc.json"

    def vocab_path(self, name: str) -> Path:
        """``annotations/<name>_vocab.txt`` (train, trainval: EnvDrop's vocabularies)."""
        return self.annotations_dir / f"{name}_vocab.txt"

    def source_episodes_path(self, scan: str) -> Path:
        """``annotations/source/<scan>.json``: one source house's episodes, before the world merges them."""
        return self.annotations_dir / "source" / f"{scan}.json"

    @property
    def generated_dir(self) -> Path:
        """``annotations/generated/`` (the caption stage's episodes per house)."""
        return self.annotations_dir / "generated"

    def generated_episodes_path(self, scan: str) -> Path:
        """``annotations/generated/<scan>.json``: the captioned episodes of one house."""
        return self.generated_dir / f"{scan}.json"

    def trajectories_path(self, scan: str) -> Path:
        """``trajectories/<scan>.json``: the sampled paths of one house."""
        return self.root / "trajectories" / f"{scan}.json"

    @property
    def shards_dir(self) -> Path:
        """``shards/`` (the MCAP episode shards and their index)."""
        return self.root / "shards"

    @property
    def shard_index_path(self) -> Path:
        """``shards/index.json``."""
        return self.shards_dir / "index.json"

    def shard_path(self, k: int) -> Path:
        """``shards/episodes-<k, 5 digits>.mcap``."""
        return self.shards_dir / f"episodes-{k:05d}.mcap"

    def feature_shard_paths(self, encoder: str, scan: str) -> tuple[Path, Path]:
        """``features/<encoder>/<scan>.npy`` and ``.json``: one house's features and their rows."""
        folder = self.root / "features" / encoder
        return folder / f"{scan}.npy", folder / f"{scan}.json"

    def features_meta_path(self, encoder: str) -> Path:
        """``features/<encoder>.json`` (what the merged feature files hold)."""
        return self.root / "features" / f"{encoder}.json"

    @property
    def views_dir(self) -> Path:
        """``features/views/`` (the views stage's per-view depth and instance statistics)."""
        return self.root / "features" / "views"

    def view_table_path(self, scan: str) -> Path:
        """``features/views/<scan>.npz``: one house's per-view statistics."""
        return self.views_dir / f"{scan}.npz"

    @property
    def flywheel_scores_path(self) -> Path:
        """``annotations/flywheel_scores.json`` (the filter stage's score of every generated episode)."""
        return self.annotations_dir / "flywheel_scores.json"

    @property
    def checkpoints_dir(self) -> Path:
        return self.root / "checkpoints"

    def curve_path(self, name: str) -> Path:
        """``checkpoints/<name>_loss.png`` (a trainer's loss curve)."""
        return self.checkpoints_dir / f"{name}_loss.png"

    def train_metrics_path(self, name: str) -> Path:
        """``checkpoints/<name>_metrics.json`` (a trainer's held-out metrics)."""
        return self.checkpoints_dir / f"{name}_metrics.json"

    @property
    def dreamer_figures_dir(self) -> Path:
        """``checkpoints/dreamer/`` (the dreamer's image grids, curves and history)."""
        return self.checkpoints_dir / "dreamer"

    @property
    def dreamer_history_path(self) -> Path:
        """``checkpoints/dreamer/history.json`` (the dreamer's training summary)."""
        return self.dreamer_figures_dir / "history.json"

    @property
    def dreamer_at_ablation_path(self) -> Path:
        """``checkpoints/dreamer/full_at_ablation.pt``: the full dreamer at the ablation's step count."""
        return self.dreamer_figures_dir / "full_at_ablation.pt"

    @property
    def qa_report_path(self) -> Path:
        return self.qa_dir / "report.html"

    @property
    def qa_metrics_path(self) -> Path:
        return self.qa_dir / "metrics.json"

    def qa_figure_path(self, name: str) -> Path:
        """``qa/<name>.png``."""
        return self.qa_dir / f"{name}.png"

    @property
    def sim_dir(self) -> Path:
        """``sim/``: the folder a user passes to Matterport3DSimulator's setDatasetPath."""
        return self.root / "sim"

    @property
    def validate_dir(self) -> Path:
        """``validate/`` (the validate stage's runs, metrics and curves)."""
        return self.root / "validate"

    def validate_run_path(self, task: str) -> Path:
        """``validate/runs/<task>.json`` (one agent, condition and seed)."""
        return self.validate_dir / "runs" / f"{task}.json"

    @property
    def validate_metrics_path(self) -> Path:
        return self.validate_dir / "metrics.json"

    @property
    def validate_curves_path(self) -> Path:
        return self.validate_dir / "learning_curves.png"

    @property
    def state_dir(self) -> Path:
        """``.state/`` (the runner's markers, staging, logs and scratch)."""
        return self.root / ".state"

    @property
    def lock_path(self) -> Path:
        """``.state/lock``: who runs on the dataset now (pipeline/lock.py)."""
        return self.state_dir / "lock"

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
        return {p.stem: self._read_split(p.stem) for p in sorted(self.houses_dir.glob("*.json"))}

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

    # A house's navigation graph is stages.lib.graphlib.dataset_graph(ds, scan): schemas import no stages.

    def house(self, scan: str) -> HouseFile:
        return HouseFile.load(self.house_path(scan))

    def rooms(self, scan: str) -> RoomsFile:
        return load_rooms(self.rooms_path(scan))

    def episodes(self, split: str) -> list[R2REpisode]:
        return load_r2r(self.r2r_path(split))



LAYOUT = Dataset("")
"""The layout relative to a dataset root (``LAYOUT.checkpoint_path("clip")`` is
``checkpoints/clip.pt``): for config defaults and names a stage keeps relative."""
