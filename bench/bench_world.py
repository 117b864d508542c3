"""World renderer: panoramas per second at 512x256 against raw open3d ray casting on the same scene.

The target is that shading, texture lookup and encoding add at most 30% to the raw cast. Both
paths run with the same thread count, alternately at each viewpoint, and the figures are
medians, so load from other processes hits both sides alike. Whichever of the two runs second at
a viewpoint finds the scene's BVH warm in the cache, so the order flips from one viewpoint to the
next. The 1-thread figures are taken pinned to one core: unpinned, the process hops between the
cores' separate L2 caches and the figure swings by several points.
"""
from __future__ import annotations

import os
import time
from contextlib import contextmanager

import numpy as np

from stages.world.house import generate_house
from stages.world.navgraph import build_graph
from stages.world.render import Renderer, equirect_directions

W, H = 512, 256


@contextmanager
def _pinned(nthreads: int):
    """With one thread, run on one core (the first this process may use)."""
    cores = os.sched_getaffinity(0)
    if nthreads == 1:
        os.sched_setaffinity(0, {min(cores)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, cores)


def measure(seed: int = 3, n_views: int = 12, passes: int = 5, nthreads: int = 0) -> dict[str, float]:
    house = generate_house(np.random.default_rng(seed), 8, 8)
    renderer = Renderer(house, nthreads=nthreads)
    graph = build_graph(house, renderer, np.random.default_rng(seed), 2.0, 4.0, 0.6)
    points = graph.positions[:n_views].astype(np.float32)
    dirs = equirect_directions(W, H)

    def cast(p):
        renderer.cast(p, dirs)["t_hit"].numpy()

    def full(p):
        renderer.encode(renderer.pano(p, W, H), 90)

    t_cast, t_full = [], []
    with _pinned(nthreads):
        full(points[0])  # warm caches, the thread pool and the shading kernel's compiled code
        for _ in range(passes):
            for i, p in enumerate(points):
                times = {}
                for name, fn in ((("cast", cast), ("full", full)) if i % 2 == 0 else (("full", full), ("cast", cast))):
                    t0 = time.perf_counter()
                    fn(p)
                    times[name] = time.perf_counter() - t0
                t_cast.append(times["cast"])
                t_full.append(times["full"])
    ratio = np.median(np.array(t_full) / np.array(t_cast))
    return {"t_cast": float(np.median(t_cast)), "t_full": float(np.median(t_full)), "ratio": float(ratio),
            "triangles": len(house.soup.tris)}


def run() -> list[dict]:
    out = []
    for nthreads in (0, 1):
        m = measure(nthreads=nthreads)
        label = "all threads" if nthreads == 0 else "1 thread"
        note = f"{label}{', pinned to one core' if nthreads == 1 else ''}, {m['triangles']} triangles, 8-room house"
        out += [
            {"name": f"world.pano_per_s_512x256[{label}]", "value": round(1 / m["t_full"], 2), "unit": "pano/s", "target": None,
             "note": "render (cast + shading + textures) and encode RGB JPEG + depth/sem/inst PNG; " + note},
            {"name": f"world.raw_cast_rays_per_s[{label}]", "value": round(W * H / m["t_cast"] / 1e6, 3), "unit": "Mray/s", "target": None,
             "note": "open3d RaycastingScene.cast_rays alone, same rays and scene; " + note},
            {"name": f"world.render_overhead[{label}]", "value": round(100 * (m["ratio"] - 1), 1), "unit": "%", "target": 30.0,
             "note": "time over raw casting spent on shading, texture lookup and encoding (lower is better); " + note},
        ]
    return out


if __name__ == "__main__":
    for row in run():
        print(f"{row['name']:45s} {row['value']:>10} {row['unit']:8s} target={row['target']}  {row['note']}")
