"""What a validation run reads from a dataset: its episodes, splits and augmentation pools.

* Training episodes come through the MCAP shards' ``McapEpisodes`` (as a downstream trainer
  reads them; ``source="mcap"``) or from ``annotations/R2R_<split>.json`` (``source="r2r"``);
  both give the same ``NavEpisode`` lists (a test checks it).
* ``val_seen`` is ``per_house`` paths of every train house held out of training by a fixed
  seed (docs/validation.md section 0), ``val_unseen`` all of ``R2R_heldout.json``.
* The S+B pool (EnvDrop's back-translation): new shortest paths in the train houses, by the
  sample stage's rules, that share no (start, goal) with a source path, captioned by the
  dataset's speaker under one environmental-dropout mask per chunk; the follower trains on a
  chunk with the same mask.
* The controls (docs/validation.md section 5): ``subsample`` (S+Gs, the generated pool cut to
  the S+B pool's size), ``seed_instruction_episodes`` (S+Go, the dreamt houses' paths with the
  world's own seed instructions), ``half_houses`` (S-R, the scaling curve standing in for S+R);
  S+T's features are the ``truth`` stage's (``truth_features_path``).
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from schemas.errors import DataError
from schemas.layout import Dataset
from schemas.r2r import R2REpisode
from stages.nav.env import NavEpisode, r2r_episodes

VAL_SEEN_SEED = 20190601
"""Fixed: every condition and seed holds out the same val_seen paths."""
CONTROL_SEED = 20240537
"""Fixed: every agent and seed of a control trains on the same subsample, half of the houses and
seed instructions."""
CONTROLS = ("S+T", "S+Go", "S+Gs", "S-R")
"""The controls of docs/validation.md section 5: a perfect dreamer, perfect language, the amount,
and the scaling curve of the source houses."""
DREAMT_POOLS = ("S+G", "S+T", "S+Go", "S+Gs")
"""Conditions whose pool is the dreamt houses' paths."""


def truth_features_path(ds: Dataset) -> Path:
    """``features/clip-truth.hdf5``: the ``truth`` stage's features of the dreamt houses'
    ground-truth re-renders (condition S+T)."""
    from stages.truth.stage import TRUTH_FEATURES

    return ds.features_path(TRUTH_FEATURES)


def run_inputs(ds: Dataset, condition: str) -> dict[Path, str]:
    """What a validation run on ``condition`` reads (besides the graphs), and the stage that
    writes each file."""
    need = {ds.r2r_path("train"): "export", ds.r2r_path("heldout"): "export", ds.candidates_path: "export",
            ds.features_path("clip"): "features"}
    if condition in ("S+G", "S+Gs", "S+T"):
        need.update({ds.generated_r2r_path: "caption", ds.shard_index_path: "export"})
    if condition == "S+T":
        need[truth_features_path(ds)] = "truth"
    elif condition == "S+Go":
        need.update({ds.generated_r2r_path: "caption", ds.manifest_path: "world"})
    elif condition == "S+B":
        need[ds.checkpoint_path("speaker")] = "train-speaker"  # the views: the features stage's shards
    elif condition == "S+Gf":
        need[ds.r2r_path("generated_filtered")] = "filter"
    return need


def check_dataset(root: Path, conditions: Sequence[str], source: str, views: bool = False) -> None:
    """One clear error naming the stage to run when a file validation needs is missing
    (``views``: an agent reads the per-view depth and detections)."""
    ds = Dataset(root)
    need = run_inputs(ds, "S")
    if views:
        need[ds.views_dir] = "views"
    for c in conditions:
        need.update(run_inputs(ds, c))
    if source == "mcap":
        need[ds.shard_index_path] = "export"
    for path, stage in need.items():
        if not path.exists():
            raise DataError(path, "-", None, f"missing: validation needs it; run the {stage!r} stage first "
                                             f"(envdream run --stages ...,{stage},... or make augment)")


def r2r_val_seen(ds: Dataset, path: str | Path) -> list[R2REpisode]:
    """The episodes of R2R file ``path`` that lie in the dataset's train houses, each checked
    against its house's graph (``validation.val_seen_r2r``: the twins' R2R val_seen)."""
    from schemas.r2r import load_r2r, path_problem
    from stages.lib.graphlib import dataset_graph

    houses = set(ds.houses(["train"]))
    out, graphs = [], {}
    for e in load_r2r(path):
        if e.scan not in houses:
            continue
        graph = graphs.setdefault(e.scan, dataset_graph(ds, e.scan))
        problem = path_problem(e, graph)
        if problem is not None:
            raise DataError(path, f"path_id {e.path_id}", *problem)
        out.append(e)
    if not out:
        raise DataError(path, "-", "scan", "no episode in the dataset's train houses (validation.val_seen_r2r)")
    return out


