"""The 36-view convention of docs/design.md, in schemas.views."""
import math

import numpy as np
import pytest
import torch

from schemas.views import (HEADINGS, N_VIEWS, STEP, VIEW_ELEVATION, VIEW_HEADING, angle_feature,
                           angle_feature_torch, turn, view_elevation, view_elevation_torch, view_heading,
                           view_heading_torch, view_index, wrap, wrap_2pi)


def test_constants_follow_the_convention():
    assert (N_VIEWS, HEADINGS) == (36, 12) and STEP == math.radians(30) == math.pi / 6
    for e in range(3):
        for h in range(12):
            ix = 12 * e + h
            assert VIEW_HEADING[ix] == pytest.approx(math.radians(h * 30), abs=1e-12)
            assert VIEW_ELEVATION[ix] == pytest.approx(math.radians((e - 1) * 30), abs=1e-12)
            assert view_heading(ix) == pytest.approx(VIEW_HEADING[ix], abs=1e-12)
            assert view_elevation(ix) == VIEW_ELEVATION[ix]
    assert VIEW_HEADING.shape == VIEW_ELEVATION.shape == (36,)


def test_the_two_heading_forms_differ_only_in_the_last_bit():
    ix = np.arange(N_VIEWS)
    differ = np.flatnonzero(view_heading(ix) != VIEW_HEADING)
    assert set(differ % 12) == {5, 7, 10}
    assert np.all(np.abs(view_heading(ix) - VIEW_HEADING) <= np.spacing(VIEW_HEADING))


def test_view_index_round_trip_and_wrap():
    ix = np.arange(N_VIEWS)
    assert np.array_equal(view_index(VIEW_HEADING, VIEW_ELEVATION), ix)
    assert np.array_equal(view_index(view_heading(ix), view_elevation(ix)), ix)
    assert np.array_equal(view_index(VIEW_HEADING[12:24]), ix[12:24])  # elevation 0: the level row
    for a in (-0.01, 2 * math.pi - 0.01, 2 * math.pi, -2 * math.pi, 4 * math.pi + 0.2, -1e-20):
        assert int(view_index(a)) == 12, a
    assert int(view_index(-math.radians(30))) == 12 + 11
    assert int(view_index(math.radians(44), math.radians(50))) == 24 + 1
    assert int(view_index(0.0, -math.radians(80))) == 0  # clamped to the lowest row
    assert int(view_index(0.0, math.radians(80))) == 24


def test_turns_wrap_headings_and_clamp_elevations():
    assert int(turn(12, -1, 0)) == 23 and int(turn(23, 1, 0)) == 12
    assert int(turn(5, 0, -1)) == 5 and int(turn(29, 0, 1)) == 29
    assert int(turn(5, 0, 1)) == 17 and int(turn(17, 3, 1)) == 32
    assert np.array_equal(turn(np.arange(36), 0, 0), np.arange(36))


def test_wraps():
    a = np.array([0.0, math.pi, -math.pi, 3 * math.pi / 2, -0.01, 2 * math.pi - 0.01, 7.0])
    w = wrap(a)
    assert np.all((w >= -math.pi) & (w < math.pi))
    assert np.allclose(np.sin(w), np.sin(a)) and np.allclose(np.cos(w), np.cos(a))
    assert w[1] == -math.pi and w[3] == pytest.approx(-math.pi / 2)
    p = wrap_2pi(a)
    assert np.all((p >= 0) & (p < 2 * math.pi)) and p[4] == pytest.approx(2 * math.pi - 0.01)


def test_angle_feature_values():
    f = angle_feature([0.0, math.pi / 2, -math.pi / 6], [0.0, math.pi / 6, -math.pi / 6])
    s = math.sqrt(3) / 2
    expect = [[0, 1, 0, 1], [1, 0, 0.5, s], [-0.5, s, -0.5, s]]
    assert f.dtype == np.float32 and f.shape == (3, 4)
    assert np.allclose(f, expect, atol=1e-7)
    tiled = angle_feature(math.pi / 2, 0.0, tile=3)
    assert tiled.shape == (12,) and np.allclose(tiled, [1, 0, 0, 1] * 3, atol=1e-7)


def test_numpy_and_torch_agree():
    rng = np.random.default_rng(0)
    h, e = rng.uniform(-4, 4, (5, 36)), rng.uniform(-1, 1, (36,))
    for tile in (1, 8):
        t = angle_feature_torch(torch.from_numpy(h), torch.from_numpy(e), tile)
        assert t.shape == (5, 36, 4 * tile)
        assert np.allclose(t.float().numpy(), angle_feature(h, e, tile), atol=1e-6)
        t32 = angle_feature_torch(torch.from_numpy(h).float(), torch.from_numpy(e).float(), tile)
        assert t32.dtype == torch.float32 and np.allclose(t32.numpy(), angle_feature(h, e, tile), atol=1e-6)
    k = torch.arange(N_VIEWS)
    assert np.allclose(view_heading_torch(k, torch.float64).numpy(), view_heading(np.arange(N_VIEWS)), atol=0)
    assert np.array_equal(view_elevation_torch(k, torch.float64).numpy(), VIEW_ELEVATION)
