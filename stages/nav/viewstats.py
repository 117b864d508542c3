"""Per-view depth statistics and object detections, computed once per viewpoint.

Both come from the panoramas cut into the 36 views of DESIGN.md (``stages.world.views``,
nearest-neighbour sampling so that "no hit" depths and instance ids stay exact):

* depth (12 numbers per view, metres unless a fraction): mean, median, min, 10th and 90th
  percentile of the hit pixels, fraction closer than 1 m, fraction beyond 5 m, fraction with no
  hit, and the mean of each 2x2 quadrant (top-left, top-right, bottom-left, bottom-right);
* objects (up to 8 per view, largest first, a stand-in for a detector): mpcat40 index, fine
  category index (``stages.world.catalog.CATEGORIES`` order), instance id, and area fraction, box centre x, y
  and size w, h in view coordinates (0..1, x right, y down) and distance from the viewpoint to
  the object's centre (``houses/<scan>.json``), metres. Empty slots have class -1.

A generated house keeps its source house A's depth and instance maps (``stages/dreamer``); when
its own instance panorama is absent, A's (through ``dream.vp_mapping``) is read instead.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from schemas.errors import DataError
from schemas.layout import Dataset
from schemas.views import N_VIEWS
from stages.nav.graphs import NavGraphs

DEPTH_STATS = ("mean", "median", "min", "p10", "p90", "frac_lt_1m", "frac_gt_5m", "frac_no_hit",
               "quad_tl", "quad_tr", "quad_bl", "quad_br")
MAX_OBJECTS = 8
OBJECT_GEOM = ("area", "cx", "cy", "w", "h", "distance")
VIEW_SIZE = (48, 64)
"""Height, width of the views the statistics are measured on (4:3, as the 640x480 camera)."""


def read_png16(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2:
        raise DataError(path, "-", None, "not a readable single-channel PNG")
    return img


def cut_views(pano: np.ndarray, size: tuple[int, int] = VIEW_SIZE) -> np.ndarray:
    """(36, h, w) nearest-neighbour views of an integer panorama (H, W)."""
    import torch

    from stages.world.views import pano_to_views

    t = torch.from_numpy(pano.astype(np.int32))[None, None]
    return pano_to_views(t, size, mode="nearest")[0, :, 0].numpy()


def depth_statistics(depth_m: np.ndarray) -> np.ndarray:
    """(36, 12) float32 statistics of (36, h, w) view depths in metres (0 = no hit)."""
    v, h, w = depth_m.shape
    flat = depth_m.reshape(v, -1).astype(np.float64)
    hit = flat > 0
    n_hit = hit.sum(axis=1)
    masked = np.where(hit, flat, np.nan)
    out = np.zeros((v, len(DEPTH_STATS)), dtype=np.float64)
    some = n_hit > 0
    if some.any():
        m = masked[some]
        out[some, 0] = np.nanmean(m, axis=1)
        out[some, 1] = np.nanmedian(m, axis=1)
        out[some, 2] = np.nanmin(m, axis=1)
        out[some, 3], out[some, 4] = np.nanpercentile(m, [10, 90], axis=1)
    total = h * w
    out[:, 5] = (hit & (flat < 1.0)).sum(axis=1) / total
    out[:, 6] = (hit & (flat > 5.0)).sum(axis=1) / total
    out[:, 7] = 1.0 - n_hit / total
    quads = depth_m.reshape(v, 2, h // 2, 2, w // 2).transpose(0, 1, 3, 2, 4).reshape(v, 4, -1)
    qhit = quads > 0
    with np.errstate(invalid="ignore"):
        qmean = np.where(qhit, quads, 0).sum(axis=2) / np.maximum(qhit.sum(axis=2), 1)
    out[:, 8:12] = qmean
    return out.astype(np.float32)


def view_detections(inst: np.ndarray, objects: dict[int, tuple[int, int, np.ndarray]],
                    position: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(class (36, 8) int16, category (36, 8) int16, instance (36, 8) int32, geom (36, 8, 6)
    float32) of (36, h, w) instance views; ``objects`` maps instance id -> (mpcat40 index,
    category index, centre). Empty slots: class, category -1, instance 0."""
    v, h, w = inst.shape
    cls = np.full((v, MAX_OBJECTS), -1, dtype=np.int16)
    cat = np.full((v, MAX_OBJECTS), -1, dtype=np.int16)
    ins = np.zeros((v, MAX_OBJECTS), dtype=np.int32)
    geom = np.zeros((v, MAX_OBJECTS, len(OBJECT_GEOM)), dtype=np.float32)
    ys, xs = np.mgrid[0:h, 0:w]
    key = (np.arange(v)[:, None, None] * 65536 + inst.astype(np.int64)).ravel()
    # Ids the house does not list (never in files the world stage writes) are not objects.
    fg = np.isin(inst.ravel(), np.fromiter(objects, dtype=np.int64, count=len(objects)))
    if not fg.any():
        return cls, cat, ins, geom
    key, y, x = key[fg], np.tile(ys.ravel(), v)[fg], np.tile(xs.ravel(), v)[fg]
    order = np.argsort(key, kind="stable")
    key, y, x = key[order], y[order], x[order]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    count = np.diff(np.r_[start, len(key)])
    view, ident = key[start] // 65536, key[start] % 65536
    x0, x1 = np.minimum.reduceat(x, start), np.maximum.reduceat(x, start)
    y0, y1 = np.minimum.reduceat(y, start), np.maximum.reduceat(y, start)
    pos = np.asarray(position, dtype=np.float64)
    # Largest first within each view: sort by (view, -count).
    rank = np.lexsort((-count, view))
    slot = np.zeros(len(rank), dtype=np.int64)
    vs = view[rank]
    first = np.r_[0, np.flatnonzero(vs[1:] != vs[:-1]) + 1]
    slot_in_view = np.arange(len(rank)) - np.repeat(first, np.diff(np.r_[first, len(rank)]))
    slot[rank] = slot_in_view
    for i in np.flatnonzero(slot < MAX_OBJECTS):
        rec = objects[int(ident[i])]
        vv, s = int(view[i]), int(slot[i])
        cls[vv, s], cat[vv, s], ins[vv, s] = rec[0], rec[1], ident[i]
        geom[vv, s] = (count[i] / (h * w), (x0[i] + x1[i] + 1) / (2 * w), (y0[i] + y1[i] + 1) / (2 * h),
                       (x1[i] - x0[i] + 1) / w, (y1[i] - y0[i] + 1) / h, float(np.linalg.norm(rec[2] - pos)))
    return cls, cat, ins, geom


