"""The realism table (QA's "Realism against Matterport3D and R2R") of procedural houses, fast.

    .venv/bin/python scripts/world_probe.py [--houses 40] [--workers 2] [--set world.max_levels=3 ...]

Builds the first ``--houses`` train houses of the default profile's world (the same seeds as a run) (``--set`` overrides it, as the
pipeline's CLI does) with their graphs and seed instructions, as the world stage does, but
renders no panoramas, and prints the realism statistics beside the shipped Matterport3D / R2R
reference. For tuning the generator; the QA report of a real run is the measurement to quote.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from pipeline.config import load_config  # noqa: E402
from pipeline.runner import task_seed  # noqa: E402
from schemas.r2r import R2REpisode  # noqa: E402
from stages.lib.graphlib import Graph  # noqa: E402
from stages.qa.sections import realism  # noqa: E402
from stages.world.instructions import make_episodes  # noqa: E402
from stages.world.levels import procedural_house  # noqa: E402


def _house(args):
    world, scan, seed = args
    rng = np.random.default_rng(seed)
    house, _, graph = procedural_house(rng, world, threads=1)
    episodes = make_episodes(house, graph, scan, rng, world["episodes_per_house"], world["instructions_per_path"])
    record = {"rooms": [{"type": r.type} for r in house.rooms], "objects": [{"category": o.category} for o in house.objects]}
    return graph.ids, graph.positions, graph.adjacency, record, episodes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--houses", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--profile", default="default")
    ap.add_argument("--first", type=int, default=0, help="the first house's number (scan <prefix>NNNN)")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--json", type=Path, help="also write the statistics here")
    a = ap.parse_args()
    cfg = load_config(a.profile, overrides=a.overrides)
    world = cfg["world"] if isinstance(cfg, dict) else cfg.world
    world = world if isinstance(world, dict) else world.model_dump()
    if "instructions_per_path" not in world:
        world["instructions_per_path"] = 3
    t0 = time.time()
    # the world stage's own task seeds: these are the run's houses <prefix>NNNN, drawn alike
    scans = [f"{world['scan_prefix']}{i:04d}" for i in range(a.first, a.first + a.houses)]
    seed = cfg["seed"] if isinstance(cfg, dict) else cfg.seed
    jobs = [(world, scan, task_seed(seed, "world", scan)) for scan in scans]
    with ProcessPoolExecutor(a.workers) as pool:
        built = list(pool.map(_house, jobs))
    graphs = [Graph.from_arrays(ids, pos, np.ones(len(ids), dtype=bool), adj) for ids, pos, adj, _, _ in built]
    houses = [b[3] for b in built]
    episodes = [R2REpisode(**e) for b in built for e in b[4]]
    stats = realism.run_statistics(graphs, houses, episodes, np.random.default_rng(0))
    ref = realism.reference()
    mp, r2 = ref["mp3d"], ref["r2r_train"]
    ins = stats.get("instructions", 0)
    rows = [
        ("houses spanning > 2 m", f"{stats['houses_spanning']}/{stats['houses']}", f"{mp['houses_spanning']}/{mp['houses']}"),
        ("edges climbing > 0.5 m", f"{stats['edges_climbing'] / max(stats['edges'], 1):.1%}", f"{mp['edges_climbing'] / mp['edges']:.1%}"),
        *[(f"mention {k}", f"{v / max(ins, 1):.1%}", f"{r2['mentions'][k] / r2['instructions']:.1%}") for k, v in stats["mentions"].items()],
        ("room types", str(stats["room_types"]), str(mp["region_codes"])),
        ("object names / objects", f"{stats['object_names']}/{stats['objects']}", ""),
        ("vocabulary at same n", f"{stats['same_size']['run']} at {stats['same_size']['n']}", f"{stats['same_size']['r2r']:.0f}"),
        ("viewpoints median", f"{stats['viewpoints_median']:g}", f"{mp['viewpoints_median']:g}"),
        ("mean degree", f"{stats['mean_degree']:.2f}", f"{mp['mean_degree']:.2f}"),
        ("mean edge m", f"{stats['mean_edge_m']:.2f}", f"{mp['mean_edge_m']:.2f}"),
        ("path nodes mean", f"{stats['path_nodes_mean']:.1f}", f"{r2['path_nodes_mean']:.1f}"),
        ("path m mean", f"{stats['path_m_mean']:.1f}", f"{r2['path_m_mean']:.1f}"),
        ("words mean", f"{stats['words_mean']:.1f}", f"{r2['words_mean']:.1f}"),
    ]
    for name, run, refv in rows:
        print(f"{name:28s} {run:>22s} {refv:>12s}")
    print(f"room types: {', '.join(stats['room_type_names'])}")
    print(f"{a.houses} houses in {time.time() - t0:.0f} s")
    if a.json:
        a.json.write_text(json.dumps(stats, indent=1, default=str))


if __name__ == "__main__":
    main()
