"""Matterport3DSimulator skyboxes: six cube faces <-> our equirectangular panoramas.

What the simulator reads (``src/lib/NavGraph.cpp``, ``MatterSim.cpp`` and its two shaders, at
peteanderson80/Matterport3DSimulator 589d091):

- ``<dataset>/<scan>/matterport_skybox_images/<vp>_skybox_small.jpg``: six square faces side by
  side, 512x512 each in the released data (the simulator takes ``cols / 6``). Position ``i`` of the
  strip is face ``i`` of the Matterport3D download, ``<pano>_skybox<i>_sami.jpg`` (1024x1024), as
  ``scripts/downsize_skybox.py`` concatenates them. NavGraph uploads position 0, 1, 2, 3, 4, 5 as the
  OpenGL cube-map faces +Y, +Z, +X, -Z, -X, -Y (``FACES``), row 0 of each face as texture row t = 0.
- ``<vp>_skybox_depth_small.png``: the same layout, 16-bit, the Euclidean distance from the camera
  centre in Matterport3D depth units, 0.25 mm (4000 per metre; ``scripts/depth_to_skybox.py``
  converts the undistorted depth images' z-distance to it), 0 = no reading. The simulator turns
  it back into z-distance in the same units when it renders depth.

Where a texel looks. The simulator draws a cube around the camera, looks its texture up with the
untransformed cube vertex ``r`` (the face and (s, t) per the OpenGL cube-map rule), places the cube
with the pose's rotation ``R`` (``Model = R * Scale``) and views it with
``RotateX(-pi/2 + elevation) * RotateZ(pi + heading)``; ``glReadPixels`` fills the image from its
bottom row. Worked through, the pixel whose DESIGN.md ray (heading from +y clockwise, elevation up,
image x right, y down) is the world direction ``w`` shows the texel at ``r = -R^T w``. So a texel
at cube direction ``r`` must hold what the camera sees along ``w = -R r``. For Matterport3D poses
(and ours, ``stages.world.stage.pose_matrix``) ``R`` maps the cube's +y to world down, so face 0
looks up, face 5 down and 1-4 are upright views: with our poses, 1 looks along -y (heading 180),
2 along -x, 3 along +y (heading 0), 4 along +x.

Our panoramas (``schemas.house.EQUIRECT_CONVENTION``) are world-aligned, so the conversions take
the pose rotation and work for any rotation, real Matterport3D ones included. RGB is bilinear,
depth and labels nearest (a blend across an edge would invent a surface). Arrays are RGB; the
file helpers convert to and from OpenCV's BGR.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

SKYBOX_DIR = "matterport_skybox_images"
FACE_SIZE = 512  # the simulator's "_small" faces; the download's _sami faces are 1024
SAMI_FACE_SIZE = 1024
DEPTH_UNITS_PER_METRE = 4000  # Matterport3D depth: 0.25 mm per unit
FACES = ("+y", "+z", "+x", "-z", "-x", "-y")  # cube-map face at each position of the strip


def rgb_name(vp: str) -> str:
    return f"{vp}_skybox_small.jpg"


def depth_name(vp: str) -> str:
    return f"{vp}_skybox_depth_small.png"


def sami_name(pano: str, face: int) -> str:
    """A face of the Matterport3D download (``v1/scans/<scan>/matterport_skybox_images/``)."""
    return f"{pano}_skybox{face}_sami.jpg"


def pose_rotation(pose: Sequence[float]) -> np.ndarray:
    """The 3x3 rotation block of a row-major 4x4 connectivity pose."""
    return np.asarray(pose, dtype=np.float64).reshape(4, 4)[:3, :3]


# The OpenGL cube-map rule (OpenGL 4.6, table 8.19): for the face of the major axis, the texel
# column s and row t in [-1, 1] are sc / |ma| and tc / |ma|, with (axis, sign, sc, tc) below.
# Each row: the axis index, its sign, then sc and tc as (axis, sign) of r.
_CUBE_RULE = {
    "+x": (0, +1, (2, -1), (1, -1)),
    "-x": (0, -1, (2, +1), (1, -1)),
    "+y": (1, +1, (0, +1), (2, +1)),
    "-y": (1, -1, (0, +1), (2, -1)),
    "+z": (2, +1, (0, +1), (1, -1)),
    "-z": (2, -1, (0, -1), (1, -1)),
}


def _face_texel_dirs(face: str, n: int) -> np.ndarray:
    """Cube directions r (n, n, 3) of the texel centres of one face, rows top to bottom."""
    axis, sign, (sa, ss), (ta, ts) = _CUBE_RULE[face]
    c = (np.arange(n) + 0.5) / n * 2 - 1
    tc, sc = np.meshgrid(c, c, indexing="ij")  # row index first
    r = np.empty((n, n, 3))
    r[..., axis] = sign
    r[..., sa] = ss * sc
    r[..., ta] = ts * tc
    return r


def face_directions(face_size: int, rotation: np.ndarray) -> np.ndarray:
    """World directions (6, n, n, 3), unit length, that the texels of the six faces show."""
    r = np.stack([_face_texel_dirs(f, face_size) for f in FACES])
    w = -(r @ np.asarray(rotation, dtype=np.float64).T)  # w = -R r for every texel
    return w / np.linalg.norm(w, axis=-1, keepdims=True)


def _pano_coords(dirs: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (x in a panorama padded by one wrapped column a side, y) of directions."""
    heading = np.arctan2(dirs[..., 0], dirs[..., 1])
    elevation = np.arctan2(dirs[..., 2], np.hypot(dirs[..., 0], dirs[..., 1]))
    x = (heading / (2 * math.pi) + 0.5) * width - 0.5 + 1.0
    y = (0.5 - elevation / math.pi) * height - 0.5
    return x.astype(np.float32), y.astype(np.float32)


