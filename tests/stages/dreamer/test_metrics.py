"""The Frechet distance of the dreamer's QA metrics (texture consistency: test_learning.py)."""
from __future__ import annotations

import numpy as np
import pytest

from stages.dreamer.metrics import frechet_distance


def test_frechet_distance_of_gaussians():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4000, 3))
    assert frechet_distance(x, x) == pytest.approx(0.0, abs=1e-9)
    # Same covariance, means 2 apart along one axis: the distance is |mu_x - mu_y|^2 = 4.
    assert frechet_distance(x, x + [2.0, 0, 0]) == pytest.approx(4.0, rel=0.02)
