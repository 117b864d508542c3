"""NavEnv on the tiny dataset: teachers, MatterSim's moves, batches that shrink, observations."""
import json
import math

import h5py
import numpy as np
import pytest
import torch
from scipy.sparse.csgraph import shortest_path

from schemas.layout import Dataset
from schemas.views import VIEW_ELEVATION, VIEW_HEADING, angle_feature
from stages.lib.graphlib import dataset_graph
from stages.nav.env import STOP, NavEpisode, r2r_episodes
from stages.nav.spaces import Low, make_env, rollout_teacher
from stages.nav.envdata import HALF_HFOV, EnvData, speaker_tokenizer
from stages.nav.evaluate import R2REvaluation
from stages.nav.metrics import score_paths

SPLITS = ("train", "heldout", "generated")


@pytest.fixture(scope="module")
def ds(tiny):
    return Dataset(tiny)


@pytest.fixture(scope="module")
def data(ds):
    return EnvData.from_dataset(ds)


@pytest.fixture(scope="module")
def episodes(ds):
    return {s: r2r_episodes(ds.episodes(s)) for s in SPLITS}


def walked(preds):
    return [[step[0] for step in p["trajectory"]] for p in preds]


@pytest.mark.parametrize("space", ["panoramic", "topo"])
def test_teacher_walks_the_gold_path(data, episodes, space):
    for split in SPLITS:
        eps = episodes[split]
        preds = rollout_teacher(make_env(data, space), eps)
        assert walked(preds) == [list(e.path) for e in eps], split


def test_lowlevel_teacher_walks_the_gold_path_where_moves_allow(data, episodes, ds):
    g = data.graphs
    for split in SPLITS:
        eps = episodes[split]
        env = make_env(data, "lowlevel", max_steps=200)
        preds = rollout_teacher(env, eps)
        assert env.stopped.all()
        for e, got in zip(eps, walked(preds)):
            nodes = g.nodes(e.scan, e.path)
            k = [int(np.flatnonzero(data.cand_node[a] == b)[0]) for a, b in zip(nodes[:-1], nodes[1:])]
            reachable = all(data.forward_bits[a, j] for a, j in zip(nodes[:-1], k))
            if reachable:
                assert got == list(e.path), e.instr_id
            else:  # an edge no view's FORWARD takes (a nearer neighbour is always more central)
                assert got[0] == e.path[0] and got[-1] == e.path[-1]
        ev = R2REvaluation(ds.episodes(split), g)
        assert ev.score(preds).summary["SR"] == 1.0
    assert data.edge_reachability() > 0.95


def mattersim_forward(positions, node, nbrs, heading, elevation, turn=0.0):
    """A direct transcription of MatterSim's populateNavigable + navigableLocations[1]."""
    cam = math.pi / 2 - (heading + turn)
    cam_dir = np.array([math.cos(cam), math.sin(cam)])
    best, best_key = -1, math.inf
    for n in nbrs:
        t = positions[n] - positions[node]
        horiz = np.array([t[0], t[1]])
        rel_e = math.atan2(t[2], np.linalg.norm(horiz)) - elevation
        cos = float(horiz @ cam_dir) / np.linalg.norm(horiz)
        if cos < math.cos(HALF_HFOV):
            continue
        rel_h = math.atan2(t[0] * cam_dir[1] - t[1] * cam_dir[0], t[0] * cam_dir[0] + t[1] * cam_dir[1])
        key = math.sqrt(rel_h ** 2 + rel_e ** 2)
        if key < best_key:
            best, best_key = n, key
    return best


def test_forward_and_backward_follow_mattersim(data):
    g = data.graphs
    for node in range(g.num_nodes):
        nbrs = g.neighbors(node).tolist()
        for v in range(36):
            h, e = VIEW_HEADING[v], VIEW_ELEVATION[v]
            assert data.forward[node, v] == mattersim_forward(g.positions, node, nbrs, h, e), (node, v)
            assert data.backward[node, v] == mattersim_forward(g.positions, node, nbrs, h, e, math.pi), (node, v)


def test_forward_goes_to_the_candidate_of_its_view(data):
    """From the view the candidate file gives a neighbour, FORWARD reaches it, unless another
    neighbour has the same view (the houses are flat, so elevation does not matter)."""
    assert np.abs(data.cand_elevation[data.cand_node >= 0]).max() < 1e-6
    checked = 0
    for node in range(data.graphs.num_nodes):
        k = int(data.cand_count[node])
        views = data.cand_view[node, :k] % 12
        for j in range(k):
            if (views == views[j]).sum() == 1:
                for e in range(3):
                    assert data.forward[node, 12 * e + views[j]] == data.cand_node[node, j]
                checked += 1
    assert checked > 0.8 * int(data.cand_count.sum())


