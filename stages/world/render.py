"""Equirectangular panoramas by ray casting (open3d RaycastingScene), with Lambert shading.

Equirectangular convention (also in schemas/house.py): column u of W has heading
``((u + 0.5) / W - 0.5) * 2 pi`` (the centre column looks along world +y, heading 0; heading grows
to the right, clockwise seen from above, heading = atan2(dx, dy)); row v of H has elevation
``(0.5 - (v + 0.5) / H) * pi`` (top row looks up). Panoramas are world-aligned: the rotation in a
viewpoint's pose is the camera that looks at heading 0, elevation 0.
Depth is the distance along the ray in millimetres (0 = nothing hit).
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import open3d as o3d

from stages.world.house import House

AMBIENT = 0.42
# Fast zlib with the filter that suits each map: smooth depth predicts well from the row above
# (smaller and faster than from the left); label maps are long runs.
PNG_DEPTH = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
PNG_LABELS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]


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
        shade = np.minimum(vertex_shading(soup.tris, house.lights[np.maximum(soup.room, 0)]), 1.0)
        # Per triangle, channels first: (u, v, shade) at vertex 0 and the differences to vertices 1
        # and 2. u, v are in texels, v negated so that floor(v) & (ts - 1) is the image row
        # (rows run down, v runs up). Column n_tri is the sentinel a missed ray reads (black).
        val = np.concatenate([soup.uvs * np.array([ts, -ts], np.float32), shade[..., None]], axis=-1)  # (T, 3, 3)
        pad = np.zeros((3, 1), np.float32)
        self.attr = [np.ascontiguousarray(np.concatenate([a.T, pad], axis=1), dtype=np.float32)
                     for a in (val[:, 0], val[:, 1] - val[:, 0], val[:, 2] - val[:, 0])]
        self.row_shift = int(np.log2(ts))
        self.mat_base = np.append(soup.material.astype(np.int32) * ts * ts, 0).astype(np.int32)
        # class | instance << 16, so one gather per ray fetches both labels
        self.labels = (np.append(soup.sem, 0).astype(np.uint32) | (np.append(soup.inst, 0).astype(np.uint32) << 16))
        self.n_tri = n_tri
        self._rays: dict = {}
        self._pool: ThreadPoolExecutor | None = None

    def _ray_buffer(self, dirs: np.ndarray) -> np.ndarray:
        key = (dirs.__array_interface__["data"][0], dirs.shape)
        buf = self._rays.get(key)
        if buf is None:
            buf = np.empty((*dirs.shape[:-1], 6), dtype=np.float32)
            buf[..., 3:] = dirs
            self._rays = {key: buf}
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
        # numpy's take/ufuncs and cv2's encoders release the GIL, so plain threads scale; with one
        # thread everything stays on the caller's thread, like the single-threaded cast.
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
        rgb = np.empty((n, 3), np.uint8)
        depth, sem, inst = (np.empty(n, np.uint16) for _ in range(3))
        pool = self._executor()
        # Chunks of at least 16k rays, so small casts (views, line of sight) skip the pool.
        chunks = min(self.workers, n // 16384) if pool else 1
        if chunks <= 1:
            self._shade(slice(0, n), t, prim, bary, rgb, depth, sem, inst)
        else:
            bounds = np.linspace(0, n, chunks + 1).astype(int)
            jobs = [pool.submit(self._shade, slice(a, b), t, prim, bary, rgb, depth, sem, inst)
                    for a, b in zip(bounds[:-1], bounds[1:])]
            for j in jobs:
                j.result()
        return Frame(rgb.reshape(*shape, 3), depth.reshape(shape), sem.reshape(shape), inst.reshape(shape))

    def _shade(self, s: slice, t, prim, bary, rgb, depth, sem, inst) -> None:
        """Shades rays s of one cast into the output arrays (per ray, so chunks are independent)."""
        p = np.minimum(prim[s], self.n_tri)
        # np.take is several times faster than fancy indexing for row gathers; every index here is
        # in range, and mode="wrap" measures fastest (no bounds error path, no buffered out=).
        val, d1, d2 = (np.take(a, p, axis=1, mode="wrap") for a in self.attr)
        b = np.ascontiguousarray(bary[s].T)
        d1 *= b[0]
        d2 *= b[1]
        val += d1
        val += d2
        mask = self.tex_size - 1
        index = np.take(self.mat_base, p, mode="wrap")
        index += (np.floor(val[1]).astype(np.int32) & mask) << self.row_shift
        index += np.floor(val[0]).astype(np.int32) & mask
        colour = np.take(self.texels, index, mode="wrap").view(np.uint8).reshape(-1, 4)
        out = rgb[s]
        for c in range(3):  # one contiguous-shade loop per channel beats an (N, 3) broadcast
            # float32 product truncated to a byte, exactly as astype(uint8) would
            np.multiply(colour[:, c], val[2], out=out[:, c], casting="unsafe")
        d = depth[s]
        np.minimum(t[s] * 1000.0 + 0.5, 65535.0, out=d, casting="unsafe")
        d[p == self.n_tri] = 0
        labels = np.take(self.labels, p, mode="wrap")
        np.copyto(sem[s], labels, casting="unsafe")  # the low 16 bits
        np.right_shift(labels, 16, out=inst[s], casting="unsafe")

    def encode(self, frame: Frame, jpeg_quality: int) -> dict[str, bytes]:
        """``encode_frame`` with the four images encoded concurrently on the renderer's threads."""
        return encode_frame(frame, jpeg_quality, self._executor())

    def pano(self, position, width: int, height: int) -> Frame:
        return self.render_rays(np.asarray(position, dtype=np.float32), equirect_directions(width, height))


def vertex_shading(tris: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Lambert shade (T, 3) at each triangle vertex from its room's lights (T, L, 4), no shadows.

    Normals are the triangles' own (outward for the closed primitives houses are made of), so
    the lit side is the side a camera in the room sees.
    """
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    to_l = lights[:, None, :, :3] - tris[:, :, None, :]  # (T, 3, L, 3)
    dist2 = np.einsum("tvlk,tvlk->tvl", to_l, to_l) + 1e-6
    cos = np.maximum(np.einsum("tvlk,tk->tvl", to_l, n), 0.0) / np.sqrt(dist2)
    falloff = 6.0 / (6.0 + dist2)
    return (AMBIENT + (lights[:, None, :, 3] * cos * falloff).sum(-1)).astype(np.float32)


def encode_frame(frame: Frame, jpeg_quality: int, pool: ThreadPoolExecutor | None = None) -> dict[str, bytes]:
    """The four panorama files: RGB JPEG, 16-bit depth, class and instance PNGs.

    With a pool the four encodes run concurrently (cv2 releases the GIL); the bytes are the same.
    """
    jobs = {"rgb.jpg": (".jpg", frame.rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]),
            "depth.png": (".png", frame.depth, PNG_DEPTH),
            "sem.png": (".png", frame.sem, PNG_LABELS),
            "inst.png": (".png", frame.inst, PNG_LABELS)}
    if pool is None:
        results = {name: cv2.imencode(*job) for name, job in jobs.items()}
    else:
        futures = {name: pool.submit(cv2.imencode, *job) for name, job in jobs.items()}
        results = {name: f.result() for name, f in futures.items()}
    out = {}
    for name, (ok, buf) in results.items():
        if not ok:
            raise RuntimeError(f"could not encode {name}")
        out[name] = buf.tobytes()
    return out
