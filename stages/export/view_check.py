"""Does a scene reproduce each viewpoint's own view? Rays cast into the stage's meshes.

From every viewpoint that has a depth panorama, one ray per depth pixel (the panorama's own
directions, ``stages.world.render.equirect_directions``) is cast into every renderable Mesh of
the USD stage (open3d's RaycastingScene, both faces hit). Each ray with a depth is one of:
  right        it hits within ``tolerance(depth)`` of the depth the panorama says
  hole         it hits nothing
  see_through  it first hits something behind the true surface (a wall that should be there is not)
  in_front     it first hits something in front of the true surface (a surface where there is none)
Rays whose depth is 0 (the renderer hit nothing) are not counted, nor viewpoints that are not
``included`` (they are not in the navigation graph, and a lifted scene leaves them out).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.connectivity import ConnectivityEntry

ABS_TOLERANCE = 0.03
"""Metres a hit may be off its depth and still count as the right surface..."""
REL_TOLERANCE = 0.02
"""...plus this fraction of the depth (mesh chords across creases, millimetre depth steps)."""


def tolerance(depth: np.ndarray) -> np.ndarray:
    return ABS_TOLERANCE + REL_TOLERANCE * depth


@dataclass
class ViewErrors:
    """Counts of one viewpoint's rays (or a house's, summed) by where they hit."""

    rays: int = 0
    right: int = 0
    holes: int = 0
    see_through: int = 0
    in_front: int = 0

    def add(self, other: "ViewErrors") -> None:
        self.rays += other.rays
        self.right += other.right
        self.holes += other.holes
        self.see_through += other.see_through
        self.in_front += other.in_front

    def rate(self, kind: str) -> float:
        return getattr(self, kind) / self.rays if self.rays else 0.0


def stage_triangles(usd_path: Path) -> np.ndarray:
    """Every triangle (T, 3, 3) of the stage's visible, renderable Mesh prims, in world coordinates."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(usd_path))
    if stage is None:
        raise ValueError(f"{usd_path}: cannot open")
    cache = UsdGeom.XformCache()
    renderable = {UsdGeom.Tokens.default_, UsdGeom.Tokens.render}
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        img = UsdGeom.Imageable(prim)
        if img.ComputeVisibility() == UsdGeom.Tokens.invisible or img.ComputePurpose() not in renderable:
            continue
        mesh = UsdGeom.Mesh(prim)
        pts = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
        idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
        if len(pts) == 0 or len(counts) == 0:
            continue
        m = np.asarray(cache.GetLocalToWorldTransform(prim), dtype=np.float64)  # row vectors: p @ m
        pts = pts @ m[:3, :3] + m[3, :3]
        out.append(pts[_fan(counts, idx)])
    return np.concatenate(out) if out else np.zeros((0, 3, 3))


def _fan(counts: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Polygons (USD's counts and indices) as triangles (T, 3) of vertex indices, fanned from each first vertex."""
    starts = np.cumsum(counts) - counts
    tris = []
    for j in range(1, int(counts.max()) - 1):
        s = starts[counts > j + 1]
        tris.append(np.stack([idx[s], idx[s + j], idx[s + j + 1]], axis=1))
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


def view_errors(usd_path: Path, panos_dir: Path, entries: list[ConnectivityEntry]) -> tuple[ViewErrors, dict[str, ViewErrors]]:
    """The house's total and each included viewpoint's counts (those without a depth panorama are skipped)."""
    import open3d as o3d

    from stages.export.usd import read_depth
    from stages.world.render import equirect_directions

    tris = stage_triangles(usd_path).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    if len(tris):
        scene.add_triangles(o3d.core.Tensor(tris.reshape(-1, 3)),
                            o3d.core.Tensor(np.arange(3 * len(tris), dtype=np.uint32).reshape(-1, 3)))
    total, per_vp = ViewErrors(), {}
    for e in entries:
        if not e.included:
            continue
        path = Path(panos_dir) / f"{e.image_id}.depth.png"
        if not path.is_file():
            continue
        depth = read_depth(path)
        dirs = equirect_directions(depth.shape[1], depth.shape[0]).reshape(-1, 3)
        d = depth.reshape(-1)
        has = d > 0
        rays = np.concatenate([np.broadcast_to(np.asarray(e.position, np.float32), dirs[has].shape), dirs[has]], axis=1)
        t = scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays, dtype=np.float32)))["t_hit"].numpy().astype(np.float64)
        d, tol = d[has], tolerance(d[has])
        hole = ~np.isfinite(t)
        errs = ViewErrors(rays=int(has.sum()), holes=int(hole.sum()),
                          see_through=int((~hole & (t > d + tol)).sum()), in_front=int((t < d - tol).sum()))
        errs.right = errs.rays - errs.holes - errs.see_through - errs.in_front
        per_vp[e.image_id] = errs
        total.add(errs)
    return total, per_vp
