"""The two tasks the agents train and are scored on, each as one run's setup (``Run``):

* ``instruction_run``: R2R-style episodes. Training on the source instructions less the
  val_seen paths (``data.split_val_seen``) plus the condition's pool (S+G, S+Gf, S+B and the
  controls S+T, S+Go, S+Gs; S-R trains on half of the train houses' instructions), scored on
  val_seen and val_unseen by the R2R metrics (``evaluate``).
* ``objectgoal_run``: object-goal episodes (``episodes``, docs/validation.md section 4) in the
  source houses (and the generated ones for S+G), every k-th train-house episode held out as
  val_seen, scored by SR / SPL in metres and in actions, at 1.5 m and 3 m, and without DONE; the
  run also records uniformly random actions' scores on val_unseen.

``p`` is the ``validation`` config section (``stages.validate.stage.ValidateConfig``): the task
reads its episode and pool settings. The ``validate`` stage trains the run's policy on it.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from pipeline.stage import CheckFailed
from schemas.layout import Dataset
from stages.clip.model import load_clip
from stages.nav import data as vdata
from stages.nav.agents import AGENTS, make_policy
from stages.nav.agents.common import predict
from stages.nav.agents.ssr import ACTIONS as SSR_ACTIONS
from stages.nav.baselines import random_action_outcomes
from stages.nav.env import r2r_episodes
from stages.nav.envdata import EnvData, speaker_tokenizer
from stages.nav.episodes import goal_categories, house_episodes, nav_episodes, objectgoal_scores, summarise_objectgoal
from stages.nav.evaluate import R2REvaluation
from stages.nav.metrics import METRICS, score_paths
from stages.nav.spaces import make_env
from stages.nav.train import Pool
from stages.nav.viewstats import ViewTables


@dataclass
class Run:
    """One run's setup: what ``ValidateStage.run`` trains and how it scores the result."""

    policy: torch.nn.Module
    env: object                  # the training environment (NavEnv)
    train: list                  # training episodes (NavEpisode)
    pool: object                 # augmentation Pool, or None
    pool_s: float                # seconds building the pool
    splits: dict[str, list]      # split -> episodes, for the selection curve
    point: Callable              # (policy, episodes) -> {"SR", "SPL"}: a selection-curve point
    score: Callable              # policy -> the result's "splits" record
    extra: Callable[[], dict]    # the result's task-specific fields, after training