@functools.lru_cache(maxsize=8)
def _face_maps(rotation: bytes, face_size: int, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.remap``'s maps from the six faces to the panorama, kept for the next call with the
    same pose: a viewpoint's RGB and depth share them, and procedural houses share one pose."""
    rot = np.frombuffer(rotation, dtype=np.float64).reshape(3, 3)
    dirs = face_directions(face_size, rot).reshape(6 * face_size, face_size, 3)
    maps = _pano_coords(dirs, height, width)
    for m in maps:
        m.flags.writeable = False  # shared between calls
    return maps


def _interp(nearest: bool) -> int:
    return cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR


def pano_to_faces(pano: np.ndarray, rotation: np.ndarray, face_size: int = FACE_SIZE,
                  nearest: bool = False) -> np.ndarray:
    """The six faces (6, n, n[, C]) of an equirectangular panorama (H, W[, C]), in strip order.

    ``nearest`` for depth and label maps; bilinear otherwise.
    """
    h, w = pano.shape[:2]
    rotation = np.ascontiguousarray(rotation, dtype=np.float64)
    x, y = _face_maps(rotation.tobytes(), face_size, h, w)
    padded = np.concatenate([pano[:, -1:], pano, pano[:, :1]], axis=1)  # heading wraps round
    out = cv2.remap(padded, x, y, _interp(nearest), borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(6, face_size, face_size, *pano.shape[2:])


def _face_coords(r: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Strip position, column and row (pixel coordinates) of the texel each cube direction hits."""
    absr = np.abs(r)
    major = np.argmax(absr, axis=-1)
    positive = np.take_along_axis(r, major[..., None], -1)[..., 0] > 0
    position = np.full(r.shape[:-1], -1, np.int64)
    col = np.zeros(r.shape[:-1], np.float32)
    row = np.zeros(r.shape[:-1], np.float32)
    for k, face in enumerate(FACES):
        axis, sign, (sa, ss), (ta, ts) = _CUBE_RULE[face]
        hit = (major == axis) & (positive == (sign > 0))
        ma = absr[hit, axis]
        position[hit] = k
        col[hit] = ((ss * r[hit, sa] / ma + 1) / 2 * n - 0.5).astype(np.float32)
        row[hit] = ((ts * r[hit, ta] / ma + 1) / 2 * n - 0.5).astype(np.float32)
    return position, col, row


def faces_to_pano(faces: np.ndarray, rotation: np.ndarray, size: tuple[int, int],
                  nearest: bool = False) -> np.ndarray:
    """The equirectangular panorama (H, W[, C]) of six faces (6, n, n[, C]) in strip order."""
    from stages.world.render import equirect_directions

    height, width = size
    n = faces.shape[1]
    if faces.shape[0] != 6 or faces.shape[2] != n:
        raise ValueError(f"faces must be (6, n, n[, C]), got {faces.shape}")
    w = equirect_directions(width, height).astype(np.float64)
    r = -(w @ np.asarray(rotation, dtype=np.float64))  # r = -R^T w, row vectors
    position, col, row = _face_coords(r, n)
    out = np.zeros((height, width, *faces.shape[3:]), faces.dtype)
    for k in range(6):
        hit = position == k
        # Each face on its own, clamped at its edges: neighbours in the strip are not neighbours
        # on the cube, so a sample must never reach across into the next face of the strip.
        mx = np.where(hit, col, 0).astype(np.float32)
        my = np.where(hit, row, 0).astype(np.float32)
        sampled = cv2.remap(np.ascontiguousarray(faces[k]), mx, my, _interp(nearest),
                            borderMode=cv2.BORDER_REPLICATE)
        out[hit] = sampled[hit]
    return out


def faces_to_strip(faces: np.ndarray) -> np.ndarray:
    """(n, 6n[, C]): the faces side by side, the layout of ``_skybox_small.jpg``."""
    return np.concatenate(list(faces), axis=1)


def strip_to_faces(strip: np.ndarray) -> np.ndarray:
    """(6, n, n[, C]) from a strip, cut as NavGraph cuts it (``cols / 6`` wide)."""
    n = strip.shape[1] // 6
    if strip.shape[1] != 6 * n or strip.shape[0] != n:
        raise ValueError(f"a skybox strip is n x 6n, got {strip.shape[:2]}")
    return np.stack([strip[:, k * n:(k + 1) * n] for k in range(6)])


def depth_mm_to_skybox(depth_mm: np.ndarray) -> np.ndarray:
    """Ray distance in mm (0 = no hit) -> Matterport3D units (0.25 mm), clipped at 16.38 m."""
    units = depth_mm.astype(np.int64) * (DEPTH_UNITS_PER_METRE // 1000)
    return np.clip(units, 0, np.iinfo(np.uint16).max).astype(np.uint16)


def skybox_to_depth_mm(depth_units: np.ndarray) -> np.ndarray:
    """Matterport3D depth units (0.25 mm, 0 = no reading) -> our millimetres (rounded)."""
    per_mm = DEPTH_UNITS_PER_METRE // 1000
    return ((depth_units.astype(np.int64) + per_mm // 2) // per_mm).astype(np.uint16)


def write_skybox(folder: Path, vp: str, rgb_faces: np.ndarray, depth_faces: np.ndarray | None = None,
                 jpeg_quality: int = 95) -> list[Path]:
    """Write ``<vp>_skybox_small.jpg`` (and ``_skybox_depth_small.png``) into ``folder``.

    ``rgb_faces`` (6, n, n, 3) uint8 RGB; ``depth_faces`` (6, n, n) uint16 in Matterport3D units.
    Returns the paths written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / rgb_name(vp)]
    ok, buf = cv2.imencode(".jpg", faces_to_strip(rgb_faces)[:, :, ::-1],
                           [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    if not ok:
        raise RuntimeError(f"could not encode the skybox of {vp} as JPEG")
    paths[0].write_bytes(buf.tobytes())
    if depth_faces is not None:
        if depth_faces.dtype != np.uint16:
            raise ValueError(f"depth faces must be uint16 Matterport3D units, not {depth_faces.dtype}")
        ok, buf = cv2.imencode(".png", faces_to_strip(depth_faces))
        if not ok:
            raise RuntimeError(f"could not encode the depth skybox of {vp} as PNG")
        paths.append(folder / depth_name(vp))
        paths[1].write_bytes(buf.tobytes())
    return paths


def read_skybox(folder: Path, vp: str, depth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """(RGB faces (6, n, n, 3) uint8, depth faces (6, n, n) uint16 or None when absent)."""
    from schemas.errors import DataError

    folder = Path(folder)
    bgr = cv2.imread(str(folder / rgb_name(vp)), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DataError(folder / rgb_name(vp), vp, None, "missing or unreadable skybox image")
    d = None
    if depth and (folder / depth_name(vp)).is_file():
        d = cv2.imread(str(folder / depth_name(vp)), cv2.IMREAD_ANYDEPTH)
        if d is None or d.dtype != np.uint16:
            raise DataError(folder / depth_name(vp), vp, None, "depth skybox is not a 16-bit PNG")
        d = strip_to_faces(d)
    return strip_to_faces(np.ascontiguousarray(bgr[:, :, ::-1])), d


def read_sami_faces(folder: Path, pano: str, face_size: int = FACE_SIZE) -> np.ndarray:
    """The six ``<pano>_skybox<i>_sami.jpg`` faces of a Matterport3D download, RGB, resized with
    INTER_AREA to ``face_size`` as ``downsize_skybox.py`` does (no resize at their own size)."""
    from schemas.errors import DataError

    faces = []
    for i in range(6):
        path = Path(folder) / sami_name(pano, i)
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DataError(path, pano, None, "missing or unreadable skybox face")
        if bgr.shape[0] != bgr.shape[1]:
            raise DataError(path, pano, None, f"skybox face is not square: {bgr.shape[1]}x{bgr.shape[0]}")
        if bgr.shape[0] != face_size:
            bgr = cv2.resize(bgr, (face_size, face_size), interpolation=cv2.INTER_AREA)
        faces.append(bgr[:, :, ::-1])
    return np.ascontiguousarray(np.stack(faces))
