"""The runner schedules stages as a graph of their ``needs``: independent stages run at once."""
import json
import os
from pathlib import Path

import pytest

from tests.pipeline import toy_stages
from tests.pipeline.test_runner import dataset_files

pytestmark = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="two stages side by side need two cores")
STAGES = ["make", "sum", "left", "right", "after"]


def _met(root: Path) -> dict[str, bool]:
    return {s: json.loads((root / "meet" / f"{s}.json").read_text())["met"] for s in ("left", "right")}


@pytest.mark.parametrize("executor", ["local", "ray"])
def test_independent_stages_run_at_the_same_time(tmp_path, executor):
    """left and right each wait for the other's start mark: run in sequence, the first would
    wait in vain; run side by side (the graph lets them: neither needs the other), both meet."""
    if executor == "ray":
        pytest.importorskip("ray")
    summaries = toy_stages.run(tmp_path, executor=executor, workers=2, stages=STAGES)
    assert [s.stage for s in summaries] == STAGES
    assert _met(tmp_path) == {"left": True, "right": True}
    # after needs both: it saw both outputs, so it started only when they had finished.
    assert json.loads((tmp_path / "meet" / "after.json").read_text())["saw"] == ["left.json", "right.json"]


def test_in_sequence_the_two_never_meet(tmp_path):
    """The check above can fail: with one worker the stages run one after the other."""
    toy_stages.run(tmp_path, workers=1, stages=STAGES, meet__wait_s=0.5)
    assert _met(tmp_path) == {"left": False, "right": True}


def test_outputs_equal_a_sequential_run(tmp_path):
    toy_stages.run(tmp_path / "graph", workers=2, stages=STAGES)
    toy_stages.run(tmp_path / "seq", workers=1, stages=STAGES, meet__wait_s=0.5)
    graph, seq = dataset_files(tmp_path / "graph"), dataset_files(tmp_path / "seq")
    assert set(graph) == set(seq)
    differ = {k for k in graph if graph[k] != seq[k]}
    assert differ == {"meet/left.json"}  # what the sequential run could not do; every other byte is equal


def test_a_stage_in_the_driver_runs_without_idle_workers(tmp_path):
    """make's tasks ran in two worker processes; census (not parallel) runs in the driver, where
    the workers would only hold memory (the default run's filter: 8 GB with them, measured)."""
    summaries = toy_stages.run(tmp_path, workers=2, stages=["make", "census"])
    assert summaries[0].ran > 1
    assert json.loads((tmp_path / "census.json").read_text()) == {"workers": 0}


def test_a_failing_stage_stops_the_run_and_leaves_its_neighbours_resumable(tmp_path):
    """sum fails on a bad record while left and right run beside it: the run raises the sum's
    error (not a broken pool: it crossed from a worker process), keeps what finished, and a
    rerun after the fix does only what is left."""
    from schemas.errors import DataError

    toy_stages.run(tmp_path, workers=2, stages=["make"])
    (tmp_path / "toy" / "house03.json").write_text(json.dumps({"house": "house03", "values": "bad"}))
    with pytest.raises(DataError, match="house03"):
        toy_stages.run(tmp_path, workers=2, stages=["sum", "left", "right", "after"], meet__wait_s=1.0)
    assert not (tmp_path / "sums" / "house03.json").exists()
    assert (tmp_path / "meet" / "left.json").exists() and (tmp_path / "meet" / "right.json").exists()
    (tmp_path / "toy" / "house03.json").unlink()
    toy_stages.run(tmp_path, workers=2, stages=["make"])  # make redoes the deleted output
    again = toy_stages.run(tmp_path, workers=2, stages=["sum", "left", "right", "after"], meet__wait_s=1.0)
    assert again[0].ran >= 1 and again[1].ran == again[2].ran == 0  # sum's undone tasks, not left's or right's
    assert (tmp_path / "sums" / "house03.json").exists() and (tmp_path / "meet" / "after.json").exists()


def test_every_pipeline_stage_needs_only_earlier_stages():
    from pipeline.registry import ENTRIES

    names = [e.name for e in ENTRIES]
    for e in ENTRIES:
        for need in e.stage_class().needs:
            assert need in names and names.index(need) < names.index(e.name), (e.name, need)