def split_val_seen(train: Sequence[R2REpisode], per_house: int) -> tuple[list[R2REpisode], list[R2REpisode]]:
    """(training paths, val_seen paths): ``per_house`` paths of each house, by a fixed seed."""
    rng = np.random.default_rng(VAL_SEEN_SEED)
    by_house: dict[str, list[R2REpisode]] = {}
    for e in sorted(train, key=lambda e: e.path_id):
        by_house.setdefault(e.scan, []).append(e)
    held: set[int] = set()
    for scan in sorted(by_house):
        eps = by_house[scan]
        k = min(per_house, max(0, len(eps) - 1))  # a house keeps at least one training path
        held.update(eps[i].path_id for i in rng.choice(len(eps), size=k, replace=False))
    return [e for e in train if e.path_id not in held], [e for e in train if e.path_id in held]


def mcap_episodes(root: Path, splits: set[str]) -> list[NavEpisode]:
    """NavEpisodes of ``splits`` from the MCAP shards' /episode records, in (path_id,
    instruction) order. The agents read their own features, so the steps and camera images
    are not parsed: a full read through ``McapEpisodes`` cost each validation run about a minute."""
    from stages.export.dataset import shard_files
    from stages.export.mcap_shards import read_headers

    out = [NavEpisode(f"{ep['path_id']}_{ep['instruction_index']}", ep["scan"], tuple(ep["path"]),
                      float(ep["heading"]), ep["instruction"])
           for path in shard_files(Dataset(root).shards_dir) for ep in read_headers(path) if ep["split"] in splits]
    return sorted(out, key=_order)


def json_episodes(root: Path, split: str) -> list[NavEpisode]:
    return sorted(r2r_episodes(Dataset(root).episodes(split)), key=_order)


def _order(e: NavEpisode) -> tuple[int, int]:
    path_id, k = e.instr_id.rsplit("_", 1)
    return int(path_id), int(k)


def training_episodes(root: Path, split: str, source: str) -> list[NavEpisode]:
    if source == "mcap":
        return mcap_episodes(root, {split})
    if source == "r2r":
        return json_episodes(root, split)
    raise ValueError(f"unknown episode source {source!r} (mcap or r2r)")


def backtranslation_paths(ds: Dataset, houses: Sequence[str], exclude: Sequence[R2REpisode], n_paths: int,
                          seed: int) -> list[dict]:
    """New shortest paths in ``houses`` (the sample stage's limits), none sharing a (start, goal)
    with ``exclude``; R2R records without instructions, spread evenly over the houses."""
    from stages.lib.graphlib import dataset_graph
    from stages.sample.stage import SampleConfig, candidate_paths

    rng = np.random.default_rng(seed)
    taken = {(e.scan, e.path[0], e.path[-1]) for e in exclude}
    per_house = {}
    for scan in houses:
        graph = dataset_graph(ds, scan)
        cands = [(p, d) for p, d in candidate_paths(graph, SampleConfig()) if (scan, p[0], p[-1]) not in taken]
        per_house[scan] = [cands[i] for i in rng.permutation(len(cands))]
    records, k = [], 0
    while len(records) < n_paths and any(per_house.values()):
        for scan in houses:
            if per_house[scan] and len(records) < n_paths:
                path, dist = per_house[scan].pop()
                records.append({"path_id": 10_000_000 + k, "scan": scan, "path": path,
                                "heading": float(rng.uniform(0, 2 * np.pi)), "distance": dist})
                k += 1
    return records


