"""Seconds per update of each validation agent (docs/validation.md 3.7's calibration).

One thread, batch 32, on the real Matterport3D graphs and R2R val_unseen instructions in
``../shared/data`` (random unit-norm 36 x 128 view features: the real ones are not public here;
for the seed agents random depth statistics and up to 8 random detections a view). An update
is the agent's recipe (``stages.nav.train``): IL + A2C (EnvDrop, VLN-BERT), a scheduled
sampling rollout (cnngru, kimnet, khvr; KIM-Net's matching pre-training is left out of the
timing; VLN-KHVR's knowledge sentences get random text embeddings). SSR is not timed here: its
object-goal episodes need the houses' objects, which the Matterport3D graphs do not carry.
The update count that fits the 240 s a run may take is ``240 / (s per update)``; the profiles'
``validation.updates`` are set from it (capped by the paper-derived counts).
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.bench_validate import SHARED, val_unseen_data

UPDATES = 20


def random_views(data, rng: np.random.Generator) -> None:
    """Random depth statistics and detections (3 objects a view) on ``data``, in place."""
    from schemas.views import N_VIEWS
    from stages.nav.viewstats import DEPTH_STATS, MAX_OBJECTS, OBJECT_GEOM

    n = data.graphs.num_nodes
    data.depth = rng.uniform(0, 5, (n, N_VIEWS, len(DEPTH_STATS))).astype(np.float32)
    cls = np.full((n, N_VIEWS, MAX_OBJECTS), -1, dtype=np.int16)
    cls[..., :3] = rng.integers(3, 40, (n, N_VIEWS, 3))
    data.objects = {"class": cls, "category": cls.copy(), "instance": np.where(cls >= 0, 1, 0).astype(np.int32),
                    "geom": rng.uniform(0, 1, (n, N_VIEWS, MAX_OBJECTS, len(OBJECT_GEOM))).astype(np.float32)}


def run() -> list[dict]:
    names = ("envdrop", "vlnbert", "cnngru", "kimnet", "khvr")
    if not (SHARED / "mp3d" / "connectivity").is_dir():
        return [{"name": f"{n} update, batch 32, 1 thread", "value": float("nan"), "unit": "s",
                 "target": None, "note": f"skipped: {SHARED} absent"} for n in names]
    import dataclasses

    import torch

    from stages.lib.text import Tokenizer
    from stages.nav.agents import AGENTS, agent_config, make_policy
    from stages.nav.spaces import make_env
    from stages.nav.train import seconds_per_update

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        episodes, data, _ = val_unseen_data(Path(tmp), rng)
        tok = Tokenizer.build([e.instruction for e in episodes], min_count=2)
        random_views(data, rng)
        for name in names:
            kind = AGENTS[name][1]
            env = make_env(data, kind.space, backward=kind.backward, tokenizer=tok, depth=kind.views,
                              objects=kind.views)
            cfg = agent_config(name)
            if hasattr(cfg, "pretrain_updates"):
                cfg = dataclasses.replace(cfg, pretrain_updates=0)
            text = lambda texts: torch.nn.functional.normalize(torch.randn(len(texts), 128), dim=1)  # noqa: E731
            cpu = time.process_time()
            s = seconds_per_update(lambda: make_policy(name, cfg, len(tok), 128, 4 * env.tile, text_encoder=text),
                                   cfg, env, episodes, 32, n=UPDATES)
            cpu = (time.process_time() - cpu) / UPDATES  # one thread: the wall time a free core gives
            rows.append({"name": f"{name} update ({cfg.recipe}), batch 32, 1 thread", "value": s, "unit": "s",
                         "target": None, "note": f"{int(240 / s)} updates fit 240 s; mean of {UPDATES} "
                         f"(load {os.getloadavg()[0]:.1f})"})
            rows.append({"name": f"{name} update, CPU seconds", "value": cpu, "unit": "s", "target": None,
                         "note": "process CPU time per update (with the policy's construction): "
                         "comparable between runs on a loaded machine, where the wall time is not"})
    return rows
