"""The navigation environment's throughput and the R2R evaluation's speed (stages.validate).

Both run on the real Matterport3D graphs of R2R val_unseen (11 houses, 2,349 instructions) in
``../shared/data``; the view features are random (the real ones are not public here), 36 x 128
float32 per viewpoint as the features stage writes. Environment steps are agent steps: one
row of a batch of 64 taking one action, with every observation tensor and the teacher's
action built; actions are random non-STOP moves so the batch stays at 64 for the whole episode.
The evaluation is scoring already-parsed predictions plus the checks (viewpoints, edges,
starts) of ``R2REvaluation.parse``; JSON reading is left out.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
BATCH = 64
REPEATS = 3


def _layout(tmp: Path) -> Path:
    (tmp / "annotations").mkdir(parents=True, exist_ok=True)
    if not (tmp / "connectivity").exists():
        (tmp / "connectivity").symlink_to((SHARED / "mp3d" / "connectivity").resolve())
    target = tmp / "annotations" / "R2R_val_unseen.json"
    if not target.exists():
        target.symlink_to((SHARED / "r2r" / "R2R_val_unseen.json").resolve())
    return tmp


def val_unseen_data(tmp: Path, rng):
    """(R2R val_unseen episodes, EnvData of their houses with random unit-norm view features,
    the raw R2R records), from ``../shared/data`` laid out as a dataset in ``tmp``."""
    from schemas.layout import Dataset
    from schemas.views import N_VIEWS
    from stages.nav.env import r2r_episodes
    from stages.nav.envdata import EnvData

    ds = Dataset(_layout(tmp))
    raw = ds.episodes("val_unseen")
    plain = EnvData.from_dataset(ds, {e.scan for e in raw}, encoder=None)
    feats = rng.standard_normal((plain.graphs.num_nodes, N_VIEWS, 128)).astype(np.float32)
    feats /= np.linalg.norm(feats, axis=-1, keepdims=True)
    return r2r_episodes(raw), EnvData(plain.graphs, None, feats), raw


def _env_rate(data, episodes, space: str, rng) -> tuple[float, int]:
    from stages.nav.spaces import Low, make_env

    env = make_env(data, space)
    best, steps_done, cpu_best = 0.0, 0, 0.0
    for _ in range(REPEATS):
        order = rng.permutation(len(episodes))
        steps = 0
        start, cpu = time.perf_counter(), time.process_time()
        for lo in range(0, len(order) - BATCH + 1, BATCH):
            obs = env.reset([episodes[i] for i in order[lo:lo + BATCH]])
            while len(obs):
                if space == "lowlevel":
                    act = rng.integers(Low.LEFT, Low.FORWARD + 1, len(obs))
                elif space == "panoramic":
                    count = obs.cand.mask.sum(1).numpy() - 1
                    act = 1 + (rng.random(len(obs)) * count).astype(np.int64)
                else:
                    count = obs.map.mask.sum(1).numpy() - 1
                    act = 1 + (rng.random(len(obs)) * count).astype(np.int64)
                env.teacher()  # a training rollout asks for the teacher at every step
                steps += len(obs)
                obs = env.step(act)
            if time.perf_counter() - start > 5.0:
                break
        rate = steps / (time.perf_counter() - start)
        cpu_best = max(cpu_best, steps / (time.process_time() - cpu))
        if rate > best:
            best, steps_done = rate, steps
    return best, steps_done, cpu_best


def run() -> list[dict]:
    if not (SHARED / "mp3d" / "connectivity").is_dir():
        note = f"skipped: {SHARED} absent"
        return [{"name": n, "value": float("nan"), "unit": u, "target": t, "note": note}
                for n, u, t in (("env panoramic, batch 64", "steps/s", 20_000),
                                ("env low-level, batch 64", "steps/s", None),
                                ("evaluate R2R val_unseen", "episodes/s", 50_000))]
    import tempfile

    from schemas.layout import Dataset
    from stages.nav.baselines import random_walk_predictions
    from stages.nav.evaluate import R2REvaluation

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        episodes, data, raw = val_unseen_data(Path(tmp), rng)
        ds = Dataset(tmp)
        rows = []
        for space, target in (("panoramic", 20_000), ("lowlevel", None), ("topo", None)):
            rate, steps, cpu = _env_rate(data, episodes, space, rng)
            rows.append({"name": f"env {space}, batch {BATCH}", "value": rate, "unit": "steps/s", "target": target,
                         "note": f"{steps} agent steps, features and teacher included, best of {REPEATS}; "
                         f"{cpu:,.0f} per CPU-second (load {os.getloadavg()[0]:.1f})"})

        ev = R2REvaluation(raw, data.graphs, ds.r2r_path("val_unseen"))
        preds = json.loads(json.dumps(random_walk_predictions(data, episodes, seed=1)))
        best = cpu = float("inf")
        for _ in range(5):
            start, c0 = time.perf_counter(), time.process_time()
            result = ev.score(preds)
            best, cpu = min(best, time.perf_counter() - start), min(cpu, time.process_time() - c0)
        rows.append({"name": "evaluate R2R val_unseen (random walk)", "value": len(ev) / best, "unit": "episodes/s",
                     "target": 50_000, "note": f"{len(ev)} episodes in {best * 1000:.1f} ms (checks + 8 metrics), "
                     f"SR {100 * result.summary['SR']:.1f}; {len(ev) / cpu:,.0f} per CPU-second"})
    return rows
