"""`envdream partition` over the 90 real Matterport3D graphs, end to end (a fresh Python: imports,
reading and validating the files, betweenness, rooms, writing), against the same job in a
python-igraph script (bench/igraph_partition.py, a C core). Issue 22's goal: a ratio <= 1.
"""
from __future__ import annotations

import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.bench_graph import CONNECTIVITY

HERE = Path(__file__).resolve().parent
REPEATS = 5


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _best(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU seconds) of the fastest of REPEATS runs; CPU counts every process of the run."""
    best = (float("inf"), float("nan"))
    for _ in range(REPEATS):
        with tempfile.TemporaryDirectory() as out:
            cpu, start = _cpu(), time.perf_counter()
            subprocess.run(cmd + [out], check=True, stdout=subprocess.DEVNULL, cwd=HERE.parent)
            best = min(best, (time.perf_counter() - start, _cpu() - cpu))
    return best


def run() -> list[dict]:
    if not CONNECTIVITY.is_dir():
        return [{"name": "partition end to end, 90 MP3D graphs", "value": float("nan"), "unit": "s",
                 "target": None, "note": f"skipped: {CONNECTIVITY} absent"}]
    ours, ours_cpu = _best([sys.executable, "-m", "pipeline.cli", "partition", str(CONNECTIVITY), "--out"])
    rows = [{"name": "envdream partition, 90 MP3D graphs, end to end", "value": ours, "unit": "s",
             "target": None, "note": f"a fresh process each time, min of {REPEATS}; "
                                     f"{ours_cpu:.2f} s CPU (its processes share the cores)"}]
    try:
        import igraph  # noqa: F401  (benchmark-only: requirements-bench.txt)
    except ImportError:
        rows.append({"name": "igraph script, same job", "value": float("nan"), "unit": "s", "target": None,
                     "note": "skipped: igraph not installed (pip install -r requirements-bench.txt)"})
        return rows
    theirs, theirs_cpu = _best([sys.executable, str(HERE / "igraph_partition.py"), str(CONNECTIVITY)])
    rows += [{"name": "igraph script, same job, end to end", "value": theirs, "unit": "s", "target": None,
              "note": f"python-igraph 1.0 betweenness and components; {theirs_cpu:.2f} s CPU (one core)"},
             {"name": "envdream partition / igraph script", "value": ours / theirs, "unit": "ratio",
              "target": 1.0, "note": "issue 22: no slower than the igraph script"}]
    return rows