def instruction_run(ds: Dataset, p, agent: str, condition: str, cfg, seed: int, device: str) -> Run:
    """R2R-style episodes: the source instructions (less val_seen) and the condition's pool,
    scored on val_seen and val_unseen by the R2R metrics."""
    kind = AGENTS[agent][1]
    if p.val_seen_r2r:  # an R2R file's episodes in the train houses (twins: R2R's own val_seen)
        val_seen_r2r, held = vdata.r2r_val_seen(ds, p.val_seen_r2r), set()
    else:
        _, val_seen_r2r = vdata.split_val_seen(ds.episodes("train"), p.val_seen_paths)
        held = {e.path_id for e in val_seen_r2r}
    unseen_r2r = ds.episodes("heldout")
    source = [e for e in vdata.training_episodes(ds.root, "train", p.episodes_from)
              if int(e.instr_id.rsplit("_", 1)[0]) not in held]
    if condition == "S-R":  # the scaling curve: the source episodes of half the train houses
        kept = set(vdata.half_houses(ds.houses(["train"])))
        source = [e for e in source if e.scan in kept]
    generated = []
    if condition in ("S+G", "S+T", "S+Gs"):
        generated = vdata.training_episodes(ds.root, "generated", p.episodes_from)
    elif condition == "S+Gf":  # the filtered pairs are not in the MCAP shards
        generated = vdata.json_episodes(ds.root, "generated_filtered")
    t0 = time.perf_counter()  # building a control's pool counts as the pool's seconds
    if condition == "S+Go":  # the same paths, the world's seed instructions
        generated = sorted(r2r_episodes(vdata.seed_instruction_episodes(ds, ds.episodes("generated"))),
                           key=vdata._order)
    elif condition == "S+Gs":  # the amount: as many pairs as the S+B pool
        generated = vdata.subsample(generated, vdata.backtranslation_pool_size(ds, p.backtranslate_paths))
    control_s = time.perf_counter() - t0
    scans = sorted({e.scan for e in source} | {e.scan for e in val_seen_r2r} | {e.scan for e in unseen_r2r}
                   | {e.scan for e in generated})
    views = ViewTables.from_dataset(ds, scans) if kind.views else None
    data = EnvData.from_dataset(ds, scans, views=views)
    if condition == "S+T":  # a perfect dreamer: the dreamt houses' ground-truth re-renders
        truth_features(data, vdata.truth_features_path(ds), sorted({e.scan for e in generated}))
    tokenizer = speaker_tokenizer(ds)
    env = make_env(data, kind.space, backward=kind.backward, tokenizer=tokenizer, depth=kind.views,
                   objects=kind.views, device=device)
    torch.manual_seed(seed)
    text = None
    if kind.text:  # loaded after the seed: building the encoder draws from the stream
        text = load_clip(ds.checkpoint_path("clip")).encode_text
    policy = make_policy(agent, cfg, len(tokenizer), data.features.shape[-1], 4 * env.tile,
                         text_encoder=text).to(device)

    t0 = time.perf_counter()
    pool = None
    if condition in (*vdata.DREAMT_POOLS, "S+Gf"):
        pool = Pool.plain(generated)
    elif condition == "S+B":
        records = vdata.backtranslation_paths(ds, ds.houses(["train"]), ds.episodes("train"),
                                              p.backtranslate_paths, seed)
        pool = Pool(vdata.backtranslate(ds, records, p.batch_size, p.backtranslate_dropout, seed))
    pool_s = time.perf_counter() - t0 + control_s

    splits = {"val_seen": val_seen_r2r, "val_unseen": unseen_r2r}
    evals = {s: R2REvaluation(eps, data.graphs) for s, eps in splits.items()}
    episodes = {s: r2r_episodes(eps) for s, eps in splits.items()}

    def score(policy) -> dict:
        out = {}
        for s, eps in episodes.items():
            res = evals[s].score_arrays(*predict(policy, env, eps))
            out[s] = {"instr_ids": res.instr_ids, "houses": res.houses,
                      "scores": {m: np.round(res.scores[m], 5).tolist() for m in METRICS},
                      "summary": res.summary}
        return out

    return Run(policy, env, source, pool, pool_s, episodes,
               point=lambda policy, few: _curve_point(data, few, *predict(policy, env, few)),
               score=score, extra=dict)


