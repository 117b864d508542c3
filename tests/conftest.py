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
