"""The validate stage end to end on the tiny dataset: runs, resumes, results, report section,
and the two ways of reading training episodes agree."""
from __future__ import annotations

import json

import pytest

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from schemas.errors import DataError
from stages.nav.data import json_episodes, mcap_episodes
from tests.stages.nav.conftest import SHORT, copy_dataset

QUICK = SHORT + ["validation.seeds=2", "validation.agents=[envdrop]", "validation.updates={envdrop: 6}",
                 "validation.backtranslate_paths=16", "validation.select_every=3", "validation.select_episodes=8",
                 "validation.bootstrap=200", "validation.batch_size=8", "validation.ablations=none"]


def _run(root, stages, overrides=QUICK):
    return run_pipeline(load_config("tiny", overrides=overrides), root, stages,
                        RunOptions(progress=False, workers=2), echo=lambda *_: None)


def test_validate_writes_results_and_report_and_resumes(tiny, tmp_path):
    root = copy_dataset(tiny, tmp_path / "ds")
    (summary,) = _run(root, ["validate"])
    assert summary.ran == 6  # 1 agent x 3 conditions x 2 seeds
    m = json.loads((root / "validate" / "metrics.json").read_text())
    res = m["results"]["envdrop"]
    assert set(res) == {"S", "S+B", "S+G"}
    assert res["S+B"]["pool_episodes"] > 0 and res["S+G"]["pool_episodes"] > 0 and res["S"]["pool_episodes"] == 0
    for cond in res.values():
        assert cond["updates"] == 6 and cond["seeds"] == [0, 1]
        for split in ("val_seen", "val_unseen"):
            sr = cond["splits"][split]["mean"]["SR"]
            assert 0 <= sr["lo"] <= sr["mean"] <= sr["hi"] <= 1
    d = m["differences"]["envdrop"]["S+G - S"]["val_unseen"]["SR"]
    assert d["lo"] <= d["mean"] <= d["hi"] and 0 <= d["p"] <= 1
    assert m["verdict"]["envdrop"].startswith("envdrop: ")
    assert m["sanity"]["stop_at_start"]["val_unseen"]["SR"]["mean"] == 0.0
    assert (root / "validate" / "learning_curves.png").stat().st_size > 1000
    # Trained to the val_seen plateau: the restored checkpoint's update, both splits on the curve.
    run = json.loads((root / "validate" / "runs" / "envdrop_S+G_seed0.json").read_text())
    assert run["schedule"] == "accumulate" and 3 <= run["updates_to_best"] <= run["updates_run"] <= 6
    assert [e["update"] for e in run["curves"]["evals"]] == list(range(3, run["updates_run"] + 1, 3))
    assert all(set(e[s]) == {"SR", "SPL"} for e in run["curves"]["evals"] for s in ("val_seen", "val_unseen"))
    assert res["S+G"]["updates_to_best"] == [json.loads((root / "validate" / "runs" / f"envdrop_S+G_seed{k}.json")
                                                        .read_text())["updates_to_best"] for k in (0, 1)]

    (again,) = _run(root, ["validate"])
    assert again.ran == 0  # resumes: every run is up to date

    _run(root, ["qa"])
    qa = json.loads((root / "qa" / "metrics.json").read_text())
    assert qa["validation"]["verdict"] == m["verdict"]
    assert qa["validation"]["updates_to_best"]["envdrop"]["S+G"] == res["S+G"]["updates_to_best"]
    assert "Validation: agents trained with and without the generated data" in (root / "qa" / "report.html").read_text()


AGENT = "validation.agent={kimnet: {pretrain_updates: 2}, ssr: {pretrain_updates: 2}}"
UPDATES = "validation.updates={envdrop: 6, cnngru: 6, kimnet: 6, ssr: 6}"
SEEDS = QUICK[:-1] + ["validation.ablations=all", "validation.seeds=1", "validation.conditions=[S]", "validation.agents=[cnngru, kimnet, ssr]",
                      UPDATES, AGENT]


