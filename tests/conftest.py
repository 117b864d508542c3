"""Shared fixtures. ``shared_data`` is the real public data beside the repo (absent on users' machines)."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"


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