def test_candidates_match_the_export_and_the_file(data, ds):
    from stages.export.trainer_files import candidates
    from stages.nav.envdata import candidate_views

    ours = candidate_views(data.graphs)
    written = json.loads(ds.candidates_path.read_text())
    assert set(written) == set(ours)
    for scan in data.graphs.scans:
        theirs = candidates(dataset_graph(ds, scan))
        for vp, entry in theirs.items():
            mine = ours[f"{scan}_{vp}"]
            assert set(mine) == set(entry)
            for nbr, val in entry.items():
                assert mine[nbr] == pytest.approx(val, abs=1e-12), (vp, nbr)


def test_lowlevel_actions(data, episodes):
    e = episodes["train"][0]
    env = make_env(data, "lowlevel", backward=True)
    obs = env.reset([e])
    v0 = int(obs.view)
    assert v0 // 12 == 1 and v0 % 12 == round((e.heading % (2 * math.pi)) / (math.pi / 6)) % 12
    obs = env.step([Low.RIGHT])
    assert int(obs.view) == 12 + (v0 + 1) % 12
    obs = env.step([Low.LEFT])
    obs = env.step([Low.LEFT])
    assert int(obs.view) == 12 + (v0 - 1) % 12
    for _ in range(2):
        obs = env.step([Low.UP])
    assert int(obs.view) // 12 == 2  # clamped
    for _ in range(3):
        obs = env.step([Low.DOWN])
    assert int(obs.view) // 12 == 0
    node, view = int(obs.node), int(obs.view)
    obs = env.step([Low.BACKWARD])
    assert int(obs.view) == view  # heading kept
    assert int(obs.node) == (data.backward[node, view] if data.backward[node, view] >= 0 else node)
    node, view = int(obs.node), int(obs.view)
    obs = env.step([Low.FORWARD])
    assert int(obs.node) == (data.forward[node, view] if data.forward[node, view] >= 0 else node)


def test_backward_needs_the_switch(data, episodes):
    env = make_env(data, "lowlevel")
    env.reset(episodes["train"][:1])
    with pytest.raises(ValueError, match="not a low-level action"):
        env.step([Low.BACKWARD])


def test_stopped_episodes_leave_the_batch(data, episodes):
    eps = episodes["train"][:6]
    env = make_env(data, "panoramic", max_steps=3)
    obs = env.reset(eps)
    assert obs.rows.tolist() == list(range(6)) and obs.keep is None
    act = env.teacher().copy()
    act[[1, 3]] = STOP
    obs2 = env.step(act)
    assert obs2.rows.tolist() == [0, 2, 4, 5]
    assert obs2.keep.tolist() == [True, False, True, False, True, True]
    hidden = torch.arange(6)[obs2.keep]  # how an agent drops the same rows of its state
    assert hidden.tolist() == obs2.rows.tolist()
    obs3 = env.step(env.teacher())
    obs4 = env.step(torch.ones(len(obs3), dtype=torch.long)) if len(obs3) else obs3
    assert len(obs4) == 0 and env.done  # max_steps 3 ends the rest
    assert env.stopped[[1, 3]].all()
    assert len(env.predictions()) == 6


def test_panoramic_observation(data, episodes, ds):
    eps = episodes["heldout"][:4]
    tok = speaker_tokenizer(ds)
    env = make_env(data, "panoramic", tokenizer=tok)
    obs = env.reset(eps)
    node, view = obs.node.numpy(), obs.view.numpy()
    with h5py.File(ds.features_path("clip"), "r") as h5:
        for r, e in enumerate(eps):
            assert np.array_equal(obs.view_feats[r].numpy(), h5[f"{e.scan}_{e.path[0]}"][()])
    assert obs.instr[0, :obs.instr_len[0]].tolist() == tok.encode(eps[0].instruction, 80)
    K = obs.cand.mask.shape[1] - 1
    assert obs.cand.feats.shape == (4, K + 1, data.features.shape[-1]) and obs.cand.angles.shape == (4, K + 1, 32)
    assert not obs.cand.feats[:, 0].any() and not obs.cand.angles[:, 0].any() and obs.cand.mask[:, 0].all()
    for r in range(4):
        n = int(data.cand_count[node[r]])
        assert obs.cand.mask[r, 1:1 + n].all() and not obs.cand.mask[r, 1 + n:].any()
        for k in range(n):
            cv = int(obs.cand.view[r, 1 + k])
            assert np.array_equal(obs.cand.feats[r, 1 + k].numpy(), data.features[node[r], cv])
            rel = data.cand_heading[node[r], k] - (view[r] % 12) * math.pi / 6
            assert np.allclose(obs.cand.angles[r, 1 + k].numpy(), angle_feature(rel, data.cand_elevation[node[r], k], 8))
    # The 36 view angles are relative to the agent's heading; elevations absolute.
    h0 = (view[0] % 12) * math.pi / 6
    assert np.allclose(obs.view_angles[0].numpy(), angle_feature(VIEW_HEADING - h0, VIEW_ELEVATION, 8), atol=1e-6)
    assert env.supervision().dist_to_goal().tolist() == pytest.approx(
        [float(data.graphs.dist(data.graphs.node(e.scan, e.path[0]), data.graphs.node(e.scan, e.path[-1]))) for e in eps])
    # Moving to a candidate faces its view (EnvDrop's make_equiv_action).
    teacher = env.teacher()
    nxt = env.step(teacher)
    assert nxt.view.tolist() == [int(obs.cand.view[r, int(teacher[r])]) for r in range(4)]