def test_seed_agents_ablations_and_adding_an_agent(tiny, tmp_path):
    """The seed agents run in the stage with their ablations (trained, and KIM-Net's
    self-correction scored at inference) in the results and the report, SSR on object goals;
    adding an agent to the list runs only that agent's tasks."""
    root = copy_dataset(tiny, tmp_path / "ds")
    with pytest.raises(DataError, match="run the 'views' stage"):
        _run(root, ["validate"], SEEDS)
    summaries = _run(root, ["views", "validate", "qa"], SEEDS)
    assert summaries[1].ran == 3 + 3 + 1 + 1  # 3 agents; cnngru's AE2, AE3, AE1; kimnet at lambda 0; ssr without GCN
    m = json.loads((root / "validate" / "metrics.json").read_text())
    assert set(m["results"]) == {"cnngru", "kimnet", "ssr", "cnngru@attention=false", "cnngru@objects=false",
                                 "cnngru@rnn=lstm", "kimnet@lam=0.0", "kimnet@self_correction=false", "ssr@gcn=false"}
    ssr = m["results"]["ssr"]["S"]
    assert ssr["task"] == "objectgoal" and {"SR", "SPL", "SPL_actions", "SR_3m", "SR_without_DONE"} <= set(
        ssr["splits"]["val_unseen"]["mean"])
    assert 0 <= ssr["random_actions"]["SR"] <= 1
    assert m["results"]["kimnet@self_correction=false"]["S"]["kind"] == "inference"
    assert m["results"]["cnngru@rnn=lstm"]["S"]["kind"] == "trained"
    assert m["results"]["cnngru"]["S"]["paper"].startswith("seed 000")
    d = m["differences"]["cnngru@objects=false"]["ablated - full (S)"]["val_unseen"]["SR"]
    assert d["lo"] <= d["mean"] <= d["hi"]
    assert set(m["verdict"]) == {"cnngru", "kimnet", "ssr"}
    html = (root / "qa" / "report.html").read_text()
    assert "KIM-Net" in html and "self_correction=false" in html and "SR without DONE" in html

    (again,) = _run(root, ["validate"], SEEDS[:-3] + ["validation.agents=[envdrop, cnngru, kimnet, ssr]", UPDATES, AGENT])
    assert again.ran == 2  # envdrop and its ablation; the seed agents' runs are up to date


def test_validate_names_the_missing_stage(tiny, tmp_path):
    root = copy_dataset(tiny, tmp_path / "ds")
    (root / "features" / "clip.hdf5").unlink()
    with pytest.raises(DataError, match="run the 'features' stage"):
        _run(root, ["validate"])


def test_mcap_and_r2r_give_the_same_episodes(tiny):
    for split in ("train", "generated"):
        a, b = mcap_episodes(tiny, {split}), json_episodes(tiny, split)
        assert a and a == b


def test_run_fingerprint_is_built_by_exclusion():
    """A run's fingerprint changes with every setting but the few that cannot change it, so that
    a new setting redoes the runs by default rather than silently reusing them."""
    from pipeline.config import load_config
    from stages.validate.stage import _NOT_RUN_FIELDS, ValidateConfig, ValidateStage

    def fingerprint(**changes) -> str:
        config = load_config("tiny")
        config = config.model_copy(update={"validation": config.validation.model_copy(update=changes)})
        return ValidateStage(config).task_fingerprint("envdrop_S_seed0")

    base = fingerprint()
    updates = load_config("tiny").validation.updates
    # Settings that never change a run leave it alone, another agent's entries included.
    assert fingerprint(seeds=7, bootstrap=17, agents=["envdrop"], ablations="none") == base
    assert fingerprint(updates={**updates, "vlnbert": 1}, agent={"vlnbert": {"lr": 1.0}}) == base
    # The run's own entries and every other field redo it.
    assert fingerprint(updates={**updates, "envdrop": updates["envdrop"] + 1}) != base
    assert fingerprint(agent={"envdrop": {"lr": 1.0}}) != base
    for name in sorted(set(ValidateConfig.model_fields) - _NOT_RUN_FIELDS):
        value = getattr(load_config("tiny").validation, name)
        other = {bool: lambda v: not v, int: lambda v: v + 1, float: lambda v: v + 0.5, str: lambda v: "mcap"
                 if v == "r2r" else "r2r"}.get(type(value))
        if other is not None:
            assert fingerprint(**{name: other(value)}) != base, name
    # A setting added later redoes the runs without anyone listing it.

    class WithNewSetting(ValidateConfig):
        new_setting: int = 0

    stage = ValidateStage(load_config("tiny"))
    stage.params = WithNewSetting(**stage.params.model_dump())
    before = stage.task_fingerprint("envdrop_S_seed0")
    stage.params = WithNewSetting(**stage.params.model_dump(exclude={"new_setting"}), new_setting=1)
    assert stage.task_fingerprint("envdrop_S_seed0") != before
