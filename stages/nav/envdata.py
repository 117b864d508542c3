"""What the navigation environment knows of a set of houses, loaded once and shared by all runs.

``EnvData`` holds, per global viewpoint index (``stages.nav.graphs``):

* the 36 view features of ``features/<encoder>.hdf5`` (optional: real Matterport3D graphs
  have none here, and scoring or a random walk needs none);
* the candidates of ``annotations/scanvp_candview_relangles.json``, padded to the largest
  degree: neighbour, view index, and the neighbour's absolute heading and elevation (view
  centre + the file's relative angles); computed with the export's own function when the
  file is absent;
* the low-level moves: ``forward[g, view]`` / ``backward[g, view]``, the neighbour a FORWARD
  (BACKWARD) from view ``view`` reaches, or -1 (MatterSim's rule, below);
* optional per-view depth statistics and object detections (``stages.nav.viewstats``).

MatterSim's ``populateNavigable`` (Matterport3DSimulator ``src/lib/MatterSim.cpp`` @589d091b):
a neighbour is navigable when the angle between the camera heading and the direction to it,
both projected on the floor plane, has cos >= cos(vfov * width / height / 2) (40 deg for the
VFOV 60 deg, 640x480 camera); they are sorted by sqrt(rel_heading^2 + rel_elevation^2), with
rel_elevation measured from the camera's elevation, and FORWARD takes the first
(``navigableLocations[1]``; index 0 is the current viewpoint). BACKWARD (seed 000's fifth
action) is the same rule for the camera turned by 180 deg, heading kept.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from schemas.errors import DataError, read_json
from schemas.layout import Dataset
# VIEW_HEADING is the np.radians form (bit for bit as the export's candidate file: a neighbour
# exactly between two views, common on grid-aligned houses, must fall into the same view).
from schemas.views import N_VIEWS, VIEW_ELEVATION, VIEW_HEADING, wrap
from stages.nav.graphs import NavGraphs

HALF_HFOV = math.radians(60.0) * 640 / 480 / 2
"""MatterSim's half horizontal field of view, vfov * width / height / 2 = 40 deg."""


def load_features(path: Path, graphs: NavGraphs) -> np.ndarray:
    """(N * 36 + 1, D) features of every global viewpoint's views, in the file's dtype, with a
    zero row at the end (the STOP candidate's and padding's feature: see ``EnvData``)."""
    import h5py

    if not path.exists():
        raise DataError(path, "-", None, "no features file (run the features stage)")
    scans = np.asarray(graphs.scans)[graphs.node_scan]
    with h5py.File(path, "r") as h5:
        out = None
        for g, (scan, vp) in enumerate(zip(scans, graphs.vp_ids)):
            key = f"{scan}_{vp}"
            if key not in h5:
                raise DataError(path, key, None, "no features for this viewpoint")
            arr = h5[key][()]
            if out is None:
                out = np.zeros((graphs.num_nodes * N_VIEWS + 1, arr.shape[-1]), dtype=arr.dtype)
            if arr.shape != (N_VIEWS, out.shape[1]):
                raise DataError(path, key, "shape", f"{arr.shape}, expected ({N_VIEWS}, {out.shape[1]})")
            out[g * N_VIEWS:(g + 1) * N_VIEWS] = arr
    return out if out is not None else np.zeros((1, 0), dtype=np.float32)