def objectgoal_run(ds: Dataset, p, agent: str, condition: str, cfg, seed: int, device: str) -> Run:
    """An object-goal agent's run (SSR): episodes in the source (and generated) houses,
    scored on held-out train-house episodes (val_seen) and the held-out houses (val_unseen)
    by SR / SPL in metres and in actions, at 1.5 m and 3 m, and without DONE; the run also
    records uniformly random actions' scores on val_unseen."""
    og = p.objectgoal
    houses = {s: ds.houses([s]) for s in ("train", "heldout", "generated")}
    scans = sorted(houses["train"] + houses["heldout"] + (houses["generated"] if condition == "S+G" else []))
    data = EnvData.from_dataset(ds, scans, views=ViewTables.from_dataset(ds, scans))
    categories = goal_categories(ds, og)
    if not categories:
        raise CheckFailed(f"no object-goal class is in {og.min_train_houses} train and {og.min_heldout_houses} "
                          "held-out houses (validation.objectgoal)")
    by_house = {s: house_episodes(ds, data, s, categories, og).episodes for s in scans}
    k = p.objectgoal_val_seen_every
    train_og = [e for s in houses["train"] for i, e in enumerate(by_house[s]) if i % k]
    splits = {"val_seen": [e for s in houses["train"] for i, e in enumerate(by_house[s]) if not i % k],
              "val_unseen": [e for s in houses["heldout"] for e in by_house[s]]}
    generated = [e for s in houses["generated"] for e in by_house.get(s, [])]
    env = make_env(data, "lowlevel", max_steps=og.max_actions, depth=True, objects=True, device=device)
    oracle = make_env(data, "lowlevel", max_steps=og.max_actions, depth=True, objects=True, device=device,
                      stop_on_success=True)
    clip = load_clip(ds.checkpoint_path("clip"))
    torch.manual_seed(seed)
    policy = make_policy(agent, cfg, 1, data.features.shape[-1], 4 * env.tile,
                         text_encoder=clip.encode_text).to(device)

    def walk(e, episodes):
        return predict(policy, e, nav_episodes(episodes), outcomes=True)

    def point(policy, few) -> dict[str, float]:
        if not few:
            return {"SR": float("nan"), "SPL": float("nan")}
        sc = objectgoal_scores(few, data, *walk(env, few))
        return {"SR": float(sc["SR"].mean()), "SPL": float(sc["SPL"].mean())}

    def score(policy) -> dict:
        out = {}
        for s, eps in splits.items():
            trajectories = walk(env, eps)
            sc = objectgoal_scores(eps, data, *trajectories)
            wide = objectgoal_scores(eps, data, *trajectories, secondary=True)
            no_done = objectgoal_scores(eps, data, *walk(oracle, eps))
            scores = {**{m: sc[m] for m in ("TL", "NE", "SR", "SPL", "SPL_actions")}, "SR_3m": wide["SR"],
                      "SR_without_DONE": no_done["SR"], "SPL_without_DONE": no_done["SPL"]}
            summary = {**{m: float(v.mean()) for m, v in scores.items()}, **summarise_objectgoal(sc)}
            out[s] = {"instr_ids": [e.episode_id for e in eps], "houses": [e.scan for e in eps],
                      "scores": {m: np.round(v, 5).tolist() for m, v in scores.items()}, "summary": summary}
        return out

    def extra() -> dict:
        eps = splits["val_unseen"]
        outcomes = random_action_outcomes(env, nav_episodes(eps), SSR_ACTIONS, seed=0)
        return {"task": "objectgoal",
                "random_actions": summarise_objectgoal(objectgoal_scores(eps, data, *outcomes))}

    pool = Pool.plain(nav_episodes(generated)) if condition == "S+G" else None
    return Run(policy, env, nav_episodes(train_og), pool, 0.0, splits,
               point=point, score=score, extra=extra)


def truth_features(data: EnvData, path, scans) -> None:
    """Replace, in place, the view features of every viewpoint of ``scans`` in ``data`` with the
    ``truth`` stage's (``features/clip-truth.hdf5``: the ground-truth re-renders of the dreamt
    houses); a viewpoint without one stops."""
    import h5py

    from schemas.errors import DataError

    g = data.graphs
    want = set(scans)
    names = np.asarray(g.scans)[g.node_scan]
    if not path.exists():
        raise DataError(path, "-", None, "no ground-truth features (run the truth stage)")
    with h5py.File(path, "r") as h5:
        for node, (scan, vp) in enumerate(zip(names, g.vp_ids)):
            if scan not in want:
                continue
            key = f"{scan}_{vp}"
            if key not in h5:
                raise DataError(path, key, None, "no ground-truth features for this viewpoint")
            arr = h5[key][()]
            if arr.shape != data.features.shape[1:]:
                raise DataError(path, key, "shape", f"{arr.shape}, expected {data.features.shape[1:]}")
            data.features[node] = arr


def _curve_point(data, episodes, flat, lens) -> dict[str, float]:
    """SR and SPL of greedy trajectories (a selection-curve point), by the R2R metrics
    (``metrics.score_paths``) against each episode's reference path."""
    if not len(episodes):
        return {"SR": float("nan"), "SPL": float("nan")}
    g = data.graphs
    refs = [g.nodes(e.scan, e.path) for e in episodes]
    sc = score_paths(g, flat, lens, np.concatenate(refs), np.array([len(r) for r in refs], dtype=np.int64))
    return {"SR": float(sc["SR"].mean()), "SPL": float(sc["SPL"].mean())}
