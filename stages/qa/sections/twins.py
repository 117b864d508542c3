"""R2R twins: what the world stage built around the real graphs, and its fidelity to the public files.

The counts come from the world stage's statistics (the manifest); the fidelity measures
(``stages.world.twin_fidelity``) read the public files the run was configured with (the manifest's
``world`` settings), where they are at hand on this machine.
"""
from __future__ import annotations

from pathlib import Path

from stages.qa.builder import Report, section, table


def _share(a, b):
    return round(a / b, 4) if b else None


def build(r: Report) -> dict:
    d = r.data
    twins = [s for s in d.scans if d.houses.get(s, {}).get("source") == "twin"]
    if not twins:
        r.metrics["twins"] = {}
        return section("twins", "R2R twins", absent="No twin houses (world.source is not twin).")
    stats = d.manifest.get("stages", {}).get("world", {}).get("stats", {})
    world = d.manifest.get("config", {}).get("world", {})
    built = {
        "twins": len(twins), "viewpoints": stats.get("viewpoints"),
        "multi_level_share": _share(stats.get("multi_level_houses", 0), stats.get("houses", 0)),
        "stair_edges": stats.get("stair_edges"), "stair_edge_share": _share(stats.get("stair_edges", 0), stats.get("edges", 0)),
        "rooms": stats.get("rooms"), "objects_placed": stats.get("objects"), "objects_reverie": stats.get("objects_reverie"),
        "objects_skipped": {k[len("objects_"):]: stats.get(k) for k in ("objects_unmapped", "objects_structure",
                                                                         "objects_unplaced", "objects_blocking")},
        "edges_blocked": stats.get("edges_blocked"), "cameras_blocked": stats.get("cameras_blocked"),
        "steps_dropped": stats.get("steps_dropped"), "railings_dropped": stats.get("railings_dropped"),
    }
    rows = [[k.replace("_", " "), v if not isinstance(v, dict) else ", ".join(f"{a} {b}" for a, b in v.items())]
            for k, v in built.items()]
    tables = [table(["built", "value"], rows, "World stage statistics over the twin houses.")]
    notes = ["Each twin keeps its scan's navigation graph and R2R episodes; walls, stairs, objects and "
             "materials are built around it (docs/twins.md)."]
    fidelity = {}
    paths = {k: Path(world.get(k) or "") for k in ("connectivity", "r2r", "reverie")}
    if world.get("connectivity") and paths["connectivity"].is_dir() and paths["r2r"].is_dir():
        from schemas.r2r import load_r2r
        from stages.world.twin_fidelity import scan_fidelity, summarise

        by_scan: dict[str, list] = {}
        for f in sorted(paths["r2r"].glob("R2R_*.json")):
            for ep in load_r2r(f):
                if ep.distance is not None and ep.scan in twins:
                    by_scan.setdefault(ep.scan, []).append(ep)
        reverie = paths["reverie"] if world.get("reverie") and paths["reverie"].is_dir() else None
        rows_f = [scan_fidelity(d.ds.root, s, paths["connectivity"], by_scan.get(s, []), reverie) for s in twins]
        fidelity = summarise(rows_f)
        tables.append(table(["fidelity", "value"], [
            ["positions, max deviation from the connectivity files (m)", fidelity["position_max_dev"]],
            ["houses with exactly the connectivity's edges", f"{fidelity['scans_same_edges']} of {fidelity['scans']}"],
            ["R2R paths valid, distance within 0.01 m", f"{fidelity['r2r_distance_ok']} of {fidelity['r2r_paths']}"],
            ["object boxes: IoU of the projections with REVERIE's (median, per-scan medians weighted)",
             round(fidelity["iou_median_weighted"], 3)],
            ["object boxes: share with IoU >= 0.5", round(fidelity["iou_share_05"], 3)],
            ["REVERIE visibilities our instance panoramas reproduce",
             f"{fidelity['visibilities_reproduced']} of {fidelity['visibilities']}"],
            ["stair edges (>= 0.5 m) with stairs in the view along them",
             f"{fidelity['stair_edges_seen']} of {fidelity['stair_edges']}"],
            ["panorama pixels with no surface (holes)", round(fidelity["hole_share"], 5)],
            ["USD scenes against the depth panoramas: holes, see-through (share of rays)",
             f"{fidelity['usd_holes'] / max(fidelity['usd_rays'], 1):.5f}, {fidelity['usd_see_through'] / max(fidelity['usd_rays'], 1):.5f}"
             if fidelity["usd_rays"] else "no scenes (the export stage has not run)"],
        ], "Against the public files the run read (stages.world.twin_fidelity)."))
    else:
        notes.append(f"The fidelity measures need the public files the run read (world.connectivity "
                     f"{world.get('connectivity')!r}, world.r2r {world.get('r2r')!r}); they are not at hand here.")
    r.metrics["twins"] = {"built": built, "fidelity": fidelity}
    return section("twins", "R2R twins", notes=notes, tables=tables)
