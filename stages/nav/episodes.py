"""Object-goal episodes for seed 002 (SSR), docs/validation.md section 4, and their SR / SPL.

Goal classes: mpcat40 classes that are objects (not structure, not "misc"/"objects") present in
at least ``min_train_houses`` train houses and ``min_heldout_houses`` held-out houses of the
dataset. A house's success viewpoints V*(c) are its included viewpoints that see an instance
of c (its id in one of the viewpoint's 36 per-view instance lists of ``houses/<scan>.json``)
within ``radius`` m of the instance's centre: AI2-THOR's ``visibilityDistance`` 1.5 m, SSR's
simulator; 3.0 m (R2R's radius) is the secondary criterion. Starts are drawn uniformly among
viewpoints at least ``min_start_distance`` m (geodesic) from V*(c), facing one of the 12
headings, level. At STOP a low-level agent must face an instance (its view among the goal's
``views``); a panoramic agent need only stand at a goal (reported separately).

``optimal_actions`` (SSR's SPL in action counts) is the fewest LEFT/RIGHT/UP/DOWN/FORWARD
actions from the start state to a success state, found by a backward value iteration over all
(viewpoint, view) states of the house at once.
"""
from __future__ import annotations

import math
import zlib
from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from schemas.layout import Dataset
from schemas.objectgoal import GoalViewpoint, ObjectGoalEpisode, ObjectGoalFile
from schemas.views import HEADINGS, N_VIEWS, STEP, turn
from stages.nav.env import NavEpisode
from stages.nav.envdata import EnvData

NOT_GOALS = frozenset({"void", "wall", "floor", "ceiling", "door", "window", "stairs", "column", "beam",
                       "railing", "misc", "objects", "unlabeled"})
"""mpcat40 classes that are structure or catch-alls, never goals (docs/validation.md section 4)."""


class ObjectGoalConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    radius: float = Field(1.5, description="Success radius (m): AI2-THOR's visibilityDistance.")
    secondary_radius: float = Field(3.0, description="Secondary success radius (m): R2R's.")
    min_start_distance: float = Field(3.0, description="Least geodesic distance (m) from a start to the goals.")
    per_category: int = Field(20, description="Episodes per present goal class in train and generated houses.")
    per_category_heldout: int = Field(10, description="Episodes per present goal class in held-out houses.")
    min_train_houses: int = Field(5, description="A goal class must be present in this many train houses.")
    min_heldout_houses: int = Field(2, description="... and in this many held-out houses.")
    max_actions: int = Field(50, description="Low-level action budget of an episode, STOP included.")
    seed: int = Field(0, description="Seed of the starts and headings (each house draws from its own stream).")


def goal_categories(dataset: Dataset, cfg: ObjectGoalConfig) -> list[str]:
    """The mpcat40 goal classes of a dataset, by the presence rule of the module docstring."""
    train, heldout = {}, {}
    for scan in dataset.houses(["train", "heldout"]):
        house = dataset.house(scan)
        target = train if house.split == "train" else heldout
        for c in {o.mpcat40 for o in house.objects} - NOT_GOALS:
            target[c] = target.get(c, 0) + 1
    return sorted(c for c in train if train[c] >= cfg.min_train_houses and heldout.get(c, 0) >= cfg.min_heldout_houses)


def success_viewpoints(house, included: set[str], category: str, radius: float) -> list[GoalViewpoint]:
    """V*(c) of one house: viewpoints seeing an instance of ``category`` within ``radius`` m."""
    objects = {o.id: o for o in house.objects if o.mpcat40 == category}
    out = []
    for vp in house.viewpoints:
        if vp.id not in included:
            continue
        pos = np.asarray(vp.position)
        near = {i: float(np.linalg.norm(np.asarray(objects[i].center) - pos)) for i in objects}
        near = {i: d for i, d in near.items() if d <= radius}
        views = sorted(k for k, ids in enumerate(vp.views) if near.keys() & set(ids))
        if views:
            seen = sorted(i for i in near if any(i in ids for ids in vp.views))
            out.append(GoalViewpoint(viewpoint=vp.id, instances=seen, views=views, distance=min(near[i] for i in seen)))
    return out


