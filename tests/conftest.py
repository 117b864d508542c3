"""Shared fixtures. ``shared_data`` is the real public data beside the repo (absent on users' machines)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"

# `make test` runs the suite on pytest-xdist workers (`-n`). Each worker's torch, OpenMP and numba
# get an equal share of the cores, set here before any test module imports them: two workers
# with a pool of every core each would run four spinning threads on two cores.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    _share = str(max(1, len(os.sched_getaffinity(0)) // _WORKERS))
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[_var] = _share

# Files that share an expensive session fixture run on one worker, so that it is built once
# (models_root trains the CLIP-like encoder and the speaker; validate's `tiny` runs the pipeline
# through export), and the two files that start Ray clusters do not start them at once. Every
# other file is its own group: its module fixtures are built once.
GROUPS = {
    "models": ("stages/clip/test_train.py", "stages/speaker/test_train.py", "stages/test_sample_caption.py"),
    "validate": ("stages/nav/test_seed_agents.py", "stages/nav/test_agents.py",
                 "stages/nav/test_validate_stage.py", "stages/nav/test_flywheel.py",
                 "stages/nav/test_evaluate.py", "stages/nav/test_knowledge.py", "stages/nav/test_precision.py"),
    "ray": ("pipeline/test_runner.py", "pipeline/test_stage_graph.py"),
}
# The slowest groups first (`make test --durations` on a 2-core machine: validate 13 min, the tiny
# end to end 6, the Matterport3D one 4), so that no worker is left alone with one at the end.
SLOW_FIRST = ("validate", "test_end_to_end.py", "test_mp3d_end_to_end.py", "ray", "models")
_GROUP_OF = {f: g for g, files in GROUPS.items() for f in files}


def _group(item) -> str:
    """The test's group: its file's entry in GROUPS, else its file (relative to tests/)."""
    path = item.nodeid.split("::")[0].removeprefix("tests/")
    return _GROUP_OF.get(path, path)


def pytest_collection_modifyitems(config, items):
    """Under xdist (``--dist loadgroup``): every test in its group, the slowest groups first."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
    rank = {g: i for i, g in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(_group(item), len(rank)))  # stable: collection order otherwise


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not (SHARED_DATA / "mp3d" / "connectivity").is_dir():
        pytest.skip(f"needs the real public data in {SHARED_DATA} (absent here)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def mp3d_download(tmp_path_factory):
    """A synthetic Matterport3D download (tests/stages/world/mp3d_download.py): two R2R train
    houses and one val_unseen house, 128-pixel skybox faces, both kinds of depth."""
    from tests.stages.world.mp3d_download import write_download

    return write_download(tmp_path_factory.mktemp("mp3d-download"))