@torch.inference_mode()
def backtranslate(ds: Dataset, records: list[dict], chunk: int, drop: float, seed: int, device: str = "cpu"):
    """The speaker's instructions for ``records``, one environmental-dropout mask per chunk of
    ``chunk`` paths: [(NavEpisodes, mask (1, D) or None)]."""
    from stages.caption.stage import caption_batch
    from stages.nav.agents.common import feature_mask
    from stages.speaker.data import house_trajectory_features
    from stages.speaker.model import load_speaker

    speaker = load_speaker(ds.checkpoint_path("speaker"), device)
    gen = torch.Generator().manual_seed(seed)
    by_house: dict[str, list[dict]] = {}
    for r in records:
        by_house.setdefault(r["scan"], []).append(r)
    chunks = []
    for scan, recs in by_house.items():
        traj = house_trajectory_features(None, ds.root, scan, [(r["path"], r["heading"]) for r in recs])
        for lo in range(0, len(recs), chunk):
            # The mask is drawn before the words, from the same generator.
            mask = feature_mask("environment", drop, 1, traj.views.shape[-1], gen)
            texts = caption_batch(speaker, traj, slice(lo, lo + chunk), gen, {}, mask)
            eps = [NavEpisode(f"{r['path_id']}_0", scan, tuple(r["path"]), r["heading"], text)
                   for r, text in zip(recs[lo:lo + chunk], texts)]
            chunks.append((eps, mask))
    return chunks


# ---------------------------------------------------------------- the controls


def subsample(episodes: Sequence[NavEpisode], n: int, seed: int = CONTROL_SEED) -> list[NavEpisode]:
    """``n`` of ``episodes`` (instruction-path pairs), drawn without replacement by a fixed seed,
    in their original order (all of them when there are no more)."""
    if n >= len(episodes):
        return list(episodes)
    keep = set(np.random.default_rng(seed).choice(len(episodes), size=n, replace=False).tolist())
    return [e for i, e in enumerate(episodes) if i in keep]


def backtranslation_pool_size(ds: Dataset, n_paths: int) -> int:
    """The number of pairs in the S+B pool (``backtranslation_paths`` less the captions: one
    instruction a path), which does not depend on the run's seed."""
    return len(backtranslation_paths(ds, ds.houses(["train"]), ds.episodes("train"), n_paths, 0))


def half_houses(houses: Sequence[str], seed: int = CONTROL_SEED) -> list[str]:
    """The train houses S-R keeps: half of them (rounded up), by a fixed seed, sorted."""
    houses = sorted(houses)
    k = (len(houses) + 1) // 2
    return sorted(houses[i] for i in np.random.default_rng(seed).choice(len(houses), size=k, replace=False))


def seed_instruction_episodes(ds: Dataset, episodes: Sequence[R2REpisode],
                              seed: int = CONTROL_SEED) -> list[R2REpisode]:
    """``episodes`` of dreamt houses with their instructions rewritten by the world's own
    seed-instruction generator (``stages.world.instructions``: ``path_events`` of the path in the
    dreamt house's truth, then ``realise``), as many per path as the speaker wrote.

    The truth of a dreamt house is house A's geometry, rooms (and their types), objects and graph,
    with the object materials house B gives their slots (``stages.dreamer.truth.swapped_house``):
    A's House regenerated from its seed, with B's material bank, which is all that
    ``path_events`` reads of the materials (an object's colour word)."""
    import dataclasses

    from stages.dreamer.truth import rebuild_procedural, world_settings
    from stages.world.instructions import path_events, realise

    world = world_settings(ds)
    built: dict[str, tuple] = {}
    banks: dict[str, object] = {}
    out = []
    for e in episodes:
        meta = ds.house(e.scan).dream
        if meta is None:
            raise DataError(ds.house_path(e.scan), e.scan, "dream", "not a dreamt house (no dream record)")
        if meta.house_a not in built:
            built[meta.house_a] = rebuild_procedural(ds, meta.house_a, world, threads=1)
        if meta.house_b not in banks:
            banks[meta.house_b] = rebuild_procedural(ds, meta.house_b, world, threads=1, with_graph=False)[0].bank
        house_a, graph = built[meta.house_a]
        truth = dataclasses.replace(house_a, bank=banks[meta.house_b])
        index = {vp: i for i, vp in enumerate(graph.ids)}
        try:
            path = [index[meta.vp_mapping[vp]] for vp in e.path]
        except KeyError as exc:
            raise DataError(ds.generated_r2r_path, str(e.path_id), "path", f"viewpoint {exc} is not in house A") from None
        events = path_events(truth, graph, path, float(e.heading))
        rng = np.random.default_rng([seed, e.path_id])
        texts = [realise(rng, events) for _ in e.instructions]
        out.append(e.model_copy(update={"instructions": texts}))
    return out
