"""Skyboxes: the simulator's face order and orientation, both conversions, depth units, files."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from schemas.views import VIEW_ELEVATION, VIEW_HEADING
from stages.world import skybox
from stages.world.render import equirect_directions
from stages.world.stage import pose_matrix
from stages.world.views import pano_to_views

OUR_R = skybox.pose_rotation(pose_matrix((1.0, 2.0, 1.5)))


def _random_rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _pattern_pano(h: int = 256, w: int = 512) -> np.ndarray:
    """A smooth, asymmetric panorama: colour from the direction plus a slow ripple."""
    d = equirect_directions(w, h).astype(np.float64)
    ripple = np.sin(3 * np.arctan2(d[..., 0], d[..., 1]) + 2 * d[..., 2])[..., None]
    return np.clip(127.5 * (1 + 0.8 * d) + 20 * ripple, 0, 255).astype(np.uint8)


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * math.log10(255.0 ** 2 / mse)


# --- an independent model of the simulator's renderer, from MatterSim.cpp and the GL spec ---

def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _gl_cube_lookup(strip_faces: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Nearest texel of an OpenGL cube map whose faces +X,-X,+Y,-Y,+Z,-Z are NavGraph's cuts."""
    targets = {"+x": 2, "-x": 4, "+y": 0, "-y": 5, "+z": 1, "-z": 3}  # NavGraph.cpp's Rects
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    ax = np.argmax(np.abs(r), axis=-1)
    out = np.zeros(r.shape[:-1] + strip_faces.shape[3:], strip_faces.dtype)
    n = strip_faces.shape[1]
    rules = {  # OpenGL 4.6 table 8.19: face: (selector, sc, tc, ma)
        "+x": ((ax == 0) & (rx > 0), -rz, -ry, rx), "-x": ((ax == 0) & (rx < 0), rz, -ry, rx),
        "+y": ((ax == 1) & (ry > 0), rx, rz, ry), "-y": ((ax == 1) & (ry < 0), rx, -rz, ry),
        "+z": ((ax == 2) & (rz > 0), rx, -ry, rz), "-z": ((ax == 2) & (rz < 0), -rx, -ry, rz),
    }
    for face, (sel, sc, tc, ma) in rules.items():
        s = (sc[sel] / np.abs(ma[sel]) + 1) / 2
        t = (tc[sel] / np.abs(ma[sel]) + 1) / 2
        col = np.clip((s * n).astype(int), 0, n - 1)
        row = np.clip((t * n).astype(int), 0, n - 1)  # row 0 of the uploaded image is t = 0
        out[sel] = strip_faces[targets[face]][row, col]
    return out


def _simulator_view(faces: np.ndarray, rotation: np.ndarray, heading: float, elevation: float,
                    size: tuple[int, int], vfov: float = math.radians(60)) -> np.ndarray:
    """What MatterSim's renderScene shows: eye = RotX(-pi/2+e) RotZ(pi+h) R r, read bottom-up."""
    h, w = size
    t = math.tan(vfov / 2)
    xs = ((np.arange(w) + 0.5) / w * 2 - 1) * t * w / h
    ys = ((np.arange(h) + 0.5) / h * 2 - 1) * t  # glReadPixels: output row 0 is NDC y = -1
    x, y = np.meshgrid(xs, ys)
    eye = np.stack([x, y, -np.ones_like(x)], -1)
    view = _rot(0, -math.pi / 2 + elevation) @ _rot(2, math.pi + heading)
    r = eye @ view @ rotation  # row vectors: r = R^T V^T eye (both orthonormal)
    return _gl_cube_lookup(faces, r)


@pytest.mark.parametrize("rotation", [OUR_R, _random_rotation(3)], ids=["our-pose", "random-pose"])
def test_simulator_model_shows_our_perspective_views(rotation):
    pano = _pattern_pano(512, 1024)
    faces = skybox.pano_to_faces(pano, rotation, face_size=256)
    views = pano_to_views(torch.from_numpy(pano).permute(2, 0, 1)[None].float(), (60, 80))[0]
    views = views.permute(0, 2, 3, 1).round().clamp(0, 255).byte().numpy()
    headings, elevations = VIEW_HEADING, VIEW_ELEVATION
    for ix in (0, 5, 12, 15, 18, 21, 30):  # down, level and up views all round
        sim = _simulator_view(faces, rotation, headings[ix], elevations[ix], (60, 80))
        assert _psnr(sim, views[ix]) > 30, ix


