"""Equirectangular panoramas by ray casting (open3d RaycastingScene), with Lambert shading.

Equirectangular convention (also in schemas/house.py): column u of W has heading
``((u + 0.5) / W - 0.5) * 2 pi`` (the centre column looks along world +y, heading 0; heading grows
to the right, clockwise seen from above, heading = atan2(dx, dy)); row v of H has elevation
``(0.5 - (v + 0.5) / H) * pi`` (top row looks up). Panoramas are world-aligned: the rotation in a
viewpoint's pose is the camera that looks at heading 0, elevation 0.
Depth is the distance along the ray in millimetres (0 = nothing hit). A ray that hits nothing
reads the sky (``sky_colour``: a gradient from horizon to zenith with a glow round the sun), with
class and instance 0 (void) and depth 0, as Matterport3D's depth has no return there.
"""
from __future__ import annotations

import os
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numba
import numpy as np
import open3d as o3d

from stages.world.house import House
from stages.world.outdoor import OUTDOOR_TYPES

AMBIENT = 0.42
# the sun: direction (heading 135 deg, elevation 40 deg) and, on outdoor surfaces, its Lambert
# weight and the sky's fill light on top of AMBIENT
SUN = np.array([np.sin(0.75 * np.pi) * np.cos(0.7), np.cos(0.75 * np.pi) * np.cos(0.7), np.sin(0.7)], np.float32)
SUN_LIGHT = 0.45
SKY_LIGHT = 0.22
HORIZON = np.array([212.0, 224.0, 236.0], np.float32)
ZENITH = np.array([78.0, 128.0, 204.0], np.float32)


@lru_cache(maxsize=8)
def equirect_directions(width: int, height: int) -> np.ndarray:
    """Unit ray directions (H, W, 3) float32 of an equirectangular panorama."""
    heading = ((np.arange(width) + 0.5) / width - 0.5) * 2 * np.pi
    elevation = (0.5 - (np.arange(height) + 0.5) / height) * np.pi
    h, e = np.meshgrid(heading, elevation)
    d = np.stack([np.sin(h) * np.cos(e), np.cos(h) * np.cos(e), np.sin(e)], axis=-1).astype(np.float32)
    d.setflags(write=False)
    return d


@dataclass
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) uint16 millimetres
    sem: np.ndarray  # (H, W) uint16 mpcat40 index
    inst: np.ndarray  # (H, W) uint16 instance id