class EnvData:
    """Static tables of the houses an environment navigates (see the module docstring)."""

    def __init__(self, graphs: NavGraphs, candidates: Mapping[str, Mapping[str, list]] | None = None,
                 features: np.ndarray | None = None, depth: np.ndarray | None = None,
                 objects: dict[str, np.ndarray] | None = None, candidates_file: str | Path = "<candidates>"):
        self.graphs = graphs
        n = graphs.num_nodes
        # Features live as (N * 36 + 1, D) rows, the last one zero, so that a candidate table of
        # row numbers gathers STOP and padding slots as zeros in one indexing operation.
        self.feature_rows: np.ndarray | None = None
        self.features: np.ndarray | None = None
        if features is not None:
            if features.ndim == 3:
                if len(features) != n or features.shape[1] != N_VIEWS:
                    raise ValueError(f"features of shape {features.shape}, expected ({n}, {N_VIEWS}, D)")
                rows = np.zeros((n * N_VIEWS + 1, features.shape[-1]), dtype=features.dtype)
                rows[:-1] = features.reshape(n * N_VIEWS, -1)
                features = rows
            if len(features) != n * N_VIEWS + 1:
                raise ValueError(f"{len(features)} feature rows, expected {n * N_VIEWS + 1}")
            self.feature_rows = features
            self.features = features[:-1].reshape(n, N_VIEWS, -1)
        self.depth = depth
        self.objects = objects
        self._build_candidates(candidates, candidates_file)
        self._build_slots()
        self._build_moves()

    @classmethod
    def from_dataset(cls, dataset: Dataset, scans: Iterable[str] | None = None, encoder: str | None = "clip",
                     views: "object | None" = None) -> "EnvData":
        """Tables for ``scans`` of ``dataset``; ``encoder=None`` loads no features; ``views`` is a
        ``stages.nav.viewstats.ViewTables`` (depth and objects) covering those scans."""
        graphs = NavGraphs.from_dataset(dataset, scans)
        cand_path = dataset.candidates_path
        candidates = read_json(cand_path) if cand_path.exists() else None
        if candidates is not None and not isinstance(candidates, dict):
            raise DataError(cand_path, "-", None, "expected an object {<scan>_<vp>: {neighbour: [...]}}")
        features = load_features(dataset.features_path(encoder), graphs) if encoder else None
        depth = objects = None
        if views is not None:
            depth, objects = views.aligned(graphs)
        return cls(graphs, candidates, features, depth, objects, candidates_file=cand_path)

    # -- candidates ----------------------------------------------------------------------------

    def _build_candidates(self, candidates, file) -> None:
        g = self.graphs
        deg = g.degree()
        kmax = int(deg.max(initial=0))
        n = g.num_nodes
        self.kmax = kmax
        self.cand_count = deg.astype(np.int64)
        self.cand_node = np.full((n, kmax), -1, dtype=np.int64)
        self.cand_view = np.zeros((n, kmax), dtype=np.int64)
        self.cand_heading = np.zeros((n, kmax))
        self.cand_elevation = np.zeros((n, kmax))
        if candidates is None:
            candidates = candidate_views(g)
        scans = np.asarray(g.scans)[g.node_scan]
        for node in range(n):
            key = f"{scans[node]}_{g.vp_ids[node]}"
            entry = candidates.get(key)
            nbrs = g.neighbors(node)
            if entry is None:
                if len(nbrs):
                    raise DataError(file, key, None, "no candidates for this viewpoint")
                continue
            names = {g.vp_ids[m]: m for m in nbrs}
            if set(entry) != set(names):
                extra = sorted(set(entry) ^ set(names))[0]
                raise DataError(file, key, extra, "candidates differ from the navigation graph's neighbours")
            rows = []
            for vp, val in entry.items():
                if not (isinstance(val, list) and len(val) == 4):
                    raise DataError(file, key, vp, "expected [view_index, angular_distance, rel_heading, rel_elevation]")
                view = int(val[0])
                if not 0 <= view < N_VIEWS:
                    raise DataError(file, key, vp, f"view index {view} out of range")
                rows.append((view, float(val[1]), names[vp], float(val[2]), float(val[3])))
            rows.sort()  # by view index, then angular distance: EnvDrop's order of discovery
            for k, (view, _, m, rh, re) in enumerate(rows):
                self.cand_node[node, k] = m
                self.cand_view[node, k] = view
                self.cand_heading[node, k] = VIEW_HEADING[view] + rh
                self.cand_elevation[node, k] = VIEW_ELEVATION[view] + re

    def _build_slots(self) -> None:
        """Per viewpoint, the panoramic action slots: 0 = STOP, 1..K the candidates, padded."""
        n, kmax = self.cand_node.shape
        valid = self.cand_node >= 0
        pad = lambda x, fill: np.concatenate([np.full((n, 1), fill, dtype=x.dtype), x], axis=1)  # noqa: E731
        self.slot_valid = pad(valid, False)                      # a real candidate
        self.slot_mask = pad(valid, True)                        # STOP or a candidate
        self.slot_node = pad(self.cand_node, -1)
        self.slot_view = pad(np.where(valid, self.cand_view, 0), 0)
        self.slot_heading = pad(self.cand_heading, 0.0)
        self.slot_elevation = pad(self.cand_elevation, 0.0)
        zero_row = n * N_VIEWS
        self.slot_row = np.where(self.slot_valid, np.arange(n)[:, None] * N_VIEWS + self.slot_view, zero_row)

    # -- low-level moves -----------------------------------------------------------------------

    def _build_moves(self) -> None:
        g = self.graphs
        n, kmax = self.cand_node.shape
        self.forward = np.full((n, N_VIEWS), -1, dtype=np.int64)
        self.backward = np.full((n, N_VIEWS), -1, dtype=np.int64)
        if kmax == 0 or n == 0:
            return
        valid = self.cand_node >= 0
        nbr = np.where(valid, self.cand_node, 0)
        d = g.positions[nbr] - g.positions[:, None, :]  # (n, k, 3)
        target_h = np.arctan2(d[..., 0], d[..., 1])
        target_e = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
        rows = np.arange(n)
        for table, turn in ((self.forward, 0.0), (self.backward, math.pi)):
            cam_h = VIEW_HEADING + turn  # (36,)
            rel_h = wrap(target_h[..., None] - cam_h)  # (n, k, 36)
            rel_e = target_e[..., None] - VIEW_ELEVATION
            inside = valid[..., None] & (np.cos(target_h[..., None] - cam_h) >= math.cos(HALF_HFOV))
            key = np.where(inside, np.sqrt(rel_h ** 2 + rel_e ** 2), np.inf)
            best = key.argmin(axis=1)  # (n, 36)
            found = np.isfinite(key[rows[:, None], best, np.arange(N_VIEWS)[None, :]])
            table[:] = np.where(found, self.cand_node[rows[:, None], best], -1)
        # Bit v of forward_bits[g, k] is set when FORWARD from view v of g reaches candidate k.
        views = np.arange(N_VIEWS)
        self.forward_bits = (((self.forward[:, None, :] == self.cand_node[:, :, None]) & valid[..., None])
                             .astype(np.int64) << views).sum(axis=-1)
        self.backward_bits = (((self.backward[:, None, :] == self.cand_node[:, :, None]) & valid[..., None])
                              .astype(np.int64) << views).sum(axis=-1)

    def move_distances(self, backward: bool) -> np.ndarray:
        """Flat (graphs' layout) shortest distances over the edges that low-level moves can take:
        u -> v where FORWARD (or BACKWARD, when allowed) from some view of u reaches v."""
        import scipy.sparse as sp
        from scipy.sparse import csgraph

        g = self.graphs
        bits = self.forward_bits | (self.backward_bits if backward else 0)
        out = np.empty_like(g.dist_flat)
        pos = 0
        for k, s in enumerate(g.scans):
            nodes = g.scan_nodes(s)
            base = int(g.node_offset[k])
            m = len(nodes)
            usable = (bits[nodes] != 0) & (self.cand_node[nodes] >= 0)
            r, c = np.nonzero(usable)
            dst = self.cand_node[nodes][r, c]
            w = g.dist(nodes[r], dst)
            mat = sp.csr_array((w, (r, dst - base)), shape=(m, m))
            dist = csgraph.shortest_path(mat, method="D", directed=True) if m else np.zeros((0, 0))
            out[pos:pos + m * m] = dist.ravel()
            pos += m * m
        return out

    def edge_reachability(self, backward: bool = False) -> float:
        """Fraction of directed edges that some low-level move reaches (1.0 on grid-like houses;
        0.96 on Matterport3D, whose dense graphs hide some neighbours behind nearer ones)."""
        bits = self.forward_bits | (self.backward_bits if backward else 0)
        valid = self.cand_node >= 0
        return float(((bits != 0) & valid).sum() / max(valid.sum(), 1))


