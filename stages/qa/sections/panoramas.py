"""Generated panoramas beside the panorama whose layout they keep and the one whose texture they took."""
from __future__ import annotations

from stages.qa import report as html
from stages.qa.builder import Report, section


def build(r: Report) -> dict:
    d = r.data
    width = r.params.thumbnail_width

    def cell(scan, vp):
        png = html.thumbnail(d.ds.pano_path(scan, vp), width)
        return {"uri": html.data_uri(png) if png else None, "caption": f"{scan} / {vp}"}

    rows = []
    gens = [s for s in d.scans if d.split[s] == "generated"][: r.params.panorama_houses]
    for g in gens:
        dream = d.houses[g].get("dream") or {}
        vp = _shown_viewpoint(d, g)
        a, b = dream.get("house_a"), dream.get("house_b")
        a_vp = (dream.get("vp_mapping") or {}).get(vp)
        b_vp = _texture_source(d, a, a_vp, dream)
        rows.append([cell(a, a_vp) if a and a_vp else {"uri": None, "caption": "unknown"},
                     cell(b, b_vp) if b and b_vp else {"uri": None, "caption": "unknown"}, cell(g, vp)])
    r.metrics["panoramas"] = {"rows": len(rows)}
    if rows:
        return section("panoramas", "Panoramas", pano_headers=["layout source (house A)", "texture source (house B)", "generated"],
                       pano_rows=rows,
                       notes=["Each row: a generated panorama, the source panorama whose layout (depth, semantics) it keeps, "
                              "and the panorama whose room texture it took."])
    sources = d.in_group("source")[: max(1, r.params.panorama_houses)]
    src_rows = [[cell(s, _shown_viewpoint(d, s))] for s in sources if d.graphs[s].n]
    return section("panoramas", "Panoramas", absent="No generated houses: source panoramas only.",
                   pano_headers=["source"], pano_rows=src_rows)


def _shown_viewpoint(d, scan: str) -> str | None:
    keys = d.rooms.get(scan, {}).get("key_nodes") or []
    if keys:
        return keys[0]
    g = d.graphs.get(scan)
    return g.ids[0] if g is not None and g.n else None


def _texture_source(d, a: str | None, a_vp: str | None, dream: dict) -> str | None:
    """The viewpoint of B whose texture dressed ``a_vp`` (a key node, or a room of A)."""
    for k in dream.get("key_node_mapping") or []:
        if k.get("viewpoint") == a_vp:
            return k.get("source_viewpoint")
    if a in d.rooms:
        for idx, members in enumerate(d.rooms[a]["rooms"]):
            if a_vp in members:
                for room in dream.get("room_mapping") or []:
                    if room.get("room") == idx:
                        return room.get("source_viewpoint")
    mapping = dream.get("room_mapping") or []
    return mapping[0].get("source_viewpoint") if mapping else None
