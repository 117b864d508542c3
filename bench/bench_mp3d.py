"""world.source mp3d: seconds per viewpoint to build houses from a Matterport3D-sized download.

The download is the synthetic one of the tests (tests/stages/world/mp3d_download.py) at the real
sizes: 1024-pixel skybox faces, and either the simulator's 512-pixel depth skyboxes or 18
undistorted 1280x1024 depth images a viewpoint. Three viewpoints of each house get images (the
rest are left out, on_missing_viewpoint=skip), so the figure includes the per-house costs
(parsing the .house, the R2R check) spread over three viewpoints: an upper bound.
"""
from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from tests.stages.world.mp3d_download import REAL_RIG, write_download

HOUSES = (("benchSkybox", "train", "skybox"), ("benchRig", "train", "undistorted"))


def run() -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        dl = write_download(Path(tmp) / "download", face_size=1024, houses=HOUSES, rig=REAL_RIG, with_images=3)
        for scan, _, depth in HOUSES:
            out = Path(tmp) / scan
            cfg = load_config("default", overrides=dl.overrides() + [
                f"world.scans=[{scan}]", "world.mp3d_heldout_split=''", "world.on_missing_viewpoint=skip"])
            wall, cpu = time.perf_counter(), time.process_time()
            run_pipeline(cfg, out, ["world"], RunOptions(progress=False, workers=1), echo=lambda *_: None)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            n = json.loads((out / "manifest.json").read_text())["stages"]["world"]["stats"]["viewpoints"]
            # CPU seconds: on a shared machine, wall time measures the other users as much as this
            rows.append({"name": f"mp3d house, {depth} depth, 512x256", "value": cpu / n, "unit": "cpu s/viewpoint",
                         "target": None, "note": f"{n} viewpoints with images, one process; wall {wall / n:.2f} s/viewpoint"})
    return rows
