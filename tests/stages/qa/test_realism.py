"""The realism section: its statistics on hand-made graphs and instructions, the section on a
hand-made dataset, and the shipped reference against the public files it was computed from."""
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from schemas.r2r import R2REpisode
from stages.lib.graphlib import Graph
from stages.qa.sections import realism as rs

REPO = Path(__file__).resolve().parents[3]


def _graph(points: dict[str, tuple[float, float, float]], edges: list[tuple[str, str]]) -> Graph:
    ids = list(points)
    pos = np.array([points[v] for v in ids], dtype=np.float64)
    return Graph.from_edges(ids, [(a, b, math.dist(points[a], points[b])) for a, b in edges], positions=pos)


def _episode(scan: str, path: list[str], distance: float, *texts: str, path_id: int = 0) -> R2REpisode:
    return R2REpisode(path_id=path_id, scan=scan, path=path, heading=0.0, distance=distance, instructions=list(texts))


def test_a_house_spans_more_than_two_metres_and_an_edge_climbs():
    two_levels = _graph({"a": (0, 0, 1.5), "b": (2, 0, 2.1), "c": (4, 0, 4.5)}, [("a", "b"), ("b", "c")])
    flat = _graph({"a": (0, 0, 1.5), "b": (2, 0, 1.9), "c": (4, 0, 3.5)}, [("a", "b"), ("b", "c")])
    s = rs.height_statistics([two_levels, flat])
    # two_levels: 3 m between its lowest and highest viewpoint; flat: exactly 2 m, which does not span.
    assert (s["houses"], s["houses_spanning"]) == (2, 1)
    # Climbing edges: 0.6 m (a-b) and 2.4 m (b-c) in the first house, 1.6 m (b-c) in the second; 0.4 m (a-b) not.
    assert (s["edges"], s["edges_climbing"]) == (4, 3)


def test_an_edge_climbing_just_half_a_metre_is_not_counted_and_each_edge_counts_once():
    g = _graph({"a": (0, 0, 0.0), "b": (1, 0, 0.5), "c": (2, 0, 1.2)}, [("a", "b"), ("b", "c"), ("a", "c")])
    s = rs.height_statistics([g])
    assert (s["edges"], s["edges_climbing"]) == (3, 2)  # b-c 0.7 m, a-c 1.2 m; a-b exactly 0.5 m is not


def test_graph_shape():
    small = _graph({"a": (0, 0, 0), "b": (2, 0, 0)}, [("a", "b")])
    big = _graph({"a": (0, 0, 0), "b": (3, 0, 0), "c": (3, 4, 0), "d": (9, 9, 0)}, [("a", "b"), ("b", "c")])
    s = rs.shape_statistics([small, big, small])
    assert (s["viewpoints_median"], s["viewpoints_min"], s["viewpoints_max"]) == (2.0, 2, 4)
    assert s["mean_degree"] == pytest.approx((2 + 2 + 4 + 0) / 8)  # d has no edge and counts as degree 0
    assert s["mean_edge_m"] == pytest.approx((2 + 3 + 4 + 2) / 4)
    assert rs.shape_statistics([]) == {"houses": 0}


def test_stairs_and_places_are_whole_words():
    texts = [
        "Walk up the stairs and stop.",            # stairs
        "Go past the stairway, then turn left.",   # stairs
        "Take two steps down into the den.",       # stairs: "steps"
        "Head UPSTAIRS to the landing.",           # stairs, whatever the case
        "Step into the kitchen and wait.",         # not stairs: "step" alone is the verb
        "Avoid a misstep by the doorstep.",        # not stairs: parts of words
        "Go outside onto the patio by the pools.",  # outside, patio, pool (plural)
        "Wait in the garage-side hall on the porch.",  # split on the hyphen: garage; porch
        "Walk past the balconies.",                # balcony (plural)
        "Walk on until you reach the sink.",       # until
        "Go on till the end; untill is a typo.",   # till; not "untill"
    ]
    c = rs.mentions(texts)
    assert c == {"stairs": 4, "outside": 1, "patio": 1, "balcony": 1, "pool": 1, "porch": 1, "garage": 1, "until": 2}
    assert "step" not in rs.STAIR_WORDS and {"stairs", "steps", "staircase", "stairway"} <= set(rs.STAIR_WORDS)


