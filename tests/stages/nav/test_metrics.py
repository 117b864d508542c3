"""Every metric on episodes worked out by hand (the ``tee`` house), the variants, and the intervals."""
import math

import numpy as np
import pytest

from stages.lib.graphlib import Graph
from stages.nav.graphs import NavGraphs
from stages.nav.metrics import (MetricOptions, collapse_repeats, hierarchical_bootstrap, paired_difference,
                                     score_paths, seed_t_interval)
from tests.stages.nav.conftest import tee_connectivity

E1 = math.exp(-1)


@pytest.fixture(scope="module")
def tee():
    return NavGraphs({"tee": Graph.from_connectivity(tee_connectivity())})


def score(graphs, pred, ref, **options):
    n = lambda path: graphs.nodes("tee", path)  # noqa: E731
    out = score_paths(graphs, n(pred), [len(pred)], n(ref), [len(ref)], MetricOptions(**options))
    return {k: float(v[0]) for k, v in out.items()}


def cls_of(coverage, ref_len, pred_len):
    epl = coverage * ref_len
    return coverage * epl / (epl + abs(epl - pred_len))


def test_the_excluded_viewpoint_is_not_in_the_graph(tee):
    assert sorted(tee.vp_ids) == ["a", "b", "c", "e"]
    assert tee.dist(tee.node("tee", "e"), tee.node("tee", "c")) == pytest.approx(7.0)


def test_exact_path_scores_one(tee):
    s = score(tee, ["a", "b", "c"], ["a", "b", "c"])
    assert s["TL"] == 6.0 and s["NE"] == 0.0
    for m in ("SR", "OSR", "SPL", "nDTW", "sDTW", "CLS"):
        assert s[m] == 1.0, m


def test_stopping_exactly_three_metres_short_fails(tee):
    # b is 3.000 m from the goal c: success needs NE < 3 m (every trainer's strict test).
    s = score(tee, ["a", "b"], ["a", "b", "c"])
    assert s["NE"] == 3.0 and s["TL"] == 3.0
    assert s["SR"] == 0.0 and s["OSR"] == 0.0 and s["SPL"] == 0.0 and s["sDTW"] == 0.0
    # DTW([a, b], [a, b, c]) = 3 (b against c), M = 3.
    assert s["DTW"] == 3.0 and s["nDTW"] == pytest.approx(math.exp(-3 / 9))
    assert s["CLS"] == pytest.approx(cls_of((1 + 1 + E1) / 3, 6.0, 3.0))
    # google's r4r counts d <= 3 m as success in sDTW.
    le = score(tee, ["a", "b"], ["a", "b", "c"], sdtw_success="le")
    assert le["sDTW"] == pytest.approx(math.exp(-1 / 3)) and le["SR"] == 0.0


def test_a_detour(tee):
    s = score(tee, ["a", "b", "e", "b", "c"], ["a", "b", "c"])
    assert s["TL"] == 14.0 and s["NE"] == 0.0 and s["SR"] == 1.0
    assert s["SPL"] == pytest.approx(6 / 14)
    # By hand: D[5][3] = 4 (the walk to e costs d(e, b) = 4 against reference b, once).
    assert s["DTW"] == pytest.approx(4.0) and s["nDTW"] == pytest.approx(math.exp(-4 / 9))
    assert s["sDTW"] == pytest.approx(math.exp(-4 / 9))
    # Every reference node is visited (coverage 1); LS = 6 / (6 + |6 - 14|).
    assert s["CLS"] == pytest.approx(6 / 14)


def test_stop_at_the_start(tee):
    s = score(tee, ["a"], ["a", "b", "c"])
    assert s["TL"] == 0.0 and s["NE"] == 6.0 and s["OSR"] == 0.0 and s["SPL"] == 0.0
    assert s["DTW"] == 9.0 and s["nDTW"] == pytest.approx(E1)
    coverage = (1 + E1 + math.exp(-2)) / 3
    assert s["CLS"] == pytest.approx(coverage / 2)  # EPL / (EPL + EPL)


