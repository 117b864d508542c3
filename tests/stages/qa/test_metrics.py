"""QA metrics on hand-made cases."""
import numpy as np
import pytest

from stages.qa import metrics as m


def test_adjusted_rand_index():
    assert m.adjusted_rand_index([0, 0, 1, 1], [5, 5, 7, 7]) == pytest.approx(1.0)  # labels renamed
    assert m.adjusted_rand_index([0, 0, 1, 1], [0, 0, 1, 2]) == pytest.approx(4 / 7)  # sklearn's documented 0.57
    assert m.adjusted_rand_index([0, 0, 0, 1, 1, 1], [0, 1, 0, 1, 0, 1]) < 0  # worse than chance


def test_purity():
    assert m.purity(["a", "a", "b", "b"], [0, 0, 0, 1]) == pytest.approx(0.75)
    assert m.purity(["a", "b", "c"], [0, 1, 2]) == 1.0


def _valid(rooms: list[list[str]], key_nodes: list[str]) -> dict:
    """A rooms record that passes the rooms schema (key nodes outrank every room member)."""
    from schemas.rooms import RoomsFile

    betweenness = {vp: 0.9 for vp in key_nodes} | {vp: 0.1 for room in rooms for vp in room}
    n = len(betweenness)
    return RoomsFile(scan="h", key_node_fraction=len(key_nodes) / n, betweenness=betweenness,
                     key_nodes=key_nodes, rooms=rooms).model_dump(mode="json")


def test_partition_statistics_against_truth():
    part = _valid([["v0", "v2"], ["v3", "v4"]], ["v1"])
    truth = {"v0": 1, "v1": 1, "v2": 1, "v3": 2, "v4": 1}
    s = m.partition_statistics([(part, truth)])
    assert s["purity"] == pytest.approx(0.75) and s["key_node_fraction"] == pytest.approx(0.2) and s["rooms_per_house"] == 2


def test_key_node_fraction_counts_every_viewpoint():
    """A valid 10% partition (1 key node of 10 viewpoints) reports 0.10, not 1/9."""
    part = _valid([[f"v{i}" for i in range(1, 10)]], ["v0"])
    assert m.partition_statistics([(part, {})])["key_node_fraction"] == pytest.approx(0.1)


def test_instruction_measures():
    texts = ["Walk past the coffee table.", "walk past the  coffee table.", "Stop by the table in the kitchen."]
    top = dict(m.landmark_counts(texts, ["table", "coffee table", "kitchen"]))
    assert top == {"coffee table": 2, "table": 1, "kitchen": 1}
    s = m.instruction_statistics(texts, ["table"])
    assert s["duplicate_rate"] == pytest.approx(1 / 3) and s["mean_words"] == pytest.approx(17 / 3)  # 5 + 5 + 7 words


def test_r2r_comparison_at_the_same_size():
    ref = {"sizes": {"2": {"vocabulary": 9.0}, "10": {"vocabulary": 40.0}},
           "unigrams": {"walk": 2, "left": 1}, "bigrams": {"walk left": 1}, "bigram_total": 2}
    out = m.r2r_comparison(["walk left", "walk left", "walk right"], np.random.default_rng(0), ref)
    assert out["same_size"]["n"] == 2 and out["same_size"]["r2r"] == {"vocabulary": 9.0}
    # unigrams: corpus walk 3, left 2, right 1 against R2R walk 2, left 1
    assert 0 < out["js_unigram"] < 1
    assert 0 < out["js_bigram"] < 1


def test_shipped_r2r_reference_table():
    ref = m.r2r_language()
    assert ref["sizes"]["14039"]["instructions"] == 14039
    assert 2000 < ref["sizes"]["14039"]["vocabulary"] < 3500
    assert ref["human_val_unseen"]["bleu4"] > ref["most_common_train_instruction_val_unseen"]["bleu4"]


def test_graph_statistics():
    from stages.lib.graphlib import Graph

    g = Graph.from_edges(["a", "b", "c"], [("a", "b", 2.0), ("b", "c", 4.0)])
    s = m.graph_statistics([g])
    assert (s["mean_edge_m"], s["median_edge_m"], s["mean_degree"], s["connected_fraction"]) == (3.0, 3.0, 4 / 3, 1.0)