def test_vocabulary_is_the_tokenizers_words_without_punctuation():
    # walk, left, then, right, the, man's, chair: case folded, punctuation dropped, "man's" one word
    assert rs.vocabulary(["Walk left.", "walk LEFT, then right!", "the man's chair"]) == 7
    assert rs.vocabulary([]) == 0


def test_vocabulary_at_interpolates_log_log_and_knows_its_range():
    curve = {"100": 100.0, "10000": 1000.0, "1000": 400.0}
    assert rs.vocabulary_at(curve, 1000) == 400.0
    assert rs.vocabulary_at(curve, 100) == 100.0
    assert rs.vocabulary_at(curve, 10000) == 1000.0
    assert rs.vocabulary_at(curve, 316) == pytest.approx(math.exp(math.log(100) + math.log(3.16) / math.log(10) * math.log(4)))
    assert rs.vocabulary_at(curve, 50) is None and rs.vocabulary_at(curve, 20000) is None


def test_vocabulary_curve_stops_at_the_corpus_size():
    texts = [f"word{i} common" for i in range(50)]
    curve = rs.vocabulary_curve(texts, (10, 30, 100), np.random.default_rng(0), subsets=3)
    assert curve == {"10": 11.0, "30": 31.0, "50": 51.0}


def test_path_and_world_statistics():
    eps = [_episode("h", ["a", "b", "c", "d"], 6.0, "one two three", "one two"),
           _episode("h", ["a", "b", "c", "d", "e", "f"], 10.0, "a b c d", path_id=1)]
    s = rs.path_statistics(eps)
    assert (s["paths"], s["instructions"], s["path_nodes_min"], s["path_nodes_max"]) == (2, 3, 4, 6)
    assert (s["path_nodes_mean"], s["path_m_mean"], s["words_mean"]) == (5.0, 8.0, 3.0)
    houses = [{"rooms": [{"type": "kitchen"}, {"type": "bedroom"}], "objects": [{"category": "sofa"}, {"category": "sofa"}]},
              {"rooms": [{"type": "kitchen"}], "objects": [{"category": "piano"}]}]
    w = rs.world_statistics(houses)
    assert (w["room_types"], w["room_type_names"], w["object_names"], w["objects"]) == (2, ["bedroom", "kitchen"], 2, 3)


def _report(seed_texts: list[str]):
    """A Report over a hand-made dataset: one train house on two levels, one held-out house."""
    from stages.qa.builder import Report, ReportData

    g_train = _graph({"a": (0, 0, 1.5), "b": (2, 0, 1.5), "c": (3, 0, 3.0), "d": (3, 2, 4.5)},
                     [("a", "b"), ("b", "c"), ("c", "d")])
    g_held = _graph({"x": (0, 0, 1.5), "y": (2, 0, 1.5)}, [("x", "y")])
    houses = {"t": {"split": "train", "rooms": [{"type": "kitchen"}, {"type": "stairs"}],
                    "objects": [{"category": "sofa"}, {"category": "piano"}, {"category": "sofa"}]},
              "v": {"split": "heldout", "rooms": [{"type": "garage"}], "objects": [{"category": "car"}]}}
    eps = [_episode("t", ["a", "b", "c", "d"], 2.0 + math.dist((2, 0, 1.5), (3, 0, 3.0)) + 2.5, *seed_texts),
           _episode("v", ["x", "y"], 2.0, "go outside to the garage", path_id=1)]
    data = ReportData(ds=None, scans=["t", "v"], houses=houses, rooms={}, split={"t": "train", "v": "heldout"},
                      graphs={"t": g_train, "v": g_held}, exported={}, source_eps=eps, generated_eps=[], manifest={})
    return Report(data, params=None, encoder="clip", seed=0, device="cpu")


