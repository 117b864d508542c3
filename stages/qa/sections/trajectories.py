"""Trajectories: viewpoints per path and path lengths against Room-to-Room's."""
from __future__ import annotations

import numpy as np

from stages.qa import metrics as m
from stages.qa import report as html
from stages.qa.builder import GROUPS, Report, section, table


def build(r: Report) -> dict:
    eps = {"source": r.data.source_eps, "generated": r.data.generated_eps}
    stats = {g: m.trajectory_statistics(eps[g]) for g in GROUPS}
    r.metrics["trajectories"] = stats
    if not any(eps.values()):
        return section("trajectories", "Trajectories", absent="No trajectories with annotations.")
    keys = [("paths", "paths"), ("houses", "houses"), ("mean_viewpoints", "viewpoints per path (R2R: 5-7)"),
            ("share_5_to_7_viewpoints", "share with 5-7 viewpoints"), ("mean_distance_m", "mean length (m; R2R about 10)"),
            ("median_distance_m", "median length (m)"), ("instructions_per_path", "instructions per path"),
            ("distinct_start_goal", "distinct (start, goal) share")]
    rows = [[label] + [stats[g].get(k) for g in GROUPS] for k, label in keys]
    steps = {g: np.array([len(e.path) for e in eps[g]]) for g in GROUPS}
    dist = {g: np.array([e.distance or 0.0 for e in eps[g]]) for g in GROUPS}
    images = [r.plot("path_viewpoints", html.histogram(steps, "viewpoints", "Viewpoints per path", integer=True),
                     "Viewpoints per path."),
              r.plot("path_lengths", html.histogram(dist, "metres", "Path length", {"R2R about 10 m": 10.0}),
                     "Path lengths against Room-to-Room's.")]
    return section("trajectories", "Trajectories", tables=[table(["", "source", "generated"], rows)], images=images)
