"""Renderer and views against known geometry and the conventions of docs/design.md."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from schemas.views import VIEW_ELEVATION, VIEW_HEADING
from stages.world.furnish import WALL_T
from stages.world.house import generate_house
from stages.world.navgraph import build_graph
from stages.world.render import Renderer, equirect_directions
from stages.world.views import pano_to_views, view_rays


@pytest.fixture(scope="module")
def scene():
    house = generate_house(np.random.default_rng(7), 5, 6)
    renderer = Renderer(house)
    graph = build_graph(house, renderer, np.random.default_rng(7), 2.0, 4.0, 0.6)
    return house, renderer, graph


def _hit_points(frame, origin, w, h):
    d = equirect_directions(w, h).reshape(-1, 3)
    return origin + d * (frame.depth.reshape(-1, 1) / 1000.0)


def test_depth_matches_walls_floor_and_ceiling(scene):
    house, renderer, graph = scene
    w, h = 256, 128
    for i in range(0, len(graph.ids), 3):
        origin = graph.positions[i]
        frame = renderer.pano(origin, w, h)
        assert (frame.depth > 0).all(), "houses are closed: every ray hits something"
        p = _hit_points(frame, origin, w, h)
        sem = frame.sem.reshape(-1)
        assert np.abs(p[sem == 17, 2] - house.height).max() < 0.01  # ceiling
        floor = p[sem == 2, 2]
        assert floor.size and np.abs(floor).max() < 0.02  # floor (rugs are 1 cm)
        walls = p[sem == 1]
        # wall faces, plus the ends of wall pieces at door openings
        planes_x = [v for r in house.rooms for v in (r.x0 + WALL_T, r.x1 - WALL_T, r.x0, r.x1)]
        planes_y = [v for r in house.rooms for v in (r.y0 + WALL_T, r.y1 - WALL_T, r.y0, r.y1)]
        for d in house.doors:
            (planes_y if d.axis == "x" else planes_x).extend([d.s0, d.s1])
        planes_x, planes_y = np.array(planes_x), np.array(planes_y)
        dx = np.abs(walls[:, :1] - planes_x[None]).min(1)
        dy = np.abs(walls[:, 1:2] - planes_y[None]).min(1)
        lintel = np.abs(walls[:, 2] - 2.1) < 0.01  # underside of the wall above a door
        ok = (np.minimum(dx, dy) < 0.01) | lintel
        assert np.mean(ok) > 0.995, walls[~ok][:5]


def test_new_directions_in_a_reused_array_are_cast_afresh(scene):
    """Rays are cached per directions array; an array refilled in place (or a new one at a freed
    one's address) must not be cast with the old directions."""
    house, renderer, graph = scene
    origin = graph.positions[1].astype(np.float32)
    dirs = equirect_directions(64, 32).copy()
    first = renderer.render_rays(origin, dirs)
    dirs[:] = -dirs  # same array, same address, new directions
    again = renderer.render_rays(origin, dirs)
    np.testing.assert_array_equal(again.depth, renderer.render_rays(origin, dirs.copy()).depth)
    assert not np.array_equal(again.depth, first.depth)


def test_shading_kernel_matches_its_array_formulation(scene):
    """The per-ray kernel against the same arithmetic written as plain numpy array operations
    (an independent reference): barycentric (u, v, shade), texel lookup, depth, labels."""
    house, renderer, graph = scene
    origin = graph.positions[1].astype(np.float32)
    dirs = equirect_directions(128, 64)
    frame = renderer.render_rays(origin, dirs)
    out = renderer.cast(origin, dirs)
    t = out["t_hit"].numpy().reshape(-1)
    p = np.minimum(out["primitive_ids"].numpy().reshape(-1).astype(np.int64), renderer.n_tri)
    b = out["primitive_uvs"].numpy().reshape(-1, 2)
    a = renderer.attr[p]  # (N, 3, 3): vertex 0's (u, v, shade), then the differences to 1 and 2
    u, v, shade = (a[:, 0] + a[:, 1] * b[:, :1] + a[:, 2] * b[:, 1:]).T
    mask = renderer.tex_size - 1
    index = renderer.mat_base[p] + ((np.floor(v).astype(np.int32) & mask) << renderer.row_shift) + (np.floor(u).astype(np.int32) & mask)
    texel = renderer.texels[index].view(np.uint8).reshape(-1, 4)[:, :3]
    rgb = (texel.astype(np.float32) * shade[:, None]).astype(np.uint8)
    depth = np.where(p == renderer.n_tri, 0, np.minimum(t * np.float32(1000) + np.float32(0.5), 65535)).astype(np.uint16)
    np.testing.assert_array_equal(frame.rgb.reshape(-1, 3), rgb)
    np.testing.assert_array_equal(frame.depth.reshape(-1), depth)
    np.testing.assert_array_equal(frame.sem.reshape(-1), renderer.labels[p] & 0xFFFF)
    np.testing.assert_array_equal(frame.inst.reshape(-1), renderer.labels[p] >> 16)
    assert len(np.unique(frame.inst)) > 5 and frame.rgb.std() > 10


def test_object_appears_where_geometry_says(scene):
    house, renderer, graph = scene
    w, h = 512, 256
    big = [o for o in house.objects if o.category in ("bed", "sofa", "counter", "wardrobe", "dining_table", "refrigerator",
                                                       "bookshelf", "toilet", "vanity", "dresser", "washer")]
    checked = hits = 0
    for i in range(len(graph.ids)):
        origin = graph.positions[i]
        frame = None
        for o in big:
            if o.room != graph.rooms[i]:
                continue
            c = (o.lo + o.hi) / 2
            d = c - origin
            heading, elev = np.arctan2(d[0], d[1]), np.arctan2(d[2], np.hypot(d[0], d[1]))
            # the convention, written out independently of the renderer
            u = int(np.floor((heading / (2 * np.pi) + 0.5) * w)) % w
            v = int(np.floor((0.5 - elev / np.pi) * h))
            frame = frame or renderer.pano(origin, w, h)
            checked += 1
            if frame.inst[v, u] == o.id:
                hits += 1
                from stages.world.catalog import mpcat40_index
                assert frame.sem[v, u] == mpcat40_index(o.category)
                ray = equirect_directions(w, h)[v, u]
                hit = origin + ray * frame.depth[v, u] / 1000.0
                assert (hit > o.lo - 0.01).all() and (hit < o.hi + 0.01).all()  # the hit lies on the object
    assert checked >= 5 and hits / checked > 0.6, (hits, checked)


def test_view_angles_follow_design():
    heading, elevation = VIEW_HEADING, VIEW_ELEVATION
    assert np.allclose(np.degrees(heading[:12]), np.arange(12) * 30)
    assert np.allclose(np.degrees(elevation[[0, 11, 12, 23, 24, 35]]), [-30, -30, 0, 0, 30, 30])
    rays = view_rays((4, 6))  # even sizes: the centre lies between the four middle pixels
    centre = rays[:, 1:3, 2:4].mean(axis=(1, 2))
    centre /= np.linalg.norm(centre, axis=1, keepdims=True)
    assert np.allclose(np.arctan2(centre[:, 0], centre[:, 1]) % (2 * np.pi), heading, atol=1e-5)
    assert np.allclose(np.arcsin(centre[:, 2]), elevation, atol=1e-5)
    # 4:3 and a 60 degree vertical field of view: top and bottom centre rays are 60 degrees apart
    r = view_rays((480, 640))[12]
    top, bottom = (r[0, 319] + r[0, 320]) / 2, (r[-1, 319] + r[-1, 320]) / 2
    ang = np.degrees(np.arccos(np.dot(top, bottom) / np.linalg.norm(top) / np.linalg.norm(bottom)))
    assert abs(ang - 60) < 0.2
    right = r[240, -1]
    assert right[0] > 0.5 and abs(right[1]) < 0.9  # heading 0 view: its right edge looks toward +x


def test_views_from_panorama_match_analytic_field():
    w, h = 256, 128
    d = equirect_directions(w, h)
    field = lambda v: np.stack([v[..., 0], v[..., 1], v[..., 2]])  # noqa: E731  the ray direction itself
    pano = torch.from_numpy(field(d)).float()[None]
    views = pano_to_views(pano, (24, 32))[0].permute(0, 2, 3, 1).numpy()
    want = view_rays((24, 32))
    err = np.linalg.norm(views - want, axis=-1)
    assert err.mean() < 0.02 and err.max() < 0.15  # includes the heading seam at +-180 degrees (view 6)


def test_pano_to_views_batched_differentiable_and_labels(scene):
    house, renderer, graph = scene
    panos = torch.rand(2, 3, 64, 128, requires_grad=True)
    out = pano_to_views(panos, (12, 16))
    assert out.shape == (2, 36, 3, 12, 16)
    out.sum().backward()
    assert panos.grad is not None and panos.grad.abs().sum() > 0
    # nearest sampling of the class map agrees with rendering the views directly
    origin = graph.positions[0]
    frame = renderer.pano(origin, 1024, 512)
    sem = torch.from_numpy(frame.sem.astype(np.int32))[None, None]
    from_pano = pano_to_views(sem, (30, 40), mode="nearest")[0, :, 0].numpy()
    direct = renderer.render_rays(origin, view_rays((30, 40))).sem
    assert from_pano.dtype == np.int32 and np.mean(from_pano == direct) > 0.9


def test_views_sampled_alone_equal_the_full_set():
    # The MCAP export samples only the views a path shows; its JPEGs must be the full set's.
    panos = torch.rand(2, 3, 64, 128)
    full = pano_to_views(panos, (12, 16))
    some = pano_to_views(panos, (12, 16), views=[35, 0, 17])
    assert some.shape == (2, 3, 3, 12, 16)
    assert torch.equal(some, full[:, [35, 0, 17]])
    labels = torch.randint(0, 40, (1, 1, 64, 128), dtype=torch.int32)
    assert torch.equal(pano_to_views(labels, (12, 16), "nearest", views=[5])[:, 0],
                       pano_to_views(labels, (12, 16), "nearest")[:, 5])


def test_png16_round_trips_through_cv2_and_pillow():
    import io

    import cv2
    from PIL import Image

    from stages.world.render import png16

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 65536, (33, 47)).astype(np.uint16),  # every byte value, odd sizes
              (np.arange(64)[:, None] * 1000 + np.arange(128)).astype(np.uint16),  # smooth, like depth
              np.zeros((1, 1), np.uint16)]
    for img in images:
        for up in (True, False):
            data = png16(img, up)
            np.testing.assert_array_equal(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED), img)
            decoded = Image.open(io.BytesIO(data))
            assert decoded.mode.startswith("I;16")
            np.testing.assert_array_equal(np.array(decoded), img)
    with pytest.raises(ValueError, match="uint16"):
        png16(np.zeros((2, 2), np.uint8), True)


def test_views_cut_first_under_inference_mode_still_train():
    """A model's evaluation (inference mode) may cut views first; its cached sampling grid must
    not be an inference tensor that a later training step cannot save for backward."""
    from stages.world import views

    size = (7, 9)  # a size no other test caches
    views._GRIDS.clear()
    with torch.inference_mode():
        pano_to_views(torch.rand(1, 3, 16, 32), size)
    panos = torch.rand(1, 3, 16, 32, requires_grad=True)
    pano_to_views(panos, size).sum().backward()
    assert panos.grad is not None
