"""``envdream evaluate``: prediction files checked and scored, on the hand-drawn house, the tiny
dataset and (when present) the real R2R val_unseen with the Matterport3D graphs."""
import json
import math
from pathlib import Path

import pytest

from pipeline.cli import main
from schemas.errors import DataError
from schemas.layout import Dataset
from stages.nav.evaluate import R2REvaluation, evaluate_file, flatten_trajectory

GOLD = [{"instr_id": "1_0", "trajectory": [["a", 0.0, 0.0], ["b", 0.5, 0.0], ["c", 0.5, 0.0]]},
        {"instr_id": "1_1", "trajectory": [["a", 0.0, 0.0], ["b", 0.0, 0.0]]},
        {"instr_id": "2_0", "trajectory": [["e", 3.1, 0.0], ["b", 3.1, 0.0], ["a", 4.7, 0.0]]}]


def write(path: Path, obj) -> Path:
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def test_scores_and_table(tee_dataset, capsys):
    preds = write(tee_dataset / "preds.json", GOLD)
    out = tee_dataset / "out" / "metrics.json"
    assert main(["evaluate", "--dataset", str(tee_dataset), "--split", "check", "--predictions", str(preds),
                 "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert "3 episodes in 1 houses" in table and "SR (%)" in table and "nDTW (%)" in table
    metrics = json.loads(out.read_text())
    assert metrics["episodes"] == 3 and metrics["units"]["SR"] == "percent"
    # 1_1 stops at b, 3.000 m short of c: a failure.
    assert metrics["metrics"]["SR"] == pytest.approx(200 / 3)
    assert metrics["metrics"]["NE"] == pytest.approx(1.0)
    assert metrics["metrics"]["TL"] == pytest.approx((6 + 3 + 7) / 3)
    assert set(metrics["ci95"]) == set(metrics["metrics"]) and metrics["per_house"]["tee"]["episodes"] == 3


def test_duet_and_flat_trajectories():
    assert flatten_trajectory([["a"], ["b", "c"]]) == ["a", "b", "c"]
    assert flatten_trajectory(["a", "b"]) == ["a", "b"]
    assert flatten_trajectory([["a", 0, 0], ["b", 1.5, -0.5]], "r2r") == ["a", "b"]


def test_duet_format_scores_like_r2r(tee_dataset):
    ev = R2REvaluation.from_dataset(Dataset(tee_dataset), "check")
    duet = [{"instr_id": r["instr_id"], "trajectory": [[e[0]] for e in r["trajectory"]]} for r in GOLD]
    a, b = ev.score(GOLD), ev.score(duet, fmt="duet")
    assert a.summary == b.summary


BAD = {
    "unknown instruction": ([{**GOLD[0], "instr_id": "9_0"}] + GOLD[1:], "9_0", "instr_id", "unknown"),
    "viewpoint not in the scan": ([{**GOLD[0], "trajectory": [["a", 0, 0], ["zz", 0, 0]]}] + GOLD[1:],
                                  "1_0", "trajectory[1]", "not an included viewpoint"),
    "excluded viewpoint": ([{**GOLD[0], "trajectory": [["a", 0, 0], ["b", 0, 0], ["c", 0, 0], ["x", 0, 0]]}] + GOLD[1:],
                           "1_0", "trajectory[3]", "not an included viewpoint"),
    "a jump": ([{**GOLD[0], "trajectory": [["a", 0, 0], ["c", 0, 0]]}] + GOLD[1:], "1_0", "trajectory[1]", "jumps"),
    "a wrong start": ([{**GOLD[0], "trajectory": [["b", 0, 0], ["c", 0, 0]]}] + GOLD[1:], "1_0", "trajectory[0]",
                      "starts at"),
    "a missing instruction": (GOLD[:2], "2_0", "instr_id", "no prediction"),
    "a repeated instruction": (GOLD + [GOLD[0]], "1_0", "instr_id", "twice"),
    "an empty trajectory": ([{**GOLD[0], "trajectory": []}] + GOLD[1:], "1_0", "trajectory", "empty"),
    "a bad entry": ([{**GOLD[0], "trajectory": [["a", "up", 0]]}] + GOLD[1:], "1_0", "trajectory[0]", "expected"),
    "a NaN heading": ([{**GOLD[0], "trajectory": [["a", math.nan, 0]]}] + GOLD[1:], "1_0", "trajectory[0]", "NaN"),
    "no instr_id": ([{"trajectory": GOLD[0]["trajectory"]}] + GOLD[1:], 0, "instr_id", "missing"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_predictions_name_file_record_and_field(tee_dataset, case, capsys):
    records, record, field, words = BAD[case]
    preds = write(tee_dataset / "preds.json", records)
    out = tee_dataset / "metrics.json"
    with pytest.raises(DataError) as err:
        evaluate_file(tee_dataset, "check", preds, out)
    assert err.value.file == str(preds) and err.value.record == record and err.value.field == field
    assert words in err.value.message
    assert not out.exists()
    # Through the CLI: one line, exit 2, nothing written.
    assert main(["evaluate", "--dataset", str(tee_dataset), "--split", "check", "--predictions", str(preds),
                 "--json", str(out)]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith("envdream: error:") and str(preds) in line and "\n" not in line
    assert not out.exists()


@pytest.mark.parametrize("text", ["", "[{\"instr_id\": \"1_0\",", "{\"instr_id\": \"1_0\"}"])
def test_malformed_json(tee_dataset, text):
    preds = write(tee_dataset / "preds.json", text)
    with pytest.raises(DataError) as err:
        evaluate_file(tee_dataset, "check", preds, tee_dataset / "m.json")
    assert err.value.file == str(preds)
    assert not (tee_dataset / "m.json").exists()


def test_unknown_split_lists_the_splits(tee_dataset):
    with pytest.raises(DataError, match="found: check"):
        evaluate_file(tee_dataset, "val_unseen", tee_dataset / "p.json")


def test_bad_reference_paths_are_named(tee_dataset):
    eps = json.loads((tee_dataset / "annotations" / "R2R_check.json").read_text())
    eps[1]["path"] = ["e", "c"]
    write(tee_dataset / "annotations" / "R2R_check.json", eps)
    with pytest.raises(DataError) as err:
        R2REvaluation.from_dataset(Dataset(tee_dataset), "check")
    assert err.value.record == "1 (path_id 2)" and err.value.field == "path[1]"


def gold_records(episodes):
    return [{"instr_id": f"{e.path_id}_{k}", "trajectory": [[v, 0.0, 0.0] for v in e.path]}
            for e in episodes for k in range(len(e.instructions))]


def test_gold_paths_score_one_on_every_split_of_the_tiny_dataset(tiny, tmp_path):
    ds = Dataset(tiny)
    splits = sorted(p.stem[4:] for p in ds.annotations_dir.glob("R2R_*.json"))
    assert {"train", "heldout", "generated"} <= set(splits)
    for split in splits:
        ev = R2REvaluation.from_dataset(ds, split)
        result = ev.score(gold_records(ds.episodes(split)))
        assert result.summary["NE"] == 0.0, split
        for m in ("SR", "OSR", "SPL", "nDTW", "sDTW", "CLS"):
            assert result.summary[m] == pytest.approx(1.0, abs=1e-12), (split, m)
        stop = ev.score([{"instr_id": i, "trajectory": [[e.path[0], 0, 0]]}
                         for e in ds.episodes(split) for i in [f"{e.path_id}_{k}" for k in range(len(e.instructions))]])
        assert stop.summary["SR"] < 1.0 and stop.summary["TL"] == 0.0


@pytest.fixture(scope="module")
def r2r_layout(tmp_path_factory, request):
    """The real val_unseen and Matterport3D graphs laid out as a dataset (two symlinks)."""
    shared = request.getfixturevalue("shared_data")
    if not (shared / "r2r" / "R2R_val_unseen.json").is_file():
        pytest.skip(f"needs {shared / 'r2r' / 'R2R_val_unseen.json'} (absent here)")
    root = tmp_path_factory.mktemp("r2r")
    (root / "annotations").mkdir()
    (root / "connectivity").symlink_to(shared / "mp3d" / "connectivity")
    (root / "annotations" / "R2R_val_unseen.json").symlink_to(shared / "r2r" / "R2R_val_unseen.json")
    return root


def test_real_r2r_val_unseen(r2r_layout, tmp_path, capsys):
    from stages.nav.baselines import random_walk_predictions
    from stages.nav.env import r2r_episodes
    from stages.nav.envdata import EnvData

    ds = Dataset(r2r_layout)
    episodes = ds.episodes("val_unseen")
    preds = write(tmp_path / "gold.json", gold_records(episodes))
    out = tmp_path / "gold_metrics.json"
    assert main(["evaluate", "--dataset", str(r2r_layout), "--split", "val_unseen", "--predictions", str(preds),
                 "--json", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["episodes"] == 2349 and m["houses"] == 11
    assert m["metrics"]["SR"] == 100.0 and m["metrics"]["NE"] == 0.0 and m["metrics"]["nDTW"] == 100.0
    # 8 of the 783 val_unseen paths (24 instructions) are longer than the graph's shortest path
    # (by up to 3.7 m), so the gold paths' SPL is 99.84, as every upstream evaluator computes it.
    assert m["metrics"]["SPL"] == pytest.approx(99.8436, abs=1e-3)
    assert m["metrics"]["TL"] == pytest.approx(9.50, abs=0.01)
    nav = r2r_episodes(episodes)
    walk = write(tmp_path / "random.json", random_walk_predictions(EnvData.from_dataset(ds, {e.scan for e in episodes}, encoder=None), nav, seed=1))
    result = evaluate_file(r2r_layout, "val_unseen", walk, tmp_path / "random_metrics.json")
    sr = json.loads((tmp_path / "random_metrics.json").read_text())["metrics"]["SR"]
    assert 12.0 < sr < 21.0, result  # the R2R paper's random agent: 16.3 on val unseen