def candidate_views(graphs: NavGraphs) -> dict[str, dict[str, list[float]]]:
    """The candidate file's content for ``graphs`` (``{"<scan>_<vp>": {nbr: [view, ang_dist,
    rel_heading, rel_elevation]}}``), by the export's rule (``stages.export.trainer_files.
    candidates``): the view whose centre is nearest, in sqrt(dh^2 + de^2), to the direction of
    the neighbour. Used when a dataset (e.g. the real Matterport3D graphs) has no candidate file;
    written here with arrays because importing the export stage pulls in the whole world stage."""
    g = graphs
    src = np.repeat(np.arange(g.num_nodes), g.degree())
    dst = g.nbr_idx
    d = g.positions[dst] - g.positions[src]
    heading = np.arctan2(d[:, 0], d[:, 1])
    elevation = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    rel_h = wrap(heading[:, None] - VIEW_HEADING[None, :])
    rel_e = elevation[:, None] - VIEW_ELEVATION[None, :]
    dist = np.hypot(rel_h, rel_e)
    best = dist.argmin(axis=1)
    scans = np.asarray(g.scans)[g.node_scan]
    out: dict[str, dict[str, list[float]]] = {f"{scans[n]}_{g.vp_ids[n]}": {} for n in range(g.num_nodes)}
    for e, (a, b, v) in enumerate(zip(src.tolist(), dst.tolist(), best.tolist())):
        out[f"{scans[a]}_{g.vp_ids[a]}"][g.vp_ids[b]] = [v, float(dist[e, v]), float(rel_h[e, v]), float(rel_e[e, v])]
    return out


def speaker_tokenizer(dataset: Dataset):
    """The tokenizer of the dataset's speaker (``checkpoints/speaker.pt``): agents read
    instructions with the vocabulary the speaker writes them in, so that back-translated and
    generated instructions and the source ones share token ids."""
    import torch

    from stages.lib.text import Tokenizer

    path = dataset.checkpoint_path("speaker")
    if not path.exists():
        raise DataError(path, "-", None, "no speaker checkpoint (run the train-speaker stage)")
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    return Tokenizer(ckpt["vocab"])
