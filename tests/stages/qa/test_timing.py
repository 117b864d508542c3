"""The timing section: stages in the order the pipeline runs them, not the manifest's sorted order."""
from types import SimpleNamespace

from stages.qa.sections import timing


def test_stages_are_listed_in_pipeline_order():
    cost = {"wall_s": 1.0, "task_wall_s": 1.0, "task_cpu_s": 2.0, "peak_rss_mb": 100.0}
    names = ["caption", "export", "old-stage", "train-clip", "world"]  # sorted, as manifest.json keeps them
    manifest = {"stages": {n: {"tasks": 1, "cost": cost} for n in names} | {"qa": {"tasks": 1}}}
    plots = []
    r = SimpleNamespace(data=SimpleNamespace(manifest=manifest), metrics={},
                        plot=lambda name, png, caption: plots.append(name) or {"name": name})
    sec = timing.build(r)
    assert [row[0] for row in sec["tables"][0]["rows"]] == ["world", "train-clip", "caption", "export", "old-stage"]
    assert plots == ["timing"] and "qa" not in r.metrics["timing"]