class ViewTables:
    """Depth statistics and detections of many viewpoints, keyed by ``"<scan>_<vp>"``."""

    def __init__(self, keys: Sequence[str], depth: np.ndarray, obj_class: np.ndarray,
                 obj_category: np.ndarray, obj_instance: np.ndarray, obj_geom: np.ndarray):
        self.keys = list(keys)
        self.index = {k: i for i, k in enumerate(self.keys)}
        self.depth, self.obj_class, self.obj_category = depth, obj_class, obj_category
        self.obj_instance, self.obj_geom = obj_instance, obj_geom

    @classmethod
    def build(cls, dataset: Dataset, scans: Iterable[str], progress: bool = False) -> "ViewTables":
        from pipeline.progress import bar
        from stages.world.catalog import CATEGORIES

        cat_index = {c: i for i, c in enumerate(CATEGORIES)}
        scans = sorted(set(scans))
        keys, depth, ocls, ocat, oins, ogeom = [], [], [], [], [], []
        houses = {s: dataset.house(s) for s in scans}
        with bar(sum(len(houses[s].viewpoints) for s in scans), "view tables", progress, unit="vp") as pb:
            for s in scans:
                house = houses[s]
                objects = {o.id: (o.mpcat40_index, cat_index.get(o.category, -1), np.asarray(o.center))
                           for o in house.objects}
                included = set(dataset.included_viewpoints(s))
                for vp in house.viewpoints:
                    pb.update(1)
                    if vp.id not in included:
                        continue
                    d_path = _pano(dataset, house, s, vp.id, "depth")
                    i_path = _pano(dataset, house, s, vp.id, "inst")
                    depth.append(depth_statistics(cut_views(read_png16(d_path)) / 1000.0))
                    c, k, i, g = view_detections(cut_views(read_png16(i_path)), objects, vp.position)
                    keys.append(f"{s}_{vp.id}")
                    ocls.append(c)
                    ocat.append(k)
                    oins.append(i)
                    ogeom.append(g)
        n = len(keys)
        return cls(keys, _stack(depth, (n, N_VIEWS, len(DEPTH_STATS)), np.float32),
                   _stack(ocls, (n, N_VIEWS, MAX_OBJECTS), np.int16),
                   _stack(ocat, (n, N_VIEWS, MAX_OBJECTS), np.int16),
                   _stack(oins, (n, N_VIEWS, MAX_OBJECTS), np.int32),
                   _stack(ogeom, (n, N_VIEWS, MAX_OBJECTS, len(OBJECT_GEOM)), np.float32))

    def save(self, path: Path) -> None:
        import io

        from pipeline.files import atomic_write_bytes

        buf = io.BytesIO()
        np.savez_compressed(buf, keys=np.asarray(self.keys), depth=self.depth, obj_class=self.obj_class,
                            obj_category=self.obj_category, obj_instance=self.obj_instance, obj_geom=self.obj_geom)
        atomic_write_bytes(Path(path), buf.getvalue())

    @classmethod
    def load(cls, path: Path) -> "ViewTables":
        with np.load(path) as z:
            return cls([str(k) for k in z["keys"]], z["depth"], z["obj_class"], z["obj_category"],
                       z["obj_instance"], z["obj_geom"])

    @classmethod
    def from_dataset(cls, dataset: Dataset, scans: Iterable[str]) -> "ViewTables":
        """The views stage's tables of ``scans`` as one; a missing file names the stage."""
        parts = []
        for scan in sorted(set(scans)):
            path = dataset.view_table_path(scan)
            if not path.is_file():
                raise DataError(path, scan, None, "missing: run the 'views' stage first (make validate runs it)")
            parts.append(cls.load(path))
        return cls.concat(parts)

    @classmethod
    def concat(cls, parts: Sequence["ViewTables"]) -> "ViewTables":
        """The tables of several houses as one."""
        if not parts:
            return cls([], *(np.zeros((0, N_VIEWS, *s), dtype=t) for s, t in (
                ((len(DEPTH_STATS),), np.float32), ((MAX_OBJECTS,), np.int16), ((MAX_OBJECTS,), np.int16),
                ((MAX_OBJECTS,), np.int32), ((MAX_OBJECTS, len(OBJECT_GEOM)), np.float32))))
        return cls([k for p in parts for k in p.keys], *(np.concatenate([getattr(p, f) for p in parts]) for f in (
            "depth", "obj_class", "obj_category", "obj_instance", "obj_geom")))

    def aligned(self, graphs: NavGraphs) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(depth (N, 36, 12), objects {class, category, geom}) in the graphs' global order."""
        scans = np.asarray(graphs.scans)[graphs.node_scan]
        keys = [f"{s}_{vp}" for s, vp in zip(scans, graphs.vp_ids)]
        missing = [k for k in keys if k not in self.index]
        if missing:
            raise KeyError(f"no depth / object tables for {missing[0]} ({len(missing)} viewpoints missing)")
        idx = np.array([self.index[k] for k in keys], dtype=np.int64)
        return self.depth[idx], {"class": self.obj_class[idx], "category": self.obj_category[idx],
                                 "instance": self.obj_instance[idx], "geom": self.obj_geom[idx]}


def _pano(dataset: Dataset, house, scan: str, vp: str, kind: str) -> Path:
    path = dataset.pano_path(scan, vp, kind)
    if not path.exists() and house.dream is not None and vp in house.dream.vp_mapping:
        alt = dataset.pano_path(house.dream.house_a, house.dream.vp_mapping[vp], kind)
        if alt.exists():
            return alt
    if not path.exists():
        raise DataError(path, f"{scan}_{vp}", None, f"no {kind} panorama")
    return path


def _stack(parts: list[np.ndarray], shape: tuple[int, ...], dtype) -> np.ndarray:
    return np.stack(parts).astype(dtype) if parts else np.zeros(shape, dtype=dtype)
