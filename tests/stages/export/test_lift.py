"""A lifted panorama (stages/export/lift.py) puts each pixel's ray on the surface its depth says.

Constructed case: one camera in a closed box room whose panorama has a window of sky (depth 0,
as the renderer writes where a ray leaves the house). Rays cast into the lifted piece must
meet the box where the depth says, and the sky must stay open.
"""
from __future__ import annotations

import numpy as np
import pytest

from stages.export.lift import View, lift, lift_stride
from stages.world.render import equirect_directions

HALF = np.array([2.0, 3.0])  # the box's half sizes in x, y (m)
FLOOR, CEILING = -1.5, 1.2  # below and above the camera (m)
CENTRE = np.array([0.4, -0.7, 1.5])


def box_depth(w: int = 256, h: int = 128, window: bool = True, centre=CENTRE) -> np.ndarray:
    """Distance along each pixel's ray from ``centre`` to the box around it; 0 in the window."""
    d = equirect_directions(w, h).astype(np.float64)
    shift = np.asarray(centre) - CENTRE  # the box is fixed in the world: its walls move as the camera does
    half = np.stack([HALF[0] - shift[0] * np.sign(d[..., 0]), HALF[1] - shift[1] * np.sign(d[..., 1])], -1)
    floor, ceiling = FLOOR - shift[2], CEILING - shift[2]
    with np.errstate(divide="ignore"):
        tx = np.where(d[..., 0] != 0, half[..., 0] / np.abs(d[..., 0]), np.inf)
        ty = np.where(d[..., 1] != 0, half[..., 1] / np.abs(d[..., 1]), np.inf)
        tz = np.where(d[..., 2] > 0, ceiling / np.where(d[..., 2] > 0, d[..., 2], 1),
                      np.where(d[..., 2] < 0, floor / np.where(d[..., 2] < 0, d[..., 2], 1), np.inf))
    depth = np.minimum(np.minimum(tx, ty), tz)
    if window:
        heading = np.degrees(np.arctan2(d[..., 0], d[..., 1]))
        elevation = np.degrees(np.arcsin(np.clip(d[..., 2], -1, 1)))
        depth[(np.abs(heading - 10) < 25) & (elevation > -5) & (elevation < 25)] = 0.0
    return depth


def cast(pieces, dirs: np.ndarray, centre=CENTRE) -> np.ndarray:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for piece in pieces if isinstance(pieces, list) else [pieces]:
        scene.add_triangles(o3d.core.Tensor(piece.points.astype(np.float32)), o3d.core.Tensor(piece.faces.astype(np.uint32)))
    rays = np.concatenate([np.broadcast_to(centre, dirs.shape), dirs], axis=1).astype(np.float32)
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)


@pytest.mark.parametrize("window, stride", [(False, 1), (True, 1), (True, 2)])
def test_a_lifted_room_shows_its_camera_what_its_depth_says(window, stride):
    depth = box_depth(window=window)
    [piece] = lift([View("vp", CENTRE, depth)], stride)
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


def test_the_stride_divides_the_panorama_and_keeps_at_least_the_width():
    assert lift_stride((256, 512), 256) == 2 and lift_stride((256, 512), 0) == 1
    assert lift_stride((256, 512), 1024) == 1 and lift_stride((256, 512), 100) == 4  # 512 // 100 is 5, which does not divide 256
    assert lift_stride((100, 300), 100) == 2  # 3 does not divide 100


@pytest.mark.parametrize("stride", [1, 2])
def test_each_vertex_is_textured_by_its_own_pixel(stride):
    """A vertex's texture coordinate is where its ray meets the panorama (u: heading, v: elevation)."""
    depth = box_depth()
    [piece] = lift([View("vp", CENTRE, depth)], stride)
    ray = piece.points - CENTRE
    elevation = np.arcsin(ray[:, 2] / np.linalg.norm(ray, axis=1))
    side = np.abs(elevation) < np.radians(80)  # off the pole caps, where heading is undefined
    heading = np.arctan2(ray[side, 0], ray[side, 1])
    u, v = piece.uv[side, 0], piece.uv[side, 1]
    pixel = 2 * np.pi / depth.shape[1]
    assert np.abs(np.angle(np.exp(1j * (heading - (u - 0.5) * 2 * np.pi)))).max() < 0.05 * pixel
    assert np.abs(elevation[side] - (v - 0.5) * np.pi).max() < 0.05 * pixel


@pytest.mark.parametrize("stride", [1, 2])
def test_two_views_share_the_room_without_gaps(stride):
    """Each point is kept by the nearer camera that sees it; together they show both cameras the room."""
    other = CENTRE + [1.2, 1.5, 0.0]
    views = [View("a", CENTRE, box_depth(window=False)), View("b", other, box_depth(window=False, centre=other))]
    pieces = lift(views, stride)
    assert [p.name for p in pieces] == ["a", "b"]
    for view in views:
        dirs = equirect_directions(*view.depth.shape[::-1]).reshape(-1, 3)
        t, d = cast(pieces, dirs, view.centre), view.depth.reshape(-1)
        right = np.abs(t - d) <= 0.03 + 0.02 * d
        assert right.mean() > 0.995, (view.name, right.mean())


@pytest.mark.parametrize("stride", [1, 2, 4])
def test_a_grid_vertex_projects_onto_itself(stride):
    """The projection ownership uses (``_grid_coords``) puts each lifted pixel's ray on its own vertex."""
    from stages.export.lift import _grid_coords, _grid_dirs, _phase

    h, w = 64 // stride, 128 // stride
    dirs = _grid_dirs(h, w, stride)
    _, phase = _phase(stride)
    for r in range(1, h + 1, 3):
        for c in range(0, w, 5):
            gy, x = _grid_coords(*(2.5 * dirs[r, c]), 2.5, h, w, phase)
            off = abs(x - c) % w
            assert abs(gy - r) < 1e-5 and min(off, w - off) < 1e-5, (r, c, gy, x)  # float32 rays
    gy, _ = _grid_coords(0.0, 0.0, 1.0, 1.0, h, w, phase)  # the zenith is pole row 0
    assert abs(gy) < 1e-9