class Renderer:
    """Casts rays into one house; ``render_rays`` shades any rays, ``pano`` a full panorama.

    Lighting is Lambert from the lights of each surface's room plus ambient, evaluated once per
    vertex (walls, floors and ceilings are finely tessellated) and interpolated with the same
    barycentrics as the texture coordinates, so a panorama costs one cast, one gather and a
    texel lookup.
    """

    def __init__(self, house: House, nthreads: int = 0):
        soup = house.soup
        self.nthreads = nthreads
        self.scene = o3d.t.geometry.RaycastingScene()
        verts = soup.tris.reshape(-1, 3)
        self.scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(np.arange(len(verts), dtype=np.uint32).reshape(-1, 3)))
        textures, _ = house.bank.atlas()
        self.tex_size = ts = textures.shape[1]
        if ts & (ts - 1):
            raise ValueError("texture size must be a power of two")
        # Texels flat, indexed by (material, row, col), padded to 4 bytes: a gather of one uint32
        # per ray is much faster than one of 3-byte rows.
        rgbx = np.zeros((textures.size // 3, 4), np.uint8)
        rgbx[:, :3] = textures.reshape(-1, 3)
        self.texels = rgbx.view(np.uint32).reshape(-1)
        n_tri = len(soup.tris)
        # Shade capped at 1 so texel * shade never overflows a byte (no clamp per pixel).
        lights = house.lights[np.maximum(soup.room, 0)]
        outdoor = outdoor_triangles(house)
        if outdoor is not None:  # the ground (room -1) has no lamps
            lights = np.where((soup.room < 0)[:, None, None], np.float32(0.0), lights)
        shade = vertex_shading(soup.tris, lights)
        if outdoor is not None:
            shade += (outdoor * sun_shading(soup.tris))[:, None]
        shade = np.minimum(shade, 1.0)
        # Per triangle, one contiguous row (a ray reads one cache line): (u, v, shade) at vertex 0
        # and the differences to vertices 1 and 2. u, v are in texels, v negated so that
        # floor(v) & (ts - 1) is the image row (rows run down, v runs up). Row n_tri is the
        # sentinel a missed ray reads (its colour is the sky's, drawn by direction).
        val = np.concatenate([soup.uvs * np.array([ts, -ts], np.float32), shade[..., None]], axis=-1)  # (T, 3, 3)
        attr = np.stack([val[:, 0], val[:, 1] - val[:, 0], val[:, 2] - val[:, 0]], axis=1)
        self.attr = np.concatenate([attr, np.zeros((1, 3, 3))]).astype(np.float32)  # (T + 1, 3, 3)
        self.row_shift = int(np.log2(ts))
        self.mat_base = np.append(soup.material.astype(np.int32) * ts * ts, 0).astype(np.int32)
        # class | instance << 16, so one gather per ray fetches both labels
        self.labels = (np.append(soup.sem, 0).astype(np.uint32) | (np.append(soup.inst, 0).astype(np.uint32) << 16))
        self.n_tri = n_tri
        self._rays: tuple[np.ndarray, np.ndarray] | None = None  # (directions, their ray buffer)
        self._pool: ThreadPoolExecutor | None = None

    def _ray_buffer(self, dirs: np.ndarray) -> np.ndarray:
        # The buffer of the last directions is reused when the same read-only array comes again
        # (a cached panorama grid). It is matched by identity, with the array held, because a
        # data pointer alone is reused by the next array of that size once the first is freed.
        if self._rays is not None and self._rays[0] is dirs:
            return self._rays[1]
        buf = np.empty((*dirs.shape[:-1], 6), dtype=np.float32)
        buf[..., 3:] = dirs
        self._rays = (dirs, buf) if not dirs.flags.writeable else None
        return buf

    def cast(self, origin, dirs: np.ndarray) -> dict:
        """open3d's raw result for rays from one origin: t_hit, primitive_ids, primitive_uvs."""
        rays = self._ray_buffer(dirs)
        rays[..., :3] = origin
        return self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)

    @property
    def workers(self) -> int:
        """Threads for shading and encoding: the cast's own count (0 = all cores)."""
        return self.nthreads or os.cpu_count() or 1

    def _executor(self) -> ThreadPoolExecutor | None:
        # The shading kernel (numba, nogil), zlib and cv2's JPEG encoder release the GIL, so plain
        # threads scale; with one thread everything stays on the caller's thread, like the cast.
        if self.workers <= 1:
            return None
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix="render")
        return self._pool

    def render_rays(self, origin, dirs: np.ndarray) -> Frame:
        shape = dirs.shape[:-1]
        out = self.cast(np.asarray(origin, dtype=np.float32), dirs)
        t = out["t_hit"].numpy().reshape(-1)
        prim = out["primitive_ids"].numpy().reshape(-1)
        bary = out["primitive_uvs"].numpy().reshape(-1, 2)
        n = len(t)
        flat = np.ascontiguousarray(dirs.reshape(-1, 3), dtype=np.float32)
        rgb = np.empty((n, 3), np.uint8)
        depth, sem, inst = (np.empty(n, np.uint16) for _ in range(3))
        pool = self._executor()
        # Chunks of at least 16k rays, so small casts (views, line of sight) skip the pool.
        chunks = min(self.workers, n // 16384) if pool else 1
        if chunks <= 1:
            self._shade(slice(0, n), flat, t, prim, bary, rgb, depth, sem, inst)
        else:
            bounds = np.linspace(0, n, chunks + 1).astype(int)
            jobs = [pool.submit(self._shade, slice(a, b), flat, t, prim, bary, rgb, depth, sem, inst)
                    for a, b in zip(bounds[:-1], bounds[1:])]
            for j in jobs:
                j.result()
        return Frame(rgb.reshape(*shape, 3), depth.reshape(shape), sem.reshape(shape), inst.reshape(shape))

    def _shade(self, s: slice, dirs, t, prim, bary, rgb, depth, sem, inst) -> None:
        """Shades rays s of one cast into the output arrays (per ray, so chunks are independent)."""
        _shade_rays(s.start, s.stop, dirs, t, prim, bary, self.attr, self.mat_base,
                    self.texels, self.labels, self.n_tri, self.tex_size - 1, self.row_shift, rgb, depth, sem, inst)

    def encode(self, frame: Frame, jpeg_quality: int) -> dict[str, bytes]:
        """``encode_frame`` with the four images encoded concurrently on the renderer's threads."""
        return encode_frame(frame, jpeg_quality, self._executor())

    def pano(self, position, width: int, height: int) -> Frame:
        return self.render_rays(np.asarray(position, dtype=np.float32), equirect_directions(width, height))


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _shade_rays(start, stop, dirs, t, prim, bary, attr, mat_base, texels, labels, n_tri, mask, row_shift,
                rgb, depth, sem, inst):
    """Everything a ray needs after the cast, in one pass (numpy took nine gathers and a dozen
    array passes for the same): (u, v, shade) interpolated with the hit's barycentrics, the
    texel, the shaded colour, depth in millimetres and the two labels; a miss, the sky's colour
    in its direction. Float32 throughout, in the order the arrays would compute it. No GIL, so
    the renderer's threads shade chunks at once."""
    thousand, half, top = np.float32(1000.0), np.float32(0.5), np.float32(65535.0)
    for i in range(start, stop):
        p = min(np.int64(prim[i]), n_tri)  # a miss (0xFFFFFFFF) reads the sentinel row (void labels)
        if p == n_tri:
            _sky(dirs[i, 0], dirs[i, 1], dirs[i, 2], rgb, i)
            depth[i] = 0
            sem[i] = 0
            inst[i] = 0
            continue
        b0, b1 = bary[i, 0], bary[i, 1]
        a = attr[p]
        u = a[0, 0] + a[1, 0] * b0 + a[2, 0] * b1
        v = a[0, 1] + a[1, 1] * b0 + a[2, 1] * b1
        shade = a[0, 2] + a[1, 2] * b0 + a[2, 2] * b1
        index = mat_base[p] + ((np.int32(np.floor(v)) & mask) << row_shift) + (np.int32(np.floor(u)) & mask)
        texel = texels[index]
        for c in range(3):  # truncated to a byte; shade <= 1 so it never overflows
            rgb[i, c] = np.uint8(np.float32((texel >> (8 * c)) & 0xFF) * shade)
        depth[i] = np.uint16(min(t[i] * thousand + half, top))
        label = labels[p]
        sem[i] = label & 0xFFFF
        inst[i] = label >> 16


@numba.njit(cache=True, nogil=True, inline="always")
def _sky(dx, dy, dz, rgb, i):
    """The sky in direction d: horizon to zenith by the square root of the elevation's sine (a
    paler haze just below the horizon, where the ground plane ends), and a glow round the sun."""
    w = np.float32(np.sqrt(dz)) if dz > 0 else np.float32(0.0)
    dim = np.float32(1.0) + np.float32(0.25) * dz if dz < 0 else np.float32(1.0)
    c = dx * SUN[0] + dy * SUN[1] + dz * SUN[2]
    glow = np.float32(0.0)
    if c > 0:
        c2 = c * c
        c8 = c2 * c2 * c2 * c2
        c64 = c8 * c8 * c8 * c8 * c8 * c8 * c8 * c8
        glow = np.float32(0.12) * c8 + np.float32(0.6) * c64
    for k in range(3):
        v = (HORIZON[k] * (np.float32(1.0) - w) + ZENITH[k] * w) * dim
        v = v + (np.float32(255.0) - v) * glow
        rgb[i, k] = np.uint8(min(v, np.float32(255.0)))


def sky_colour(dirs: np.ndarray) -> np.ndarray:
    """(..., 3) uint8: what rays in directions ``dirs`` (..., 3) that hit nothing read."""
    flat = np.ascontiguousarray(dirs.reshape(-1, 3), dtype=np.float32)
    out = np.empty((len(flat), 3), np.uint8)
    _sky_all(flat, out)
    return out.reshape(*dirs.shape[:-1], 3)


@numba.njit(cache=True)
def _sky_all(dirs, out):
    for i in range(len(dirs)):
        _sky(dirs[i, 0], dirs[i, 1], dirs[i, 2], out, i)


def outdoor_triangles(house: House) -> np.ndarray | None:
    """(T,) float32, 1 on surfaces under the open sky, or None for a house without outdoor places
    (its render stays as it was): the ground (room -1), everything of an outdoor place's room,
    and faces that look out of every indoor room (the house's outer walls, seen from a patio)."""
    soup = house.soup
    kinds = np.array([r.type in OUTDOOR_TYPES for r in house.rooms] + [True])  # last: room -1
    if not kinds[:-1].any():
        return None
    out = kinds[soup.room]
    tris = soup.tris.astype(np.float64)
    n = face_normals(tris)
    probe = tris.mean(axis=1)[:, :2] + 0.02 * n[:, :2]
    inside = np.zeros(len(tris), bool)
    for r in house.rooms:
        if r.type not in OUTDOOR_TYPES:
            inside |= (r.x0 <= probe[:, 0]) & (probe[:, 0] <= r.x1) & (r.y0 <= probe[:, 1]) & (probe[:, 1] <= r.y1)
    return (out | ~inside).astype(np.float32)


def sun_shading(tris: np.ndarray) -> np.ndarray:
    """(T,) float32: the sky's fill and the sun's Lambert term of each triangle (no shadows)."""
    n = face_normals(tris)
    return (SKY_LIGHT + SUN_LIGHT * np.maximum(n @ SUN, 0.0)).astype(np.float32)


def face_normals(tris: np.ndarray) -> np.ndarray:
    """(T, 3) unit normals of triangles (T, 3, 3), in their dtype (right-hand winding)."""
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n


def vertex_shading(tris: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Lambert shade (T, 3) at each triangle vertex from its room's lights (T, L, 4), no shadows.

    Normals are the triangles' own (outward for the closed primitives houses are made of), so
    the lit side is the side a camera in the room sees.
    """
    n = face_normals(tris)
    to_l = lights[:, None, :, :3] - tris[:, :, None, :]  # (T, 3, L, 3)
    dist2 = np.einsum("tvlk,tvlk->tvl", to_l, to_l) + 1e-6
    cos = np.maximum(np.einsum("tvlk,tk->tvl", to_l, n), 0.0) / np.sqrt(dist2)
    falloff = 6.0 / (6.0 + dist2)
    return (AMBIENT + (lights[:, None, :, 3] * cos * falloff).sum(-1)).astype(np.float32)


def encode_frame(frame: Frame, jpeg_quality: int, pool: ThreadPoolExecutor | None = None) -> dict[str, bytes]:
    """The four panorama files: RGB JPEG, 16-bit depth, class and instance PNGs.

    With a pool the four encodes run concurrently (cv2 and zlib release the GIL); the bytes are
    the same.
    """
    jobs = {"rgb.jpg": (_jpeg, frame.rgb, jpeg_quality),
            "depth.png": (png16, frame.depth, True),
            "sem.png": (png16, frame.sem, False),
            "inst.png": (png16, frame.inst, False)}
    if pool is None:
        return {name: fn(img, arg) for name, (fn, img, arg) in jobs.items()}
    futures = {name: pool.submit(fn, img, arg) for name, (fn, img, arg) in jobs.items()}
    return {name: f.result() for name, f in futures.items()}


def _jpeg(rgb: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("could not encode the RGB panorama as JPEG")
    return buf.tobytes()


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def png16(img: np.ndarray, up_filter: bool) -> bytes:
    """A 16-bit greyscale PNG of ``img`` (H, W) uint16, deflated at zlib level 1.

    Written here rather than by cv2 because zlib called directly is 15-25% faster on these maps
    (the PNG format itself is simple). Smooth depth compresses best with the "up" filter (each
    byte minus the one above it); label maps, long runs of one value, with none.
    """
    if img.dtype != np.uint16 or img.ndim != 2:
        raise ValueError(f"png16 takes an (H, W) uint16 image, not {img.dtype} {img.shape}")
    h, w = img.shape
    raw = img.astype(">u2").view(np.uint8).reshape(h, 2 * w)
    rows = np.empty((h, 2 * w + 1), np.uint8)  # each row: its filter type byte, then the bytes
    rows[:, 0] = 2 if up_filter else 0
    if up_filter:
        rows[0, 1:] = raw[0]
        np.subtract(raw[1:], raw[:-1], out=rows[1:, 1:])  # modulo 256, as PNG defines it
    else:
        rows[:, 1:] = raw
    z = zlib.compressobj(1, zlib.DEFLATED, 15, 8)
    data = z.compress(rows) + z.flush()
    header = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)  # depth 16, greyscale, no interlace
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")
