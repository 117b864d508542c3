import math

import numpy as np

from stages.speaker.data import trajectory_angle_features, trajectory_inputs, trajectory_view_indices, view_towards


def test_view_towards_follows_design_conventions():
    o = (0.0, 0.0, 1.5)
    assert view_towards(o, (0, 3, 1.5)) == 12  # +y is heading 0, level row
    assert view_towards(o, (3, 0, 1.5)) == 12 + 3  # +x is 90 degrees clockwise
    assert view_towards(o, (-3, 0, 1.5)) == 12 + 9
    assert view_towards(o, (0, -3, 1.5)) == 12 + 6
    assert view_towards(o, (0, 2, 1.5 + 2 * math.tan(math.radians(35)))) == 24  # up the stairs
    assert view_towards(o, (0, 2, 1.5 - 2 * math.tan(math.radians(35)))) == 0  # down
    assert view_towards(o, (1, 1, 1.5)) in (12 + 1, 12 + 2)  # 45 degrees: either neighbour


def test_trajectory_views_and_relative_angles():
    pos = {"a": (0, 0, 0), "b": (0, 2, 0), "c": (2, 2, 0)}
    ix = trajectory_view_indices(pos, ["a", "b", "c"], heading=math.pi / 2)
    # a->b north (0), b->c east (3); at the goal the agent faces east, level.
    assert ix.tolist() == [12, 15, 15]
    ang = trajectory_angle_features(ix, heading=math.pi / 2)
    rel = np.arctan2(ang[:, 0], ang[:, 1])
    # Step 0: the view is 90 degrees left of the start heading; step 1: 90 right of north.
    np.testing.assert_allclose(rel, [-math.pi / 2, math.pi / 2, 0.0], atol=1e-6)
    np.testing.assert_allclose(ang[:, 3], 1.0)
    ix2, ang2 = trajectory_inputs(pos, ["a", "b", "c"], math.pi / 2)
    assert ix2.tolist() == ix.tolist() and np.allclose(ang2, ang)


def test_single_viewpoint_trajectory_looks_ahead():
    ix = trajectory_view_indices({"a": (0, 0, 0)}, ["a"], heading=math.radians(61))
    assert ix.tolist() == [14]


def test_unknown_viewpoint_is_a_data_error(tmp_path):
    import json

    import pytest

    from schemas.errors import DataError
    from stages.speaker.data import house_trajectory_features

    (tmp_path / "connectivity").mkdir()
    pose = [1, 0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 1.5, 0, 0, 0, 1]
    entries = [{"image_id": "a", "pose": pose, "included": True, "visible": [False], "unobstructed": [False], "height": 1.5}]
    (tmp_path / "connectivity" / "h1_connectivity.json").write_text(json.dumps(entries))
    with pytest.raises(DataError, match="'zz'"):
        house_trajectory_features(None, tmp_path, "h1", [(["a", "zz"], 0.0)])


def test_trajectory_features_store_each_viewpoint_once_and_concatenate():
    import torch

    from stages.speaker.data import TrajectoryFeatures

    def house(n_vp, steps, value):
        return TrajectoryFeatures(views=torch.full((n_vp, 36, 2), float(value)) + torch.arange(n_vp)[:, None, None],
                                  vp=torch.arange(steps)[None] % n_vp, view_ix=torch.zeros(1, steps, dtype=torch.long),
                                  angles=torch.ones(1, steps, 4), steps=torch.tensor([steps]))

    both = TrajectoryFeatures.concat([house(2, 2, 0), house(3, 3, 10)])
    assert both.views.shape == (5, 36, 2) and both.vp.shape == (2, 3)
    pano, view_ix, angles, steps = both.batch(torch.tensor([1]))
    # The second house's viewpoints follow the first's: its rows index views 2, 3, 4.
    assert pano[0, :, 0, 0].tolist() == [10.0, 11.0, 12.0]
    assert steps.tolist() == [3]
    first = both.batch(torch.tensor([0]))[2]
    assert first[0, 2].tolist() == [0.0, 0.0, 0.0, 0.0]  # padding past the first house's 2 steps