def test_passing_the_goal_counts_for_oracle_success_only(tee):
    s = score(tee, ["e", "b", "a", "b", "c"], ["e", "b", "a"])
    assert s["NE"] == 6.0 and s["SR"] == 0.0 and s["OSR"] == 1.0


def test_an_r4r_style_reference_and_the_spl_reference_variant(tee):
    ref = ["a", "b", "e", "b", "c"]  # two joined shortest paths, 14 m; shortest a-c is 6 m
    follow = score(tee, ref, ref)
    assert follow["nDTW"] == 1.0 and follow["CLS"] == pytest.approx(1.0) and follow["SR"] == 1.0
    assert follow["SPL"] == pytest.approx(6 / 14)  # EnvDrop: L = d(start, goal)
    assert score(tee, ref, ref, spl_reference="path")["SPL"] == 1.0  # DUET: L = length of R
    short = score(tee, ["a", "b", "c"], ref)
    assert short["SPL"] == 1.0
    assert short["nDTW"] == pytest.approx(math.exp(-4 / 15))  # DTW is symmetric: 4 again, M = 5
    coverage = (4 + math.exp(-4 / 3)) / 5
    assert short["CLS"] == pytest.approx(cls_of(coverage, 14.0, 6.0))


def test_repeated_viewpoints_change_steps_and_dtw_only(tee):
    ref = ["a", "b", "c"]
    pred = ["a", "b", "b", "b", "c", "c"]
    collapsed, raw = score(tee, pred, ref), score(tee, pred, ref, collapse_repeats=False)
    assert collapsed["steps"] == raw["steps"] == 5
    for m in ("TL", "NE", "SR", "OSR", "SPL", "CLS"):
        assert collapsed[m] == raw[m], m
    assert collapsed["DTW"] == 0.0 and raw["DTW"] == 0.0  # repeats on the reference cost 0 here
    lost = ["a", "a", "e", "e"]  # but repeats away from the reference are paid for each time
    assert score(tee, lost, ref, collapse_repeats=False)["DTW"] > score(tee, lost, ref)["DTW"]


def test_collapse_repeats_on_ragged_paths():
    flat, lengths = collapse_repeats(np.array([1, 1, 2, 2, 2, 3, 3, 4, 4]), np.array([5, 1, 3]))
    assert flat.tolist() == [1, 2, 3, 3, 4] and lengths.tolist() == [2, 1, 2]


def test_spl_floor_when_start_is_goal(tee):
    assert score(tee, ["a"], ["a"])["SPL"] == 0.0  # EnvDrop's 0.01 floor: 0 / 0.01
    assert math.isnan(score(tee, ["a"], ["a"], spl_floor=0.0)["SPL"])  # MP3DSim HEAD: 0 / 0


def test_many_episodes_at_once_match_one_at_a_time(tee):
    rng = np.random.default_rng(0)
    nodes = list("abce")
    adj = {"a": "b", "b": "ace", "c": "b", "e": "b"}
    preds, refs = [], []
    for _ in range(50):
        walk = [rng.choice(nodes)]
        for _ in range(rng.integers(0, 8)):
            walk.append(rng.choice(list(adj[walk[-1]])))
        preds.append(walk)
        ends = [["b", "c"], ["b"], ["b", "e"], ["b", "a"]]
        refs.append([walk[0], *ends[rng.integers(len(ends))]] if walk[0] != "b" else ["b", "c"])
    flat = lambda ps: tee.nodes("tee", [v for p in ps for v in p])  # noqa: E731
    batch = score_paths(tee, flat(preds), [len(p) for p in preds], flat(refs), [len(r) for r in refs])
    for i, (p, r) in enumerate(zip(preds, refs)):
        one = score(tee, p, r)
        for m, v in one.items():
            assert batch[m][i] == v, (m, i)


def test_bootstrap_of_a_constant_is_the_constant():
    iv = hierarchical_bootstrap(np.full((3, 40), 0.25), ["h%d" % (k % 4) for k in range(40)], n_boot=500)
    assert iv.mean == iv.lo == iv.hi == 0.25


