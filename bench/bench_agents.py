"""Seconds per IL + A2C update of each validation agent (VALIDATION.md 3.7's calibration).

One thread, batch 32, on the real Matterport3D graphs and R2R val_unseen instructions in
``../shared/data`` (random unit-norm 36 x 128 view features: the real ones are not public here).
The update count that fits the 240 s a run may take is ``240 / (s per update)``; the profiles'
``validation.updates`` are set from it (capped by the paper-derived counts).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from bench.bench_validate import SHARED, val_unseen_data

UPDATES = 20


def run() -> list[dict]:
    names = ("envdrop", "vlnbert")
    if not (SHARED / "mp3d" / "connectivity").is_dir():
        return [{"name": f"{n} IL + A2C update, batch 32, 1 thread", "value": float("nan"), "unit": "s",
                 "target": None, "note": f"skipped: {SHARED} absent"} for n in names]
    import torch

    from stages.text import Tokenizer
    from stages.validate.agents import agent_config, make_policy
    from stages.validate.env import GraphNavEnv
    from stages.validate.train import seconds_per_update

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        episodes, data, _ = val_unseen_data(Path(tmp), rng)
        tok = Tokenizer.build([e.instruction for e in episodes], min_count=2)
        env = GraphNavEnv(data, "panoramic", tokenizer=tok)
        for name in names:
            cfg = agent_config(name)
            s = seconds_per_update(lambda: make_policy(name, cfg, len(tok), 128, 4 * env.tile), cfg, env,
                                   episodes, 32, n=UPDATES)
            rows.append({"name": f"{name} IL + A2C update, batch 32, 1 thread", "value": s, "unit": "s",
                         "target": None, "note": f"{int(240 / s)} updates fit 240 s; mean of {UPDATES} "
                         f"(load {os.getloadavg()[0]:.1f})"})
    return rows
