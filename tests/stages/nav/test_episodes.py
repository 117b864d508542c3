"""Object-goal episodes (docs/validation.md section 4) on the tiny dataset: rules, schema, scoring."""
import json
from collections import deque

import numpy as np
import pytest

from schemas.errors import DataError
from schemas.layout import Dataset
from schemas.objectgoal import ObjectGoalFile
from schemas.views import N_VIEWS
from stages.nav.spaces import make_env
from stages.nav.envdata import EnvData
from stages.nav.episodes import (NOT_GOALS, ObjectGoalConfig, goal_categories, house_episodes, nav_episodes,
                                      score_objectgoal, write_episodes)

# The tiny profile has 2 train houses and 1 held-out house.
CFG = ObjectGoalConfig(min_train_houses=1, min_heldout_houses=1, per_category=6, per_category_heldout=4)


@pytest.fixture(scope="module")
def setup(tiny):
    ds = Dataset(tiny)
    data = EnvData.from_dataset(ds, encoder=None)
    cats = goal_categories(ds, CFG)
    files = {s: house_episodes(ds, data, s, cats, CFG) for s in ds.houses()}
    return ds, data, cats, files


def test_goal_classes(setup):
    ds, _, cats, files = setup
    assert cats and not set(cats) & NOT_GOALS
    strict = goal_categories(ds, ObjectGoalConfig())  # needs 5 train houses: none in the tiny profile
    assert strict == []
    splits = {f.split for f in files.values()}
    assert splits == {"train", "heldout", "generated"}
    assert all(f.episodes for f in files.values())


def test_episodes_follow_the_rules(setup):
    ds, data, _, files = setup
    g = data.graphs
    for scan, f in files.items():
        house = ds.house(scan)
        objects = {o.id: o for o in house.objects}
        vps = {v.id: v for v in house.viewpoints}
        per = CFG.per_category_heldout if f.split == "heldout" else CFG.per_category
        counts = {}
        for e in f.episodes:
            counts[e.category] = counts.get(e.category, 0) + 1
            for goal in e.goals:
                vp = vps[goal.viewpoint]
                for k in goal.views:  # each goal view sees an instance of the class within 1.5 m
                    seen = [objects[i] for i in vp.views[k] if objects[i].mpcat40 == e.category]
                    assert any(np.linalg.norm(np.subtract(o.center, vp.position)) <= 1.5 for o in seen)
            assert {x.viewpoint for x in e.goals} <= {x.viewpoint for x in e.goals_secondary}
            start = g.node(scan, e.start)
            d = [float(g.dist(start, g.node(scan, x.viewpoint))) for x in e.goals]
            assert min(d) >= 3.0 and e.geodesic_distance == pytest.approx(min(d))
            path = g.nodes(scan, e.reference_path)
            assert g.adjacent(path[:-1], path[1:]).all()
            assert float(g.dist(path[:-1], path[1:]).sum()) == pytest.approx(e.geodesic_distance)
            assert round(e.heading / (np.pi / 6)) * (np.pi / 6) == pytest.approx(e.heading)
        assert all(c <= per for c in counts.values())


def bfs_actions(data, scan, e):
    """Fewest LEFT/RIGHT/UP/DOWN/FORWARD actions to a success state, by breadth-first search."""
    g = data.graphs
    goal = {(g.node(scan, x.viewpoint), v) for x in e.goals for v in x.views}
    start = (g.node(scan, e.start), 12 + int(round(e.heading / (np.pi / 6))) % 12)
    seen, queue = {start: 0}, deque([start])
    while queue:
        node, view = queue.popleft()
        if (node, view) in goal:
            return seen[(node, view)]
        h, el = view % 12, view // 12
        nxt = [(node, 12 * el + (h - 1) % 12), (node, 12 * el + (h + 1) % 12), (node, 12 * min(el + 1, 2) + h),
               (node, 12 * max(el - 1, 0) + h)]
        if data.forward[node, view] >= 0:
            nxt.append((int(data.forward[node, view]), view))
        for s in nxt:
            if s not in seen:
                seen[s] = seen[(node, view)] + 1
                queue.append(s)
    return None


def test_optimal_action_counts(setup):
    _, data, _, files = setup
    for scan, f in files.items():
        for e in f.episodes[:10]:
            assert e.optimal_actions == bfs_actions(data, scan, e), e.episode_id


def test_schema_round_trip_and_errors(setup, tmp_path):
    ds, _, _, files = setup
    paths = write_episodes(ds, tmp_path, CFG)
    assert len(paths) == len(files)
    for p in paths:
        back = ObjectGoalFile.load(p)
        assert back == files[back.scan]
    raw = json.loads(paths[0].read_text())
    raw["episodes"][1]["reference_path"] = raw["episodes"][1]["reference_path"][1:]
    paths[0].write_text(json.dumps(raw))
    with pytest.raises(DataError) as err:
        ObjectGoalFile.load(paths[0])
    assert err.value.record == "episodes[1]" and "reference_path" in err.value.message


def run(data, episodes, policy, **env_args):
    env = make_env(data, "lowlevel", max_steps=episodes[0].max_actions, **env_args)
    nav = nav_episodes(episodes)
    obs = env.reset(nav)
    rng = np.random.default_rng(0)
    while len(obs):
        obs = env.step(env.teacher() if policy == "teacher" else rng.integers(1, 6, len(obs)))
    return env


def test_scores(setup):
    _, data, _, files = setup
    eps = [e for f in files.values() for e in f.episodes]
    env = run(data, eps, "teacher")
    s = score_objectgoal(eps, data, env.paths(), env.final_views(), env.stopped, env.steps)
    assert s["SR"] == 1.0 and s["episodes"] == len(eps)
    assert s["SPL"] == pytest.approx(1.0, abs=0.01)  # the teacher walks shortest paths (round edges no move takes) ...
    assert 0.5 < s["SPL_actions"] <= 1.0   # ... which need not be the fewest actions
    walk = run(data, eps, "random")
    r = score_objectgoal(eps, data, walk.paths(), walk.final_views(), walk.stopped, walk.steps)
    assert r["SR"] == 0.0  # a random walk never calls STOP here
    oracle = run(data, eps, "random", stop_on_success=True)
    o = score_objectgoal(eps, data, oracle.paths(), oracle.final_views(), oracle.stopped, oracle.steps)
    assert 0.0 < o["SR"] < 1.0  # "without DONE": stopped on reaching a success state
    assert o["episodes_L5"] == sum(e.optimal_actions >= 5 for e in eps)


def test_facing_matters(setup):
    _, data, _, files = setup
    eps = [e for f in files.values() for e in f.episodes][:20]
    env = run(data, eps, "teacher")
    views = env.final_views()
    turned = (views // 12) * 12 + (views % 12 + 6) % 12  # look the other way before scoring
    wrong = score_objectgoal(eps, data, env.paths(), turned, env.stopped, env.steps)
    panoramic = score_objectgoal(eps, data, env.paths(), turned, env.stopped, env.steps, facing=False)
    assert wrong["SR"] < 1.0 and panoramic["SR"] == 1.0
    assert all(len(x.views) < N_VIEWS for e in eps for x in e.goals)
