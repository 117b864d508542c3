"""`make bench`: runs every bench/bench_<area>.py and prints one table (also bench/results.json).

Each module exposes ``run() -> list[dict]`` with keys name, value, unit, target (or None),
note. Benchmarks time real work on this machine; tests never do.
"""
from __future__ import annotations

import importlib
import json
import platform
import sys
import time
import traceback
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    only = set(argv)
    modules = sorted(p.stem for p in HERE.glob("bench_*.py"))
    rows, failed = [], []
    for name in modules:
        if only and name.removeprefix("bench_") not in only and name not in only:
            continue
        start = time.perf_counter()
        print(f"# {name} ...", file=sys.stderr, flush=True)
        try:
            for row in importlib.import_module(f"bench.{name}").run():
                rows.append({"bench": name, **row})
        except Exception:
            failed.append(name)
            traceback.print_exc()
        print(f"# {name} took {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    print(f"\nmachine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads, "
          f"cuda: {torch.cuda.is_available()}")
    print(f"{'benchmark':<52} {'value':>14} {'unit':<16} {'target':<14}")
    for r in rows:
        target = "" if r.get("target") is None else str(r["target"])
        print(f"{r['bench'] + ': ' + r['name']:<52} {r['value']:>14.4g} {r['unit']:<16} {target:<14} {r.get('note', '')}")
    (HERE / "results.json").write_text(json.dumps(rows, indent=1))
    if failed:
        print(f"benchmarks that failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