def test_the_section_compares_the_train_houses_with_the_reference():
    from stages.qa import report as html

    r = _report(["Walk up the stairs to the piano.", "Go up the steps and stop by the sofa."])
    sec = rs.build(r)
    run = r.metrics["realism"]["run"]
    assert (run["houses"], run["houses_spanning"], run["edges"], run["edges_climbing"]) == (1, 1, 3, 2)
    assert run["mentions"]["stairs"] == 2 and run["mentions"]["garage"] == 0  # the held-out house is not counted
    assert (run["room_types"], run["object_names"], run["objects"]) == (2, 2, 3)
    assert run["same_size"]["n"] == 2 and run["same_size"]["r2r"] is None  # R2R's table starts at 10 instructions
    rows = {row[0]: row[1:] for row in sec["tables"][0]["rows"]}
    ref = rs.reference()
    assert rows["houses spanning more than 2 m of height"] == [
        "1 of 1 (100.0%)", f"{ref['mp3d']['houses_spanning']} of {ref['mp3d']['houses']} (66.7%)"]
    assert rows["instructions mentioning stairs or steps"][0] == "100.0% (2 of 2)"
    assert rows["instructions mentioning stairs or steps"][1].startswith("41.6%")
    assert any(rs.REFERENCE_NAME in n and "scripts/reference_stats.py" in n for n in sec["notes"])
    page = html.render_html({"title": "t", "header": [], "sections": [sec]})
    assert "Realism against Matterport3D and R2R" in page and "41.6%" in page


def test_the_section_compares_vocabulary_at_the_same_number_of_instructions():
    r = _report([f"walk to room{i} and stop" for i in range(40)])
    rs.build(r)
    same = r.metrics["realism"]["run"]["same_size"]
    assert same["n"] == 40 and same["run"] == 44
    curve = rs.reference()["r2r_train"]["vocabulary_at"]
    assert curve["30"] < same["r2r"] < curve["100"]


def test_a_dataset_without_train_houses_says_so():
    r = _report(["walk"])
    r.data.split = {"t": "heldout", "v": "heldout"}
    assert "No train houses" in rs.build(r)["absent"] and r.metrics["realism"] == {}


def test_the_shipped_reference_is_small_and_names_its_sources():
    assert rs.REFERENCE.stat().st_size < 10_000
    ref = rs.reference()
    assert ref["script"] == "scripts/reference_stats.py"
    assert all(len(s["sha256"]) == 64 for s in ref["sources"])
    assert ref["definitions"]["mention_words"]["stairs"] == list(rs.STAIR_WORDS)


def test_the_script_reproduces_the_shipped_reference(shared_data):
    spec = importlib.util.spec_from_file_location("reference_stats", REPO / "scripts" / "reference_stats.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    computed = json.loads(json.dumps(mod.compute(shared_data)))
    assert computed == json.loads(rs.REFERENCE.read_text())
    # The table (issue 39), from the same files.
    mp, r2 = computed["mp3d"], computed["r2r_train"]
    assert (mp["houses_spanning"], mp["houses"], mp["edges_climbing"], mp["edges"]) == (60, 90, 1108, 21468)
    assert (mp["viewpoints_median"], mp["viewpoints_min"], mp["viewpoints_max"]) == (102, 8, 348)
    assert round(mp["mean_degree"], 2) == 4.06 and round(mp["mean_edge_m"], 2) == 2.27
    assert round(r2["mentions"]["stairs"] / r2["instructions"], 3) == 0.416
    assert (r2["path_nodes_min"], r2["path_nodes_max"], round(r2["path_m_mean"], 1), round(r2["words_mean"], 1)) == (4, 7, 9.9, 26.3)
    assert (computed["reverie"]["object_names"], computed["reverie"]["objects"], mp["region_codes"]) == (1325, 21863, 31)


def test_a_changed_reference_file_redoes_the_report(tmp_path, monkeypatch):
    """The QA stage's key covers the shipped reference figures by content."""
    from pipeline.config import load_config
    from stages.qa.stage import QAStage
    from stages.qa.sections import realism

    stage = QAStage(load_config("tiny"))
    before = stage.task_fingerprint("report")
    copy = tmp_path / "mp3d_r2r.json"
    copy.write_bytes(realism.REFERENCE.read_bytes())
    monkeypatch.setattr(realism, "REFERENCE", copy)
    assert stage.task_fingerprint("report") == before  # the same content, another path
    copy.write_text(copy.read_text().replace("\"script\"", "\"script \"", 1))
    assert stage.task_fingerprint("report") != before
