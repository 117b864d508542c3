"""Where the time goes: each stage's wall time, CPU time and peak memory, from the manifest.

The one section whose numbers depend on how the run went (the machine, a kill and resume),
not only on the dataset: the figures are those of the run that made each stage's outputs.
"""
from __future__ import annotations

from stages import REGISTRY
from stages.qa import report as html
from stages.qa.builder import Report, section, table


def build(r: Report) -> dict:
    # In pipeline order (the manifest keeps them sorted by name), so the chart reads top to bottom
    # as the run went; names the registry lacks (an older dataset's) come last.
    order = {row[0]: k for k, row in enumerate(REGISTRY)}
    stages = {k: v for k, v in sorted(r.data.manifest.get("stages", {}).items(),
                                      key=lambda kv: (order.get(kv[0], len(order)), kv[0])) if v.get("cost")}
    r.metrics["timing"] = {k: v["cost"] for k, v in stages.items()}
    if not stages:
        return section("timing", "Time and memory per stage", absent="No stage costs in manifest.json.")
    rows = [[name, st["tasks"], st["cost"]["wall_s"], st["cost"]["task_wall_s"], st["cost"]["task_cpu_s"],
             st["cost"]["peak_rss_mb"]] for name, st in stages.items()]
    total_wall = sum(st["cost"]["wall_s"] for st in stages.values())
    bars = {name: {"wall (s)": st["cost"]["wall_s"], "CPU (s)": st["cost"]["task_cpu_s"]} for name, st in stages.items()}
    img = r.plot("timing", html.bar_chart(bars, "seconds", "Time per stage"),
                 "Wall time of each stage's last working run, and the CPU time of its tasks.")
    return section("timing", "Time and memory per stage", images=[img], tables=[table(
        ["stage", "tasks", "wall (s)", "task wall (s, summed)", "task CPU (s, summed)", "peak memory (MiB)"], rows,
        f"{total_wall:.0f} s of wall time in all. Task sums count every task's own time, across resumed runs; "
        "peak memory is the driver and its workers together.")])
