"""The whole pipeline on a synthetic Matterport3D download (``--profile tiny`` with ``world.source: mp3d``).

The download (tests/stages/world/mp3d_download.py) has the real layout: skybox faces, both kinds of
depth, ``.house`` files, the simulator's connectivity and R2R's split files. Every export check
of the QA report must pass, and partition purity against the ``.house`` regions is reported --
by QA, and by ``envdream partition --regions``.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.registry import ENTRIES
from stages import OPT_IN
from schemas.house import HouseFile
from schemas.rooms import load_rooms


# Training only as long as the stages need to run end to end (the tiny profile's own run in
# test_end_to_end.py trains longer): the checks here are of the data, not of the models.
SHORT = ["clip.steps=40", "speaker.steps=40", "dreamer.steps=20", "dreamer.ablation_steps=4",
         "dreamer.image_every=10", "dreamer.checkpoint_every=10"]


@pytest.fixture(scope="module")
def dataset(mp3d_download, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mp3d-run")
    sets = [a for item in mp3d_download.overrides() + SHORT for a in ("--set", item)]
    assert main(["run", "--profile", "tiny", "--out", str(out), "--no-progress", "--workers", "2", *sets]) == 0
    return out


def test_every_stage_ran_and_every_export_check_passes(dataset):
    manifest = json.loads((dataset / "manifest.json").read_text())
    assert sorted(manifest["stages"]) == sorted(e.name for e in ENTRIES if e.name not in OPT_IN)
    assert all(s["state"] == "done" and s["tasks"] > 0 for s in manifest["stages"].values())
    metrics = json.loads((dataset / "qa" / "metrics.json").read_text())
    checks = {c["name"]: c["status"] for c in metrics["checks"]}
    assert checks and all(status == "passed" for status in checks.values()), checks
    houses = [HouseFile.load(p) for p in sorted((dataset / "houses").glob("*.json"))]
    assert sorted(h.source for h in houses if h.split != "generated") == ["mp3d"] * 3
    assert sum(h.split == "generated" for h in houses) == 4


def test_partition_purity_against_the_house_regions_is_reported(dataset):
    stats = json.loads((dataset / "qa" / "metrics.json").read_text())["partition"]["source"]
    assert stats["houses_with_truth"] == 3 and 0.3 < stats["purity"] <= 1.0
    assert "purity vs ground-truth rooms" in (dataset / "qa" / "report.html").read_text()


def test_partition_cli_reports_purity_against_the_house_files(mp3d_download, dataset, tmp_path, capsys):
    out = tmp_path / "part"
    assert main(["partition", str(mp3d_download.connectivity), "--out", str(out), "--regions", str(mp3d_download.mp3d_root)]) == 0
    printed = capsys.readouterr().out
    rows = {r["scan"]: r for r in json.loads((out / "partition_purity.json").read_text())}
    assert set(rows) == {h.scan for h in mp3d_download.houses} and "purity against the .house regions: mean" in printed
    for h in mp3d_download.houses:
        # the same partition as the pipeline's (the graphs are the download's), and purity from the
        # regions the pipeline took as the ground-truth rooms
        assert load_rooms(out / "rooms" / f"{h.scan}.json").rooms == load_rooms(dataset / "rooms" / f"{h.scan}.json").rooms
        assert 0.3 < rows[h.scan]["purity"] <= 1.0 and rows[h.scan]["regions"] == len({*h.graph.rooms})
    assert main(["partition", str(mp3d_download.connectivity), "--out", str(out), "--regions", str(tmp_path)]) == 2
    assert "no <scan>.house file" in capsys.readouterr().err
