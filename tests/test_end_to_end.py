"""The whole tiny profile through the CLI, as `make smoke` runs it, then checks across stages."""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import pytest

from pipeline.cli import main
from pipeline.registry import ENTRIES
from stages import OPT_IN
from schemas.connectivity import PROBE_SCAN
from schemas.house import HouseFile
from schemas.r2r import load_r2r
from schemas.rooms import load_rooms


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny")
    assert main(["run", "--profile", "tiny", "--out", str(out), "--no-progress", "--workers", "2"]) == 0
    return out


def test_every_stage_ran_and_a_rerun_does_nothing(tiny, capsys):
    manifest = json.loads((tiny / "manifest.json").read_text())
    assert sorted(manifest["stages"]) == sorted(e.name for e in ENTRIES if e.name not in OPT_IN)
    assert all(s["state"] == "done" and s["tasks"] > 0 for s in manifest["stages"].values())
    capsys.readouterr()
    assert main(["run", "--profile", "tiny", "--out", str(tiny), "--no-progress"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if " tasks, " in line]
    assert len(lines) == len(ENTRIES) - len(OPT_IN) and all(" 0 run, " in line for line in lines), lines


def test_generated_houses_are_complete_and_follow_their_sources(tiny):
    houses = {p.stem: HouseFile.load(p) for p in sorted((tiny / "houses").glob("*.json"))}
    generated = [h for h in houses.values() if h.split == "generated"]
    assert len(generated) == 4
    for house in generated:
        a = houses[house.dream.house_a]
        assert a.split == "train" and houses[house.dream.house_b].split == "train"
        assert house.dream.house_a != house.dream.house_b
        assert len(house.viewpoints) == len(a.viewpoints)
        rooms, rooms_a = (load_rooms(tiny / "rooms" / f"{s}.json") for s in (house.scan, a.scan))
        new_of = {old: new for new, old in house.dream.vp_mapping.items()}
        assert rooms.rooms == [[new_of[vp] for vp in room] for room in rooms_a.rooms]
        assert rooms.key_nodes == [new_of[vp] for vp in rooms_a.key_nodes]
        for vp in house.viewpoints:
            for kind in ("rgb.jpg", "depth.png", "sem.png"):
                assert (tiny / "panos" / house.scan / f"{vp.id}.{kind}").is_file()


def test_exports_agree_with_each_other(tiny):
    listed = (tiny / "connectivity" / "scans.txt").read_text().split()
    assert PROBE_SCAN in listed  # the one-viewpoint graph every trainer opens first
    scans = [s for s in listed if s != PROBE_SCAN]
    assert len(scans) == 3 + 4
    generated = load_r2r(tiny / "annotations" / "R2R_generated.json")
    assert {e.scan for e in generated} <= {s for s in scans if s.startswith("dream")}
    assert sum(len(e.instructions) for e in generated) == 240  # the tiny profile's target
    with h5py.File(tiny / "features" / "clip.hdf5") as f:
        keys = set(f.keys())
    for scan in scans:
        conn = json.loads((tiny / "connectivity" / f"{scan}_connectivity.json").read_text())
        assert {f"{scan}_{e['image_id']}" for e in conn if e["included"]} <= keys
        assert (tiny / "scenes" / f"{scan}.usdc").is_file()
    metrics = json.loads((tiny / "qa" / "metrics.json").read_text())
    checks = {c["name"]: c["status"] for c in metrics["checks"]}
    assert checks and all(status == "passed" for status in checks.values()), checks
    # The report shows the dreamer's last grid and losses of both runs, as files and in the page.
    shown = {"dreamer_full_grid", "dreamer_full_losses", "dreamer_noreg_grid", "dreamer_noreg_losses"}
    assert shown <= {p.stem for p in (tiny / "qa").glob("*.png")}
    assert "full model, step 100" in (tiny / "qa" / "report.html").read_text()
    # The dreamer's metrics were computed (an error there fails the run; it is not "could not compute"):
    # on the exported houses against their ground truth, beside both baselines, and per checkpoint.
    dreamer = metrics["dreamer"]
    exported = dreamer["exported"]
    assert exported["houses"] >= 1 and exported["method"] == "ked" and exported["ground_truth"] == "rendered"
    for name in ("learned", "transfer", "identity"):
        assert all(exported[name][k] is not None for k in ("psnr", "ssim", "colour_distance", "structure", "texture_gap"))
    assert "absent" in dreamer["heldout"]  # the tiny profile has one held-out house
    assert {"full", "noreg"} <= set(dreamer["models"])
    assert all(dreamer["models"]["full"][k] is not None for k in ("psnr", "texture_gap", "semantic_mae", "frechet_clip"))
    assert "dreamer_truth_grid" in {p.stem for p in (tiny / "qa").glob("*.png")}
