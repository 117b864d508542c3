"""The partition job written against python-igraph (a C core): the yardstick of bench_partition.

Reads every ``<scan>_connectivity.json`` of a folder, keeps the included viewpoints and their
unobstructed edges weighted by the distance between camera positions, takes the top 10% by
weighted betweenness as key nodes and the connected components of the rest as rooms, and
writes ``<out>/rooms/<scan>.json``. It checks what any careful script would (a list of
viewpoints, 16-number poses, a symmetric edge matrix) but not all that envdream checks. Run as a
script, not imported by the project: igraph is a benchmark-only dependency.
"""
import json
import math
import sys
from pathlib import Path

import igraph
import numpy as np


def partition(path: Path, out: Path, fraction: float = 0.1) -> None:
    raw = json.loads(path.read_text())
    if not isinstance(raw, list) or not raw:
        raise ValueError(f"{path}: not a list of viewpoints")
    poses = np.array([r["pose"] for r in raw], dtype=float)
    unob = np.array([r["unobstructed"] for r in raw], dtype=bool)
    if poses.shape != (len(raw), 16) or (unob != unob.T).any():
        raise ValueError(f"{path}: bad poses or edges")
    keep = np.flatnonzero([r["included"] for r in raw])
    ids = [raw[i]["image_id"] for i in keep]
    pos = poses[keep][:, [3, 7, 11]]
    sub = unob[np.ix_(keep, keep)]
    i, j = np.nonzero(np.triu(sub, 1))
    g = igraph.Graph(n=len(keep), edges=list(zip(i.tolist(), j.tolist())))
    weights = np.linalg.norm(pos[i] - pos[j], axis=1).tolist()
    bc = g.betweenness(weights=weights)
    order = sorted(range(len(ids)), key=lambda k: (-round(bc[k], 12), ids[k]))
    key = set(order[:math.ceil(fraction * len(ids))])
    rest = [k for k in range(len(ids)) if k not in key]
    rooms = g.induced_subgraph(rest).connected_components()
    record = {"scan": path.name.removesuffix("_connectivity.json"),
              "betweenness": {ids[k]: bc[k] for k in range(len(ids))},
              "key_nodes": [ids[k] for k in order[:len(key)]],
              "rooms": [sorted(ids[rest[m]] for m in comp) for comp in rooms]}
    (out / "rooms").mkdir(parents=True, exist_ok=True)
    (out / "rooms" / f"{record['scan']}.json").write_text(json.dumps(record))


if __name__ == "__main__":
    folder, out = Path(sys.argv[1]), Path(sys.argv[2])
    paths = sorted(folder.glob("*_connectivity.json"))
    for p in paths:
        partition(p, out)
    print(f"partitioned {len(paths)} houses")
