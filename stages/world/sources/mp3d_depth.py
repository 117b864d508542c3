"""Depth panoramas of a Matterport3D viewpoint, in our units, from either depth the download has.

Units (each converted here, each tested):

- ``undistorted_depth_images/<pano>_d<camera>_<yaw>.png``: 16-bit, 0.25 mm per unit (4000 per
  metre), the distance along the camera's viewing axis (z), not along the ray; 0 = no reading.
  Each image has its own camera (``<scan>.conf``: intrinsics, camera-to-world pose; canonical
  camera looking along -z, +y up, pixel coordinates from the image's bottom-left corner).
- ``<pano>_skybox_depth_small.png`` (Matterport3DSimulator's ``scripts/depth_to_skybox.py``): six
  faces side by side, 16-bit, 0.25 mm per unit, the Euclidean distance from the skybox centre.
- ours (``panos/<scan>/<vp>.depth.png``): 16-bit millimetres along the ray from the viewpoint,
  0 = no hit.

The rig's cameras sit a few centimetres off the panorama centre, so a panorama ray is followed to
the surface each image shows, rather than warped by rotation alone as ``depth_to_skybox.py``
does (which its README says leaves the depth not quite aligned).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from schemas.errors import DataError
from schemas.mp3d_download import DepthCamera
from stages.world.render import equirect_directions
from stages.world.skybox import faces_to_pano, skybox_to_depth_mm, strip_to_faces

UNITS_PER_METRE = 4000.0  # Matterport3D depth, both kinds: 0.25 mm per unit
MM_MAX = np.iinfo(np.uint16).max


def read_depth_png(path: Path, what: str) -> np.ndarray:
    """A 16-bit single-channel PNG, or a DataError naming the file."""
    if not path.is_file():
        raise DataError(path, "-", None, f"missing {what}")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(path, "-", None, f"unreadable {what}")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise DataError(path, "-", None, f"{what} must be a 16-bit single-channel PNG, not {img.dtype} {img.shape}")
    return img


def skybox_depth_pano(path: Path, rotation: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Our depth panorama (H, W) uint16 mm from a simulator depth skybox strip."""
    strip = read_depth_png(path, "depth skybox")
    try:
        faces = strip_to_faces(strip)
    except ValueError as exc:
        raise DataError(path, "-", None, str(exc)) from None
    return skybox_to_depth_mm(faces_to_pano(faces, rotation, size, nearest=True))


@dataclass
class _Camera:
    """One rig image ready to sample: canonical camera (looks along -z, +y up, rows from the top)."""

    rotation: np.ndarray  # (3, 3) camera to world
    centre: np.ndarray  # (3,)
    fx: float
    fy: float
    cx: float
    cy: float
    depth: np.ndarray  # (h, w) uint16, 0.25 mm along the viewing axis, 0 = no reading

    @classmethod
    def of(cls, cam: DepthCamera, depth_units: np.ndarray) -> "_Camera":
        pose = np.asarray(cam.camera_to_world, dtype=np.float64).reshape(4, 4)
        return cls(pose[:3, :3], pose[:3, 3], cam.fx, cam.fy, cam.cx, cam.cy, depth_units)

    def pixel(self, v_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside) of the nearest pixel of camera-frame vectors (N, 3)."""
        h, w = self.depth.shape
        front = v_cam[:, 2] < -1e-9
        z = np.where(front, -v_cam[:, 2], 1.0)
        col = np.rint(self.cx + self.fx * v_cam[:, 0] / z).astype(np.int64)
        row = np.rint(h - 1 - (self.cy + self.fy * v_cam[:, 1] / z)).astype(np.int64)
        inside = front & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        return np.where(inside, row, 0), np.where(inside, col, 0), inside

    def point(self, row: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(world points (N, 3), valid) of pixels: their z-depth back along their rays."""
        h = self.depth.shape[0]
        z = self.depth[row, col] / UNITS_PER_METRE  # only the pixels looked up are converted
        cam = np.stack([(col - self.cx) / self.fx * z, (h - 1 - row - self.cy) / self.fy * z, -z], axis=-1)
        return cam @ self.rotation.T + self.centre, z > 0


REFINE_STEPS = 3


def undistorted_depth_pano(cameras: list[DepthCamera], depth_dir: Path, centre, size: tuple[int, int]) -> np.ndarray:
    """Our depth panorama (H, W) uint16 mm from the undistorted depth images of one panorama.

    Each panorama ray is looked up in the rig image facing it most squarely. The cameras sit a
    few centimetres off the panorama centre, so the pixel that sees the ray's surface depends on
    how far away the surface is: starting from the ray's direction alone, the estimate is
    re-projected ``REFINE_STEPS`` times (a fixed point, exact on smooth surfaces).
    """
    height, width = size
    centre = np.asarray(centre, dtype=np.float64)
    rays = equirect_directions(width, height).reshape(-1, 3).astype(np.float64)
    cams = [_Camera.of(c, read_depth_png(Path(depth_dir) / c.depth_file, "undistorted depth image")) for c in cameras]
    if not cams:
        raise ValueError("no depth cameras")
    # the camera that looks most nearly along the ray and has it in its image (seen from afar);
    # the next two nearest when the nearest does not (rays near its image's edge)
    looks = np.stack([-cam.rotation[:, 2] for cam in cams])
    order = np.argsort(-(rays @ looks.T), axis=1)[:, :3]
    best = np.full(len(rays), -1)
    for rank in range(order.shape[1]):
        for k, cam in enumerate(cams):
            idx = np.flatnonzero((best < 0) & (order[:, rank] == k))
            if len(idx):
                best[idx[cam.pixel(rays[idx] @ cam.rotation)[2]]] = k
    dist = np.zeros(len(rays))
    for k, cam in enumerate(cams):
        idx = np.flatnonzero(best == k)
        if not len(idx):
            continue
        ray = rays[idx]
        row, col, inside = cam.pixel(ray @ cam.rotation)
        d = np.zeros(len(idx))
        for _ in range(REFINE_STEPS + 1):
            pts, valid = cam.point(row, col)
            ok = inside & valid
            d = np.where(ok, np.linalg.norm(pts - centre, axis=1), d)
            target = centre + ray * np.where(d > 0, d, 1e3)[:, None]  # unknown yet: far away
            row, col, inside = cam.pixel((target - cam.centre) @ cam.rotation)
        dist[idx] = d
    mm = np.minimum(np.round(dist * 1000.0), MM_MAX)
    return mm.reshape(height, width).astype(np.uint16)