def action_distances(data: EnvData, nodes: np.ndarray, success: np.ndarray) -> np.ndarray:
    """(len(nodes), 36) fewest low-level actions from each state to a success state (inf if
    none); ``success`` is a (len(nodes), 36) bool mask over the same states."""
    n = len(nodes)
    local = {int(g): i for i, g in enumerate(nodes)}
    fwd = data.forward[nodes]  # (n, 36) global target or -1
    fwd_local = np.array([[local.get(int(t), -1) for t in row] for row in fwd], dtype=np.int64).reshape(n, N_VIEWS)
    v = np.arange(N_VIEWS)
    turns = [turn(v, -1, 0), turn(v, 1, 0), turn(v, 0, 1), turn(v, 0, -1)]  # left, right, up, down
    dist = np.where(success, 0.0, np.inf)
    for _ in range(n * N_VIEWS):
        best = np.min([dist[:, t] for t in turns], axis=0)
        ahead = np.where(fwd_local >= 0, dist[np.maximum(fwd_local, 0), v[None, :]], np.inf)
        new = np.minimum(dist, 1.0 + np.minimum(best, ahead))
        if np.array_equal(new, dist):
            break
        dist = new
    return dist


def house_episodes(dataset: Dataset, data: EnvData, scan: str, categories: Sequence[str],
                   cfg: ObjectGoalConfig) -> ObjectGoalFile:
    """The object-goal episodes of one house (``data`` must hold the house's graph)."""
    from stages.world.catalog import MPCAT40_INDEX

    house = dataset.house(scan)
    g = data.graphs
    nodes = g.scan_nodes(scan)
    ids = [g.vp_ids[n] for n in nodes]
    included = set(ids)
    per = cfg.per_category_heldout if house.split == "heldout" else cfg.per_category
    rng = np.random.default_rng([cfg.seed, zlib.crc32(scan.encode())])
    episodes: list[ObjectGoalEpisode] = []
    present = sorted({o.mpcat40 for o in house.objects} & set(categories))
    for c in present:
        goals = success_viewpoints(house, included, c, cfg.radius)
        if not goals:
            continue
        secondary = success_viewpoints(house, included, c, cfg.secondary_radius)
        goal_nodes = g.nodes(scan, [x.viewpoint for x in goals])
        to_goal = g.dist(nodes[:, None], goal_nodes[None, :])  # (n, G)
        nearest = to_goal.min(axis=1)
        starts = np.flatnonzero(np.isfinite(nearest) & (nearest >= cfg.min_start_distance))
        if not len(starts):
            continue
        success = np.zeros((len(nodes), N_VIEWS), dtype=bool)
        local = {vp: i for i, vp in enumerate(ids)}
        for x in goals:
            success[local[x.viewpoint], x.views] = True
        acts = action_distances(data, nodes, success)
        for _ in range(per):
            s = int(rng.choice(starts))
            h = int(rng.integers(HEADINGS))
            k = int(to_goal[s].argmin())
            optimal = acts[s, 12 + h]
            if not np.isfinite(optimal):
                continue  # no sequence of low-level moves reaches a goal from here
            path = _shortest_path(g, int(nodes[s]), int(goal_nodes[k]))
            episodes.append(ObjectGoalEpisode(
                episode_id=f"{scan}_og{len(episodes)}", scan=scan, category=c, category_index=MPCAT40_INDEX[c],
                start=ids[s], heading=h * STEP, goals=goals, goals_secondary=secondary,
                geodesic_distance=float(nearest[s]), reference_path=path, optimal_actions=int(optimal),
                max_actions=cfg.max_actions))
    return ObjectGoalFile(scan=scan, split=house.split, settings=cfg.model_dump(), episodes=episodes)


def _shortest_path(g, a: int, b: int) -> list[str]:
    path = [a]
    while path[-1] != b:
        path.append(int(g.next_hop(np.array([path[-1]]), np.array([b]))[0]))
    return [g.vp_ids[n] for n in path]


def write_episodes(dataset: Dataset, out_dir, cfg: ObjectGoalConfig = ObjectGoalConfig(),
                   scans: Sequence[str] | None = None) -> list:
    """Write ``<out_dir>/<scan>.json`` for every house (source and generated, or ``scans``)."""
    from pathlib import Path

    from pipeline.files import atomic_write_bytes

    scans = sorted(scans if scans is not None else dataset.houses())
    categories = goal_categories(dataset, cfg)
    data = EnvData.from_dataset(dataset, scans, encoder=None)
    paths = []
    for scan in scans:
        f = house_episodes(dataset, data, scan, categories, cfg)
        path = Path(out_dir) / f"{scan}.json"
        atomic_write_bytes(path, f.dumps().encode())
        paths.append(path)
    return paths


