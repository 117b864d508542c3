"""Navigation graphs of source and generated houses against Matterport3D's."""
from __future__ import annotations

import numpy as np

from stages.qa import metrics as m
from stages.qa import report as html
from stages.qa.builder import GROUPS, Report, section, table


def build(r: Report) -> dict:
    d = r.data
    if not d.scans:
        r.metrics["graph"] = {}
        return section("graph", "Navigation graphs", absent="No connectivity files.")
    stats = {g: m.graph_statistics([d.graphs[s] for s in d.in_group(g)]) for g in GROUPS}
    stats["mp3d_reference"] = m.MP3D_REFERENCE
    r.metrics["graph"] = stats
    keys = [("houses", "houses"), ("viewpoints_per_house", "viewpoints per house"), ("mean_edge_m", "mean edge (m)"),
            ("median_edge_m", "median edge (m)"), ("mean_degree", "mean degree"), ("connected_fraction", "connected houses")]
    rows = [[label] + [stats[g].get(k) for g in (*GROUPS, "mp3d_reference")] for k, label in keys]
    lengths = {g: np.concatenate([[w for _, _, w in d.graphs[s].edges()] for s in d.in_group(g)] or [[]]) for g in GROUPS}
    degrees = {g: np.concatenate([d.graphs[s].degrees() for s in d.in_group(g)] or [[]]) for g in GROUPS}
    images = [
        r.plot("edge_lengths", html.histogram(lengths, "edge length (m)", "Edge lengths",
               {"MP3D mean 2.27 m": 2.27, "MP3D median 2.06 m": 2.06}), "Edge lengths against Matterport3D's."),
        r.plot("degrees", html.histogram(degrees, "degree", "Viewpoint degree", {"MP3D mean 4.06": 4.06}, integer=True),
               "Degrees of the included viewpoints."),
    ]
    for g in GROUPS:
        first = next(iter(d.in_group(g)), None)
        if first is not None:
            images.append(r.plot(f"map_{g}", html.graph_map(d.graphs[first], d.rooms.get(first), f"{first} ({g})"),
                                 f"{first}: the graph seen from above, viewpoints coloured by partition room, key nodes starred."))
    return section("graph", "Navigation graphs",
                   notes=["Edges: unobstructed pairs of included viewpoints, Euclidean length (as trainers load them)."],
                   tables=[table(["", "source", "generated", "Matterport3D"], rows)], images=images)
