"""Counts per stage, from the manifest (totals over every task's marker)."""
from __future__ import annotations

from stages.qa import report as html
from stages.qa.builder import Report, section, table


def build(r: Report) -> dict:
    stages = r.data.manifest.get("stages", {})
    r.metrics["counts"] = {k: {"tasks": v.get("tasks"), "stats": v.get("stats", {})} for k, v in stages.items()}
    if not stages:
        return section("counts", "Counts per stage", absent="No manifest.json (or no stage has run).")
    rows = []
    for name, st in stages.items():
        stats = ", ".join(f"{k} {html._num(v, 1)}" for k, v in sorted(st.get("stats", {}).items()))
        rows.append([name, st.get("tasks", 0), stats])
    # No timings and no "ran this time": the report of a dataset is the same bytes however
    # its run went (killed and resumed or not); stats are totals over every task's marker.
    return section("counts", "Counts per stage", tables=[table(["stage", "tasks", "stats"], rows)])
