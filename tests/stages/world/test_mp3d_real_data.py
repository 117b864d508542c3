"""The real Matterport3D connectivity and R2R files (../shared/data) through the mp3d source's reader.

No images come with them, so this is what runs without a download -- the graphs and R2R
episodes checked against each other, the partition, trajectory sampling and the speaker's
language -- and what stops, and with which message. Skipped when the data is absent.
"""
from __future__ import annotations

import json
import shutil

import pytest

from pipeline.config import ConfigError
from schemas.errors import DataError
from schemas.r2r import load_r2r
from stages.partition.stage import partition_folder
from stages.sample.stage import SampleConfig, candidate_paths
from stages.lib.text import UNK_ID, Tokenizer
from stages.world.sources.mp3d import Mp3dSource, kept_entries
from stages.world.stage import WorldConfig

R2R_TRAIN = (4675, 14039, 61)  # paths, instructions, scans (shared/data/PROVENANCE.md)
R2R_VAL_UNSEEN = (783, 2349, 11)
VAL_UNSEEN_NOT_SHORTEST = 8  # paths longer than the shortest path on the simulator's graphs


@pytest.fixture(scope="module")
def source(shared_data):
    return Mp3dSource(WorldConfig(source="mp3d", connectivity=str(shared_data / "mp3d" / "connectivity"),
                                  r2r=str(shared_data / "r2r")))


def test_every_r2r_path_is_valid_on_the_real_graphs(source, shared_data):
    scans = source.scans()
    splits = json.loads((shared_data / "mp3d" / "splits.json").read_text())
    assert [s for s, sp in scans if sp == "train"] == sorted(splits["train"])
    assert [s for s, sp in scans if sp == "heldout"] == sorted(splits["val_unseen"])
    totals = {"train": [0, 0, 0, 0], "heldout": [0, 0, 0, 0]}
    for scan, split in scans:
        # the same reader the world stage uses: connectivity validated, then every path checked
        # against the graph (nodes included, steps are edges, distance, shortest)
        entries = source.connectivity(scan)
        episodes, dropped = source.seed_episodes(scan, kept_entries(entries, {e.image_id for e in entries if e.included}))
        assert dropped["episodes_dropped"] == 0 and all(e["scan"] == scan for e in episodes)
        t = totals[split]
        t[0] += len(episodes) + dropped["episodes_not_shortest"]
        t[1] += 1
        t[2] += dropped["episodes_not_shortest"]
        t[3] += sum(len(e["instructions"]) for e in episodes)
    assert totals["train"][:3] == [R2R_TRAIN[0], R2R_TRAIN[2], 0] and totals["train"][3] == R2R_TRAIN[1]
    assert totals["heldout"][:3] == [R2R_VAL_UNSEEN[0], R2R_VAL_UNSEEN[2], VAL_UNSEEN_NOT_SHORTEST]


def test_without_images_partition_sampling_and_language_run(source, shared_data, tmp_path):
    scan = source.scans()[0][0]
    folder = tmp_path / "connectivity"
    folder.mkdir()
    shutil.copy(source.connectivity_path(scan), folder)
    (row,) = partition_folder(folder, tmp_path / "out")
    assert row["scan"] == scan and row["rooms"] > 1 and (tmp_path / "out" / "rooms" / f"{scan}.json").is_file()

    from stages.lib.graphlib import Graph

    graph = Graph.from_connectivity(source.connectivity(scan))
    paths = candidate_paths(graph, SampleConfig())
    assert len(paths) > 100 and all(4 <= len(p) <= 7 and 5.0 <= d <= 20.0 for p, d in paths)

    texts = [t for e in load_r2r(source.r2r_file("train")) for t in e.instructions]
    tok = Tokenizer.build(texts)
    assert len(texts) == R2R_TRAIN[1] and 2000 < len(tok) < 6000
    assert all(UNK_ID not in tok.encode(t) for t in texts[:500])


def test_without_images_the_world_stage_stops_with_a_clear_message(source, tmp_path):
    with pytest.raises(ConfigError, match=r"world.mp3d_root is not set; the mp3d source needs a Matterport3D download"):
        source.check()
    (tmp_path / "v1" / "scans").mkdir(parents=True)
    with_root = Mp3dSource(source.p.model_copy(update={"mp3d_root": str(tmp_path)}))
    with_root.check()  # the folders exist; the first house finds no scan folder

    class Ctx:
        seed, threads = 0, 1

    with pytest.raises(DataError, match="no such scan folder in the download"):
        with_root.build(Ctx(), *with_root.scans()[0])


def test_mpcat40_table_is_matterports(shared_data):
    """A .house category line gives an mpcat40 index and name; the reader checks them against our
    table, which must be Matterport's mpcat40.tsv (index, name) exactly."""
    from stages.world.catalog import MPCAT40

    rows = (shared_data / "knowledge" / "matterport_metadata" / "mpcat40.tsv").read_text().splitlines()[1:]
    theirs = [(int(r.split("\t")[0]), r.split("\t")[1]) for r in rows if r.strip()]
    assert theirs == [(i, name) for i, (name, _) in enumerate(MPCAT40)]
