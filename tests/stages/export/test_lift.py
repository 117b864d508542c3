"""A lifted panorama (stages/export/lift.py) puts each pixel's ray on the surface its depth says.

Constructed case: one camera in a closed box room whose panorama has a window of sky (depth 0,
as the renderer writes where a ray leaves the house). Rays cast into the lifted piece must
meet the box where the depth says, and the sky must stay open.
"""
from __future__ import annotations

import numpy as np
import pytest

from stages.export.lift import View, lift
from stages.world.render import equirect_directions

HALF = np.array([2.0, 3.0])  # the box's half sizes in x, y (m)
FLOOR, CEILING = -1.5, 1.2  # below and above the camera (m)
CENTRE = np.array([0.4, -0.7, 1.5])


def box_depth(w: int = 256, h: int = 128, window: bool = True) -> np.ndarray:
    """Distance along each pixel's ray to the box around the camera; 0 in the window."""
    d = equirect_directions(w, h).astype(np.float64)
    with np.errstate(divide="ignore"):
        tx = np.where(d[..., 0] != 0, HALF[0] / np.abs(d[..., 0]), np.inf)
        ty = np.where(d[..., 1] != 0, HALF[1] / np.abs(d[..., 1]), np.inf)
        tz = np.where(d[..., 2] > 0, CEILING / np.where(d[..., 2] > 0, d[..., 2], 1),
                      np.where(d[..., 2] < 0, FLOOR / np.where(d[..., 2] < 0, d[..., 2], 1), np.inf))
    depth = np.minimum(np.minimum(tx, ty), tz)
    if window:
        heading = np.degrees(np.arctan2(d[..., 0], d[..., 1]))
        elevation = np.degrees(np.arcsin(np.clip(d[..., 2], -1, 1)))
        depth[(np.abs(heading - 10) < 25) & (elevation > -5) & (elevation < 25)] = 0.0
    return depth


def cast(piece, dirs: np.ndarray) -> np.ndarray:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(piece.points.astype(np.float32)), o3d.core.Tensor(piece.faces.astype(np.uint32)))
    rays = np.concatenate([np.broadcast_to(CENTRE, dirs.shape), dirs], axis=1).astype(np.float32)
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)


@pytest.mark.parametrize("window", [False, True])
def test_a_lifted_room_shows_its_camera_what_its_depth_says(window):
    depth = box_depth(window=window)
    [piece] = lift([View("vp", CENTRE, depth)])
    # No surface at the camera itself: a ray that saw sky has no vertex there (before the fix of
    # 2026-12-25 a triangle with one hit corner was lifted with its no-hit corners at the camera).
    assert np.linalg.norm(piece.points - CENTRE, axis=1).min() > 0.5
    dirs = equirect_directions(*depth.shape[::-1]).reshape(-1, 3)
    t, d = cast(piece, dirs), depth.reshape(-1)
    hit = d > 0
    right = np.abs(t[hit] - d[hit]) <= 0.03 + 0.02 * d[hit]
    assert right.mean() > 0.995, right.mean()
    if window:
        # The sky stays open but for the fringe carried half a pixel into it along its border.
        assert np.isfinite(t[~hit]).mean() < 0.1 and (~hit).sum() > 500