def test_topological_map_walks_over_known_edges(data, episodes):
    g = data.graphs

    def far_nodes(e):
        start, second = g.nodes(e.scan, e.path[:2])
        return sorted(set(g.neighbors(start).tolist()) - set(g.neighbors(second).tolist()) - {second})

    e = next(x for s in SPLITS for x in episodes[s] if len(x.path) >= 3 and far_nodes(x))
    start, second = (int(n) for n in g.nodes(e.scan, e.path[:2]))
    env = make_env(data, "topo")
    obs = env.reset([e])
    assert set(obs.map.node[0, 1:].tolist()) == {start} | set(g.neighbors(start).tolist())
    assert obs.map.visited[0].sum() == 1 and int(obs.map.current) == 1
    obs = env.step(env.teacher())  # to path[1]
    assert int(obs.node) == second and obs.map.visited[0].sum() == 2
    # The map's distances are shortest paths over the edges of visited nodes.
    nodes = obs.map.node[0, 1:].tolist()
    w = np.zeros((len(nodes), len(nodes)))
    for i, a in enumerate(nodes):
        for j, b in enumerate(nodes):
            if (a in (start, second) or b in (start, second)) and g.adjacent(a, b):
                w[i, j] = g.dist(a, b)
    assert np.allclose(obs.map.dist[0, 1:, 1:].numpy(), shortest_path(w, directed=False))
    # A node seen from the start only: reaching it walks back through the start.
    far = far_nodes(e)[0]
    slot = obs.map.node[0].tolist().index(far)
    d_map = float(obs.map.dist[0, int(obs.map.current), slot])
    assert d_map == pytest.approx(float(g.dist(second, start) + g.dist(start, far)))
    obs = env.step([slot])
    assert env.trajectories()[0][-3:] == [g.vp_ids[second], g.vp_ids[start], g.vp_ids[far]]
    flat, lengths = env.paths()
    tl = score_paths(g, flat, lengths, flat, lengths)["TL"][0]
    assert tl == pytest.approx(float(g.dist(start, second)) + d_map)  # every edge walked counts


def test_random_actions_make_valid_predictions(data, episodes, ds):
    rng = np.random.default_rng(0)
    for space in ("panoramic", "lowlevel", "topo"):
        eps = episodes["heldout"]
        env = make_env(data, space)
        obs = env.reset(eps)
        while len(obs):
            if space == "lowlevel":
                act = rng.integers(0, 6, len(obs))
            else:
                mask = (obs.cand.mask if space == "panoramic" else obs.map.mask).numpy()
                act = np.array([rng.choice(np.flatnonzero(m)) for m in mask])
            obs = env.step(act)
        result = R2REvaluation(ds.episodes("heldout"), data.graphs).score(env.predictions())
        assert len(result.instr_ids) == len(eps)


def test_object_goal_teacher_faces_the_goal(data, episodes):
    g = data.graphs
    e = episodes["train"][0]
    goal = e.path[-1]
    views = (3, 4)
    env = make_env(data, "lowlevel", max_steps=200)
    ep = NavEpisode("og", e.scan, e.path, e.heading, goals=(goal,), goal_views=(views,))
    rollout_teacher(env, [ep])
    assert env.trajectories()[0][-1] == goal and int(env.final_views()[0]) in views and env.stopped[0]
    assert g.vp_ids[int(env.node[0])] == goal


def test_view_block():
    from stages.nav.spaces import view_block

    assert view_block(12).tolist() == [11, 0, 1, 23, 12, 13, 35, 24, 25]  # level, heading 0
    assert view_block(np.array([35])).tolist() == [[22, 23, 12, 34, 35, 24, 34, 35, 24]]  # looking up: clamped


def test_walk_back_counts_every_edge(data, episodes):
    g = data.graphs
    e = next(x for x in episodes["train"] if len(x.path) >= 4)
    env = make_env(data, "panoramic")
    obs = env.reset([e])
    for _ in range(3):
        obs = env.step(env.teacher())
    start = g.node(e.scan, e.path[0])
    obs = env.walk([start])
    assert int(obs.node) == start and int(obs.step) == 3 and obs.keep.tolist() == [True]
    assert env.trajectories()[0] == list(e.path[:4]) + list(e.path[:3])[::-1]
    assert not hasattr(make_env(data, "lowlevel"), "walk")  # only the panoramic space walks