def test_face_order_and_orientation_of_our_pose():
    faces = skybox.face_directions(3, OUR_R)[:, 1, 1]  # the centre texel of each face
    np.testing.assert_allclose(faces, [[0, 0, 1], [0, -1, 0], [-1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, -1]],
                               atol=1e-12)
    # Faces 1-4 are upright and unmirrored: top row looks up, the right column to the right.
    d = skybox.face_directions(4, OUR_R)
    for k in range(1, 5):
        assert d[k, 0, :, 2].mean() > 0 > d[k, -1, :, 2].mean()
        fwd, right = d[k, 1:3, 1:3].mean((0, 1)), d[k, 1:3, -1] .mean(0)
        assert np.cross(fwd, right)[2] < 0  # turning from forward to right is clockwise from above


@pytest.mark.parametrize("rotation", [OUR_R, _random_rotation(7)], ids=["our-pose", "random-pose"])
def test_round_trip_rgb(rotation):
    pano = _pattern_pano()
    faces = skybox.pano_to_faces(pano, rotation, face_size=256)
    back = skybox.faces_to_pano(faces, rotation, pano.shape[:2])
    assert _psnr(back, pano) > 35


def test_round_trip_depth_is_nearest_and_in_matterport_units():
    rng = np.random.default_rng(0)
    depth = rng.integers(500, 9000, size=(64, 128)).astype(np.uint16)  # mm, blocky: no blending
    depth = np.kron(depth[::8, ::8], np.ones((8, 8), np.uint16))
    units = skybox.depth_mm_to_skybox(depth)
    assert units.dtype == np.uint16 and int(units[0, 0]) == 4 * int(depth[0, 0])
    faces = skybox.pano_to_faces(units, OUR_R, face_size=128, nearest=True)
    assert set(np.unique(faces)) <= set(np.unique(units))  # nearest: no value invented
    back = skybox.skybox_to_depth_mm(skybox.faces_to_pano(faces, OUR_R, depth.shape, nearest=True))
    assert np.mean(back == depth) > 0.97  # off only at block edges
    assert skybox.depth_mm_to_skybox(np.array([20000], np.uint16))[0] == 65535  # clipped, not wrapped
    assert skybox.skybox_to_depth_mm(np.array([4000], np.uint16))[0] == 1000


def test_seams_do_not_blend_neighbours_of_the_strip():
    # Each face one flat colour: a panorama sampled from it may hold only those six colours.
    colours = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 0], [0, 255, 255], [255, 0, 255]], np.uint8)
    faces = np.broadcast_to(colours[:, None, None], (6, 16, 16, 3)).copy()
    pano = skybox.faces_to_pano(faces, _random_rotation(1), (64, 128))
    assert {tuple(c) for c in pano.reshape(-1, 3)} <= {tuple(c) for c in colours}


def test_files_round_trip(tmp_path):
    pano = _pattern_pano(128, 256)
    faces = skybox.pano_to_faces(pano, OUR_R, face_size=64)
    depth = skybox.pano_to_faces(np.full((128, 256), 8000, np.uint16), OUR_R, face_size=64, nearest=True)
    paths = skybox.write_skybox(tmp_path, "abc", faces, depth)
    assert [p.name for p in paths] == ["abc_skybox_small.jpg", "abc_skybox_depth_small.png"]
    import cv2

    strip = cv2.imread(str(paths[0]))
    assert strip.shape == (64, 384, 3)
    rgb, d = skybox.read_skybox(tmp_path, "abc")
    assert rgb.shape == (6, 64, 64, 3) and _psnr(rgb, faces) > 30
    np.testing.assert_array_equal(d, depth)
    # The download's six _sami faces, merged as downsize_skybox.py merges them.
    for i in range(6):
        cv2.imwrite(str(tmp_path / skybox.sami_name("abc", i)), np.ascontiguousarray(np.repeat(np.repeat(faces[i], 2, 0), 2, 1)[:, :, ::-1]))
    merged = skybox.read_sami_faces(tmp_path, "abc", face_size=64)
    assert _psnr(merged, faces) > 30
