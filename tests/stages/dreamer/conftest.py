"""Dreamer test helpers: one thread (the machine is shared), and the view cutter.

Until the world stage's ``stages.world.views`` exists, the regularisers cut views with the
stand-in in ``fakes``.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
import fakes  # noqa: E402


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def view_cutter(monkeypatch):
    if importlib.util.find_spec("stages.world.views") is None:
        import stages.dreamer.losses as losses

        monkeypatch.setattr(losses, "pano_to_views", fakes.pano_to_views)
