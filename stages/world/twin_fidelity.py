"""How faithful a dataset's twins are to the public files they were built from.

    python -m stages.world.twin_fidelity DATASET --connectivity DIR --r2r DIR --reverie DIR [--out FILE]

For every twin house of DATASET (``houses/<scan>.json`` with ``source: twin``):

- graph: positions equal to the connectivity file's included viewpoints (max deviation), the
  same edges;
- R2R: every path of the R2R files (all splits present in ``--r2r``) on the twin's graph is valid
  and its ``distance`` agrees within 0.01 m;
- objects: each placed object's box projected into the views REVERIE lists it in, IoU against
  REVERIE's ``bbox2d`` (median, share >= 0.5), and the share of REVERIE's (viewpoint, object,
  view) visibilities whose view lists the object's instance in ``houses/<scan>.json``;
- stairs: the share of edges climbing 0.5 m or more whose low end's class panorama shows stairs
  in the edge's direction;
- holes: the share of panorama pixels with no surface (depth 0);
- the exported USD scenes (where the export stage ran): rays from every viewpoint against its
  depth panorama that hit nothing (holes) or a surface behind the true one (see-through),
  ``stages.export.view_check``.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import cv2
import numpy as np

from schemas.connectivity import SUFFIX, load_connectivity
from schemas.house import HouseFile
from schemas.layout import Dataset
from schemas.r2r import load_r2r, path_problem
from schemas.reverie import load_scan_boxes
from stages.lib.graphlib import Graph
from stages.world.catalog import MPCAT40_INDEX
from stages.world.twin_objects import Views

STAIR_RISE = 0.5


def scan_fidelity(root: Path, scan: str, connectivity: Path, episodes: list, reverie: Path | None) -> dict:
    ds = Dataset(root)
    house = HouseFile.load(ds.house_path(scan))
    _, real = load_connectivity(connectivity / f"{scan}{SUFFIX}")
    _, ours = load_connectivity(ds.connectivity_path(scan))
    inc = [e for e in real if e.included]
    same_ids = [e.image_id for e in ours] == [e.image_id for e in inc]
    dev = float(np.abs(np.array([e.position for e in ours]) - np.array([e.position for e in inc])).max()) if same_ids else math.inf
    g_real, g_ours = Graph.from_connectivity(real), Graph.from_connectivity(ours)
    out = {"scan": scan, "split": house.split, "viewpoints": len(ours), "position_max_dev": dev,
           "same_edges": sorted(g_real.edges()) == sorted(g_ours.edges())}
    valid = close = 0
    for ep in episodes:
        if path_problem(ep, g_ours) is None:
            valid += 1
            close += ep.distance is None or abs(g_ours.path_length(ep.path) - ep.distance) < 0.01
    out.update(r2r_paths=len(episodes), r2r_valid=valid, r2r_distance_ok=close)
    # objects
    ious, seen, reproduced = [], 0, 0
    if reverie is not None:
        found, _ = load_scan_boxes(reverie, scan)
        cams = {v.id: np.array(v.position) for v in house.viewpoints}
        views_of = {v.id: v.views for v in house.viewpoints}
        for o in house.objects:
            if o.source_id not in found:
                continue
            sights = [(s.viewpoint, v, b) for s in found[o.source_id].sightings if s.viewpoint in cams
                      for v, b in zip(s.views, s.boxes) if b[2] > 0 and b[3] > 0]
            if not sights:
                continue
            vw = Views(np.array([cams[vp] for vp, _, _ in sights]), np.array([v for _, v, _ in sights]),
                       np.array([b for _, _, b in sights]))
            ious += list(vw.iou(np.array(o.center), np.array(o.size)))
            for vp, v, _ in sights:
                seen += 1
                reproduced += o.id in views_of[vp][v]
    out.update(objects=len(house.objects), box_ious=len(ious), iou_median=float(np.median(ious)) if ious else math.nan,
               iou_share_05=float(np.mean(np.array(ious) >= 0.5)) if ious else math.nan,
               visibilities=seen, visibilities_reproduced=reproduced)
    # stairs and holes
    pos = {e.image_id: np.array(e.position) for e in ours}
    floor = {e.image_id: e.position[2] - e.height for e in ours}
    stairs = stairs_seen = 0
    for a, b, _ in g_ours.edges():
        lo, hi = (a, b) if floor[a] < floor[b] else (b, a)
        if floor[hi] - floor[lo] < STAIR_RISE:
            continue
        stairs += 1
        sem = cv2.imread(str(ds.pano_path(scan, lo, "sem")), cv2.IMREAD_UNCHANGED)
        w = sem.shape[1]
        d = pos[hi] - pos[lo]
        col = int(((math.atan2(d[0], d[1]) / (2 * math.pi) + 0.5) % 1.0) * w)
        window = np.take(sem, range(col - w // 12, col + w // 12), axis=1, mode="wrap")
        stairs_seen += (window == MPCAT40_INDEX["stairs"]).mean() > 0.02
    holes = [float((cv2.imread(str(ds.pano_path(scan, e.image_id, "depth")), cv2.IMREAD_UNCHANGED) == 0).mean())
             for e in ours]
    out.update(stair_edges=stairs, stair_edges_seen=int(stairs_seen), hole_share=float(np.mean(holes)),
               panos_with_holes=float(np.mean(np.array(holes) > 0)))
    # the exported USD scene, ray-cast from every viewpoint against its depth panorama
    if ds.scene_path(scan).is_file():
        from stages.export.view_check import view_errors

        total, _ = view_errors(ds.scene_path(scan), ds.panos_dir(scan), ours)
        out.update(usd_rays=total.rays, usd_holes=total.holes, usd_see_through=total.see_through)
    return out


def summarise(rows: list[dict]) -> dict:
    ious_n = sum(r["box_ious"] for r in rows)
    return {
        "scans": len(rows), "viewpoints": sum(r["viewpoints"] for r in rows),
        "position_max_dev": max(r["position_max_dev"] for r in rows),
        "scans_same_edges": sum(r["same_edges"] for r in rows),
        "r2r_paths": sum(r["r2r_paths"] for r in rows), "r2r_valid": sum(r["r2r_valid"] for r in rows),
        "r2r_distance_ok": sum(r["r2r_distance_ok"] for r in rows),
        "objects": sum(r["objects"] for r in rows),
        # per-scan medians weighted by their box counts (the pooled median would need every IoU)
        "iou_median_weighted": float(sum(r["iou_median"] * r["box_ious"] for r in rows if r["box_ious"]) / max(ious_n, 1)),
        "iou_share_05": float(sum(r["iou_share_05"] * r["box_ious"] for r in rows if r["box_ious"]) / max(ious_n, 1)),
        "visibilities": sum(r["visibilities"] for r in rows),
        "visibilities_reproduced": sum(r["visibilities_reproduced"] for r in rows),
        "stair_edges": sum(r["stair_edges"] for r in rows), "stair_edges_seen": sum(r["stair_edges_seen"] for r in rows),
        "hole_share": float(np.average([r["hole_share"] for r in rows], weights=[r["viewpoints"] for r in rows])),
        "usd_rays": sum(r.get("usd_rays", 0) for r in rows), "usd_holes": sum(r.get("usd_holes", 0) for r in rows),
        "usd_see_through": sum(r.get("usd_see_through", 0) for r in rows),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--connectivity", type=Path, required=True)
    ap.add_argument("--r2r", type=Path, required=True)
    ap.add_argument("--reverie", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    by_scan: dict[str, list] = {}
    for f in sorted(args.r2r.glob("R2R_*.json")):
        for ep in load_r2r(f):
            if ep.distance is not None:  # the test split has neither path nor distance
                by_scan.setdefault(ep.scan, []).append(ep)
    rows = []
    for house in sorted(Dataset(args.dataset).houses_dir.glob("*.json")):
        if json.loads(house.read_text()).get("source") != "twin":
            continue
        rows.append(scan_fidelity(args.dataset, house.stem, args.connectivity, by_scan.get(house.stem, []), args.reverie))
        print(json.dumps(rows[-1]))
    summary = summarise(rows)
    print(json.dumps(summary, indent=1))
    if args.out:
        args.out.write_text(json.dumps({"summary": summary, "scans": rows}, indent=1))


if __name__ == "__main__":
    main()