def test_houses_are_the_clusters():
    # Four houses of 100 episodes, all successes in two houses and failures in the others: the
    # house-cluster interval is wide; an interval that resampled episodes would be narrow.
    houses = np.repeat(["a", "b", "c", "d"], 100)
    values = np.repeat([1.0, 1.0, 0.0, 0.0], 100)
    iv = hierarchical_bootstrap(values, houses, n_boot=4000)
    assert iv.mean == 0.5
    assert iv.lo <= 0.25 and iv.hi >= 0.75
    episode_level = hierarchical_bootstrap(values, np.arange(400), n_boot=4000)
    assert episode_level.hi - episode_level.lo < 0.15


def test_seeds_are_resampled():
    houses = np.repeat(["a", "b"], 50)
    seeds = np.stack([np.full(100, v) for v in (0.1, 0.5, 0.9)])
    iv = hierarchical_bootstrap(seeds, houses, n_boot=4000)
    assert iv.mean == pytest.approx(0.5) and iv.lo < 0.3 and iv.hi > 0.7


def test_paired_difference():
    rng = np.random.default_rng(1)
    houses = np.repeat(["h%d" % k for k in range(11)], 30)
    house_effect = np.repeat(rng.uniform(0, 1, 11), 30)
    base = np.stack([house_effect + rng.normal(0, 0.05, len(houses)) for _ in range(3)])
    better = base + 0.1
    d = paired_difference(better, base, houses, n_boot=4000)
    assert d.mean == pytest.approx(0.1) and 0.05 < d.lo < 0.1 < d.hi < 0.15 and d.p < 0.01
    # Pairing matters: the house effects cancel, so the interval is far narrower than either mean's.
    single = hierarchical_bootstrap(base, houses, n_boot=4000)
    assert d.hi - d.lo < (single.hi - single.lo) / 3
    same = paired_difference(base, base, houses, n_boot=2000)
    assert same.mean == 0.0 and same.p == 1.0


def test_seed_t_interval():
    iv = seed_t_interval([1.0, 2.0, 3.0])
    assert iv.mean == 2.0 and iv.hi - 2.0 == pytest.approx(4.302652729911275 / math.sqrt(3))
    assert seed_t_interval([0.4]).lo == 0.4


def test_google_r4r_doctests():
    """google-research r4r dtw.py / cls.py doctests on nx.grid_graph([3, 4]) (unit edges).
    cls.py's doctest calls ``cls(reference, prediction)``, arguments swapped relative to its
    signature (prediction, reference): its 0.8199 is for P = its "reference", R = its "prediction"."""
    name = lambda i, j: f"n{i}x{j}"  # noqa: E731
    nodes = [(i, j) for i in range(4) for j in range(3)]
    edges = [(name(*a), name(*b), 1.0) for a in nodes for b in nodes if a < b and abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1]
    graphs = NavGraphs({"grid": Graph.from_edges([name(*n) for n in nodes], edges)})

    def one(pred, ref, **kw):
        p, r = [name(*x) for x in pred], [name(*x) for x in ref]
        out = score_paths(graphs, graphs.nodes("grid", p), [len(p)], graphs.nodes("grid", r), [len(r)],
                          MetricOptions(**kw))
        return {k: float(v[0]) for k, v in out.items()}

    prediction = [(0, 0), (1, 0), (2, 0), (3, 0)]
    reference = [(0, 0), (1, 0), (2, 1), (3, 2)]
    s = one(prediction, reference, sdtw_success="le")
    assert s["DTW"] == pytest.approx(3.0) and s["nDTW"] == pytest.approx(0.77880078307140488)
    assert s["sDTW"] == pytest.approx(0.77880078307140488)  # d(p_T, g) = 2 <= 3
    assert one(prediction[:2], reference, sdtw_success="le")["sDTW"] == pytest.approx(0.0)
    ref = [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (3, 2)]
    assert one(ref, ref)["CLS"] == pytest.approx(1.0)
    assert one(ref, [(0, 0), (0, 1), (1, 1), (2, 1), (3, 1), (3, 2)])["CLS"] == pytest.approx(0.81994915125863865)
    assert one(ref, [(0, 1), (1, 1), (2, 1), (3, 1)])["CLS"] == pytest.approx(0.44197196102702557)