def nav_episodes(episodes: Sequence[ObjectGoalEpisode], secondary: bool = False) -> list[NavEpisode]:
    """The episodes as ``NavEnv`` episodes: goals and the views to face there."""
    out = []
    for e in episodes:
        goals = e.goals_secondary if secondary else e.goals
        out.append(NavEpisode(e.episode_id, e.scan, tuple(e.reference_path), e.heading, e.category.replace("_", " "),
                              goals=tuple(x.viewpoint for x in goals), goal_views=tuple(tuple(x.views) for x in goals),
                              goal_class=e.category_index))
    return out


def objectgoal_scores(episodes: Sequence[ObjectGoalEpisode], data: EnvData, paths: tuple[np.ndarray, np.ndarray],
                      final_views: np.ndarray, stopped: np.ndarray, actions: np.ndarray,
                      facing: bool = True, secondary: bool = False) -> dict[str, np.ndarray]:
    """Per-episode scores of finished object-goal episodes (env.paths(), env.final_views(),
    env.stopped, env.steps): TL, NE (m to the nearest goal viewpoint), SR, SPL in metres
    (l = geodesic distance, p = TL) and SSR's SPL in actions (l = optimal_actions, p = actions
    taken before STOP), and ``L5`` (1 where ``optimal_actions >= 5``). ``facing``: success needs
    a goal view at STOP (low-level agents); False is the panoramic variant."""
    g = data.graphs
    flat, lengths = paths
    final = flat[np.cumsum(lengths) - 1]
    owner = np.repeat(np.arange(len(lengths)), lengths)
    inner = np.flatnonzero(owner[1:] == owner[:-1])
    tl = np.bincount(owner[1:][inner], weights=g.dist(flat[:-1][inner], flat[1:][inner]), minlength=len(lengths))
    succ = np.zeros(len(episodes))
    ne = np.zeros(len(episodes))
    for i, e in enumerate(episodes):
        goals = e.goals_secondary if secondary else e.goals
        vp = g.vp_ids[int(final[i])]
        hit = [x for x in goals if x.viewpoint == vp]
        succ[i] = float(bool(stopped[i]) and bool(hit) and (not facing or int(final_views[i]) in hit[0].views))
        ne[i] = float(g.dist(np.full(len(goals), final[i]), g.nodes(e.scan, [x.viewpoint for x in goals])).min())
    l_m = np.array([e.geodesic_distance for e in episodes])
    l_a = np.array([e.optimal_actions for e in episodes], dtype=np.float64)
    p_a = np.maximum(np.asarray(actions, dtype=np.float64) - np.asarray(stopped, dtype=np.float64), 0.0)
    return {"TL": tl, "NE": ne, "SR": succ, "SPL": succ * l_m / np.maximum(tl, l_m),
            "SPL_actions": succ * l_a / np.maximum(p_a, l_a), "L5": (l_a >= 5).astype(np.float64)}


def score_objectgoal(episodes: Sequence[ObjectGoalEpisode], data: EnvData, paths: tuple[np.ndarray, np.ndarray],
                     final_views: np.ndarray, stopped: np.ndarray, actions: np.ndarray,
                     facing: bool = True, secondary: bool = False) -> dict[str, float]:
    """Means of ``objectgoal_scores``: SR, SPL, SPL_actions, and the same on the L >= 5 subset
    (``optimal_actions >= 5``, as SSR's Table 1)."""
    s = objectgoal_scores(episodes, data, paths, final_views, stopped, actions, facing, secondary)
    return summarise_objectgoal(s)


def summarise_objectgoal(s: dict[str, np.ndarray]) -> dict[str, float]:
    long = s["L5"] > 0
    out = {"SR": float(s["SR"].mean()), "SPL": float(s["SPL"].mean()), "SPL_actions": float(s["SPL_actions"].mean())}
    for k in ("SR", "SPL", "SPL_actions"):
        out[f"{k}_L5"] = float(s[k][long].mean()) if long.any() else math.nan
    return {**out, "episodes": len(long), "episodes_L5": int(long.sum())}
