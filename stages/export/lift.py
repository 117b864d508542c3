"""A house without a mesh (a dreamt house) as one textured surface lifted from its panoramas.

Each viewpoint's depth panorama is a grid mesh (a vertex per pixel, lifted along the pixel's ray
by its depth) textured by the viewpoint's own RGB panorama. Every surface point is kept in the
piece of one *owner*: the nearest viewpoint that sees it. "Sees" is checked against that
viewpoint's own depth (the point lies on its lifted surface), never guessed from distance alone,
so a wall between two rooms is owned by a viewpoint on its side, and the pieces meet without
gaps: a triangle stays in its viewpoint's piece when any of its corners is owned there (the
pieces overlap by up to a pixel along their borders rather than leave a crack).

A triangle that would span an occlusion edge (a "skin" in empty space between a foreground and a
background) is replaced by its *fringes*: each side's surface carried half way across it, so that
every ray of the panorama still meets the surface it saw and nothing hangs in empty space.
Flat runs of whole cells are merged into fans of up to ``MAX_BLOCK_DEG`` (the texture stays the
panorama, mapped per vertex), which keeps a 512 x 256 panorama's piece to thousands of triangles.

``stride`` k > 1 lifts every k-th pixel of every k-th row (the grid is the panorama's own pixels,
subsampled, so every vertex keeps its pixel's exact ray and depth): the geometry is k times
coarser, the texture is still the whole panorama.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

SKIN_RATIO = 1.25
"""A triangle whose corners' depths differ by more than this factor spans an occlusion edge..."""
SKIN_COS = 0.05
"""...as does one seen this edge-on (|cos| of its normal to the ray)."""
SEE_ABS, SEE_REL = 0.01, 0.01
"""A point is on another viewpoint's surface when within SEE_ABS + SEE_REL * distance (metres)..."""
SEE_SLOPE = 0.5
"""...plus this fraction of the depth range across the cell it falls in (oblique surfaces)."""
FLAT_ABS, FLAT_REL = 0.003, 0.003
"""A block of cells merges into a fan when its points are this close (m, + fraction of depth) to one plane."""
MAX_BLOCK_DEG = 12.0
"""Largest block side seen from the viewpoint; keeps the per-vertex texture mapping close to the panorama's."""


@dataclass
class View:
    """One viewpoint's panorama: where it is and how far each pixel's ray went."""

    name: str
    centre: np.ndarray
    """(3,) world position of the camera."""
    depth: np.ndarray
    """(H, W) metres along each pixel's ray, 0 where nothing was hit."""


@dataclass
class Piece:
    """The surface one viewpoint owns: triangles textured by its panorama."""

    name: str
    points: np.ndarray
    """(V, 3) float32 world positions."""
    faces: np.ndarray
    """(F, 3) int32 vertex indices."""
    uv: np.ndarray
    """(V, 2) float32 panorama coordinates (u past 1 wraps: the texture repeats in u)."""


# ---------------------------------------------------------------- the grid of one panorama
#
# Vertex rows 1..H are the panorama's rows; row 0 is the zenith and row H+1 the nadir (one point
# each, repeated per column, at the height of the ceiling or floor next to the pole), so the caps
# around the poles are covered too. Cell (r, c) lies between vertex rows r, r+1 and columns
# c, c+1, as two triangles; on the vertex grid used for meshes column W repeats column 0 with u
# past 1 (the seam), while per-pixel arrays have W columns and wrap.


def lift_stride(shape: tuple[int, int], width: int) -> int:
    """The largest stride that divides a (H, W) panorama and lifts at least ``width`` pixels
    around (1 when ``width`` is 0 or the panorama is no wider)."""
    h, w = shape
    stride = max(1, w // width) if width > 0 else 1
    while h % stride or w % stride:
        stride -= 1
    return stride


def _phase(stride: int) -> tuple[int, float]:
    """The first pixel lifted in each row and column, and where its centre lies in a grid cell
    (a fraction of the cell from its start: 0.5 when every pixel is lifted)."""
    first = (stride - 1) // 2
    return first, (first + 0.5) / stride


def _grid_dirs(h: int, w: int, stride: int) -> np.ndarray:
    """(H + 2, W, 3) ray directions of the grid of lifted pixels, with the poles above and below."""
    from stages.world.render import equirect_directions

    first, _ = _phase(stride)
    dirs = np.empty((h + 2, w, 3))
    dirs[1:-1] = equirect_directions(w * stride, h * stride)[first::stride, first::stride]
    dirs[0], dirs[-1] = (0, 0, 1), (0, 0, -1)
    return dirs


def _grid_depth(depth: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    out = np.zeros((len(dirs), depth.shape[1]))
    out[1:-1] = depth
    out[0] = _pole_depth(depth[0], dirs[1, :, 2])
    out[-1] = _pole_depth(depth[-1], -dirs[-2, :, 2])
    return out


def _pole_depth(row: np.ndarray, sin_elev: np.ndarray) -> float:
    """Distance to the (flat) ceiling or floor straight up or down from the row next to the pole."""
    hit = row > 0
    return float(np.median(row[hit] * sin_elev[hit])) if hit.any() else 0.0


def _seam(values: np.ndarray) -> np.ndarray:
    """Per-pixel values (H + 2, W, ...) on the mesh's vertex grid (H + 2, W + 1, ...)."""
    return np.concatenate([values, values[:, :1]], axis=1)


def _grid_triangles(h: int, w: int) -> np.ndarray:
    """(H + 1, W, 2, 3) vertex indices of each cell's two triangles on the (H + 2) x (W + 1) grid."""
    r, c = np.meshgrid(np.arange(h + 1), np.arange(w), indexing="ij")
    a = r * (w + 1) + c
    return np.stack([np.stack([a, a + w + 1, a + 1], -1), np.stack([a + 1, a + w + 1, a + w + 2], -1)], 2)


def _grid_uv(h: int, w: int, phase: float) -> np.ndarray:
    u = (np.arange(w + 1) + phase) / w
    v = np.concatenate([[1.0], 1 - (np.arange(h) + phase) / h, [0.0]])
    return np.stack(np.broadcast_arrays(u[None, :], v[:, None]), axis=-1).reshape(-1, 2)


# ---------------------------------------------------------------- lifting


def lift(views: list[View], stride: int = 1) -> list[Piece]:
    """Every view's owned piece of the house's surface (views that own nothing are left out),
    lifted from every ``stride``-th pixel."""
    if not views:
        return []
    shapes = {v.depth.shape for v in views}
    if len(shapes) != 1:
        raise ValueError(f"depth panoramas of one house differ in size: {sorted(shapes)}")
    full_h, full_w = views[0].depth.shape
    if stride < 1 or full_h % stride or full_w % stride:
        raise ValueError(f"stride {stride} does not divide the depth panoramas' size {full_w} x {full_h}")
    h, w = full_h // stride, full_w // stride
    first, phase = _phase(stride)
    dirs = _grid_dirs(h, w, stride)
    centres = np.stack([np.asarray(v.centre, dtype=np.float64) for v in views])
    depths = np.stack([_grid_depth(v.depth[first::stride, first::stride], dirs) for v in views])
    good = np.stack([_good_triangles(c, d, dirs, SKIN_RATIO, SKIN_COS) for c, d in zip(centres, depths)])
    cell_good = good.all(axis=-1)
    tris, uv = _grid_triangles(h, w), _grid_uv(h, w, phase)
    max_block = 2 ** max(0, int(math.log2(max(1.0, MAX_BLOCK_DEG / (360.0 / w)))))
    pieces = []
    for i, view in enumerate(views):
        points = centres[i] + dirs * depths[i][..., None]
        owner = _owners(i, points, depths[i], centres, depths, cell_good, phase, SEE_ABS, SEE_REL, SEE_SLOPE)
        owned = _seam(owner == i).reshape(-1)
        piece = _piece(view.name, _seam(points), _seam(dirs), _seam(depths[i]), centres[i], tris, uv,
                       good[i], owned, max_block)
        if piece is not None:
            pieces.append(piece)
    return pieces


def _piece(name, points, dirs, depth, centre, tris, uv, good, owned, max_block) -> Piece | None:
    keep = good & _any_corner(owned.reshape(points.shape[:2]))
    blocks = _flat_blocks(points, depth, keep.all(axis=-1), max_block)
    merged = np.zeros(keep.shape[:2], bool)
    for b in blocks:
        merged |= b.cells
    flat_points, flat_depth = points.reshape(-1, 3), depth.reshape(-1)
    parts = _Parts(flat_points, dirs.reshape(-1, 3), flat_depth, uv, centre)
    _fringes(parts, tris[~good], flat_depth, owned)
    plain = tris[keep & ~merged[..., None]]
    # A block's border keeps every vertex something beside it ends at, so no T-junction opens.
    needed = np.zeros(len(flat_points), bool)
    needed[plain.reshape(-1)] = True
    for f in parts.faces:
        grid = f[f < len(flat_points)]
        needed[grid] = True
    for b in blocks:
        needed[b.origin[:, None] + b.corners] = True
    faces = np.concatenate([plain, *(b.fans(needed) for b in blocks), *parts.faces])
    if len(faces) == 0:
        return None
    all_points = np.concatenate([flat_points, *parts.points])
    all_uv = np.concatenate([uv, *parts.uv])
    # The vertices the faces use, renumbered in order (np.unique's answer without its sort).
    used = np.zeros(len(all_points), bool)
    used[faces.reshape(-1)] = True
    number = np.cumsum(used, dtype=np.int32) - 1
    return Piece(name, all_points[used].astype(np.float32), number[faces], all_uv[used].astype(np.float32))


def _any_corner(grid: np.ndarray) -> np.ndarray:
    """(H + 1, W, 2): whether any corner of each grid triangle is set in ``grid`` (H + 2, W + 1),
    the corners as ``_grid_triangles`` orders them."""
    a, b, c, d = grid[:-1, :-1], grid[1:, :-1], grid[:-1, 1:], grid[1:, 1:]  # (r, c), (r+1, c), (r, c+1), (r+1, c+1)
    return np.stack([a | b | c, c | b | d], axis=-1)


@dataclass
class _Blocks:
    """Merged s x s blocks of cells of one size."""

    s: int
    w1: int
    """Row length of the vertex grid."""
    origin: np.ndarray
    """(B,) vertex index of each block's top-left corner."""
    cells: np.ndarray
    """(H + 1, W) the cells they cover."""

    @property
    def corners(self) -> np.ndarray:
        s, w1 = self.s, self.w1
        return np.array([0, s, s * w1 + s, s * w1])

    def fans(self, needed: np.ndarray) -> np.ndarray:
        """Triangles over each block through the needed vertices of its border, in order: two when
        only its corners are needed, else a fan from its centre."""
        s, w1 = self.s, self.w1
        a = np.arange(s)
        ring = np.concatenate([a, a * w1 + s, s * w1 + s - a, (s - a) * w1])
        ids = self.origin[:, None] + ring
        on = needed[ids]
        quad = on.sum(axis=1) == 4
        c = ids[quad][:, [0, s, 2 * s, 3 * s]]
        two = np.concatenate([c[:, [0, 1, 2]], c[:, [0, 2, 3]]])
        b, k = np.nonzero(on & ~quad[:, None])
        v = ids[b, k]
        first = np.r_[True, b[1:] != b[:-1]]
        last = np.r_[b[1:] != b[:-1], True]
        row_first = np.flatnonzero(first)[np.cumsum(first) - 1]
        nxt = np.roll(v, -1)
        nxt[last] = v[row_first[last]]
        centre = self.origin[b] + (s // 2) * w1 + s // 2
        return np.concatenate([two, np.stack([centre, v, nxt], axis=1)])


def _flat_blocks(points: np.ndarray, depth: np.ndarray, full: np.ndarray, max_block: int) -> list[_Blocks]:
    """The largest flat square blocks of whole kept cells, per size (largest first).

    A block of s x s cells (s = 2, 4, ... max_block, aligned, off the pole caps) merges when its
    four sub-blocks did and all its (s + 1)^2 points lie on one plane.
    """
    rows, w1, _ = points.shape  # H + 2, W + 1
    h, w = rows - 2, w1 - 1
    levels = []
    prev = full[1:h]  # cell rows 1 .. H-1
    s = 2
    while s <= max_block and (h - 1) // s and w % s == 0:
        nr, nc = (h - 1) // s, w // s
        p = prev[: 2 * nr, : 2 * nc]
        cand = p[0::2, 0::2] & p[1::2, 0::2] & p[0::2, 1::2] & p[1::2, 1::2]
        bi, bj = np.nonzero(cand)
        if len(bi):
            vr, vc = 1 + bi * s, bj * s
            off = _plane_offsets(points, vr, vc, s)
            mean_depth = (depth[vr, vc] + depth[vr + s, vc] + depth[vr, vc + s] + depth[vr + s, vc + s]) / 4
            flat = off <= FLAT_ABS + FLAT_REL * mean_depth
            cand[bi[~flat], bj[~flat]] = False
        levels.append((s, cand))
        prev = cand
        s *= 2
    out = []
    covered = np.zeros((h - 1, w), bool)
    for s, blocks in reversed(levels):
        inside = covered[: blocks.shape[0] * s: s, : blocks.shape[1] * s: s]  # in a larger block already
        bi, bj = np.nonzero(blocks & ~inside)
        if not len(bi):
            continue
        mine = np.zeros_like(covered)
        mine[: blocks.shape[0] * s, : blocks.shape[1] * s] = np.kron(blocks & ~inside, np.ones((s, s), bool))
        covered |= mine
        cells = np.zeros((h + 1, w), bool)
        cells[1:h] = mine
        out.append(_Blocks(s, w1, (1 + bi * s) * w1 + bj * s, cells))
    return out


# ---------------------------------------------------------------- occlusion edges


class _Parts:
    """New polygons made of grid vertices and points half way between two grid vertices."""

    def __init__(self, points, dirs, depth, uv, centre):
        self.base_points, self.dirs, self.depth, self.base_uv, self.centre = points, dirs, depth, uv, centre
        self.next = len(points)
        self.points, self.uv, self.faces = [], [], []

    def add(self, corners: list[np.ndarray], mids: list[tuple]) -> None:
        """One polygon per row: grid vertices ``corners``, then for each (a, b, at) of ``mids`` the
        point half way (in direction) between vertices a and b, at the depth of vertex ``at``."""
        n = len(mids[0][0])
        if n == 0:
            return
        ids = list(corners)
        for a, b, at in mids:
            m = self.dirs[a] + self.dirs[b]
            m /= np.linalg.norm(m, axis=-1, keepdims=True)
            self.points.append(self.centre + m * self.depth[at][:, None])
            self.uv.append((self.base_uv[a] + self.base_uv[b]) / 2)
            ids.append(self.next + np.arange(n))
            self.next += n
        ids = np.stack(ids, axis=1)
        for k in range(1, ids.shape[1] - 1):
            self.faces.append(ids[:, [0, k, k + 1]])


def _fringes(parts: _Parts, tris: np.ndarray, depth: np.ndarray, owned: np.ndarray) -> None:
    """What replaces triangles that span an occlusion edge: each side's surface carried half way.

    A skin triangle joins near corners (the foreground) to far ones (the background, or no hit),
    split where the depth jumps most. The edge between them lies somewhere between the samples,
    so each side is carried half way across at its own depth: the near part to the midpoints at
    the near corners' depths, the far part (when it was hit) at the far corners'. Seen from the
    viewpoint the two parts tile the triangle; in the world they are apart, with the occlusion
    edge between them. A lone pixel (a thin leg) gets a fan of such parts around it.
    """
    key = np.where(depth[tris] > 0, depth[tris], np.inf)
    order = np.argsort(key, axis=1)
    t = np.take_along_axis(tris, order, axis=1)
    ds = np.take_along_axis(key, order, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        # The biggest jump is after the nearest corner, or only the nearest corner was hit (inf /
        # inf is nan, which compares false: such a triangle would be taken for two near corners,
        # one of them a no-hit vertex at the camera itself).
        one_near = ~np.isfinite(ds[:, 1]) | (ds[:, 1] / ds[:, 0] >= ds[:, 2] / ds[:, 1])
    valid = np.isfinite(ds[:, 0])
    # one near corner f, far corners b1, b2
    m = valid & one_near
    f, b1, b2 = t[m, 0], t[m, 1], t[m, 2]
    k = owned[f]
    parts.add([f[k]], [(f[k], b2[k], f[k]), (f[k], b1[k], f[k])])
    k = (owned[b1] | owned[b2]) & np.isfinite(ds[m, 2])
    parts.add([b1[k], b2[k]], [(f[k], b2[k], b2[k]), (f[k], b1[k], b1[k])])
    # near corners f1, f2, one far corner b
    m = valid & ~one_near
    f1, f2, b = t[m, 0], t[m, 1], t[m, 2]
    k = owned[f1] | owned[f2]
    parts.add([f1[k], f2[k]], [(f2[k], b[k], f2[k]), (f1[k], b[k], f1[k])])
    k = owned[b] & np.isfinite(ds[m, 2])
    parts.add([b[k]], [(b[k], f1[k], b[k]), (b[k], f2[k], b[k])])


# ---------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _good_triangles(centre, depth, dirs, skin_ratio, skin_cos):
    """(H + 1, W, 2) whether each grid triangle lies on a surface: every corner hit, not a skin."""
    rows, w = depth.shape
    out = np.zeros((rows - 1, w, 2), np.bool_)
    pts = np.empty((rows, w, 3))
    for r in range(rows):
        for c in range(w):
            for x in range(3):
                pts[r, c, x] = centre[x] + dirs[r, c, x] * depth[r, c]
    for r in range(rows - 1):
        for c in range(w):
            c1 = (c + 1) % w
            for t in range(2):
                # the corners of grid triangle t of cell (r, c), as in _grid_triangles
                if t == 0:
                    r0, c0, r1, cc1, r2, c2 = r, c, r + 1, c, r, c1
                else:
                    r0, c0, r1, cc1, r2, c2 = r, c1, r + 1, c, r + 1, c1
                d0, d1, d2 = depth[r0, c0], depth[r1, cc1], depth[r2, c2]
                lo, hi = min(d0, min(d1, d2)), max(d0, max(d1, d2))
                if lo <= 0 or hi > skin_ratio * lo:
                    continue
                ax, ay, az = pts[r1, cc1, 0] - pts[r0, c0, 0], pts[r1, cc1, 1] - pts[r0, c0, 1], pts[r1, cc1, 2] - pts[r0, c0, 2]
                bx, by, bz = pts[r2, c2, 0] - pts[r0, c0, 0], pts[r2, c2, 1] - pts[r0, c0, 1], pts[r2, c2, 2] - pts[r0, c0, 2]
                nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
                rx = (pts[r0, c0, 0] + pts[r1, cc1, 0] + pts[r2, c2, 0]) / 3 - centre[0]
                ry = (pts[r0, c0, 1] + pts[r1, cc1, 1] + pts[r2, c2, 1]) / 3 - centre[1]
                rz = (pts[r0, c0, 2] + pts[r1, cc1, 2] + pts[r2, c2, 2]) / 3 - centre[2]
                area = math.sqrt(nx * nx + ny * ny + nz * nz)
                length = math.sqrt(rx * rx + ry * ry + rz * rz)
                if area <= 1e-12 or length <= 0:
                    continue
                out[r, c, t] = abs(nx * rx + ny * ry + nz * rz) >= skin_cos * area * length
    return out


@numba.njit(cache=True)
def _plane_offsets(points, rows, cols, s):
    """Per block (top-left vertex rows[b], cols[b], s x s cells): the largest distance of its
    (s + 1)^2 points from the plane through their mean, normal to both of the block's diagonals
    (on a flat block, its plane)."""
    out = np.full(len(rows), np.inf)
    for b in range(len(rows)):
        r, c = rows[b], cols[b]
        ax, ay, az = points[r + s, c + s, 0] - points[r, c, 0], points[r + s, c + s, 1] - points[r, c, 1], points[r + s, c + s, 2] - points[r, c, 2]
        bx, by, bz = points[r, c + s, 0] - points[r + s, c, 0], points[r, c + s, 1] - points[r + s, c, 1], points[r, c + s, 2] - points[r + s, c, 2]
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm <= 1e-12:
            continue
        nx, ny, nz = nx / norm, ny / norm, nz / norm
        mean = 0.0
        for i in range(s + 1):
            for j in range(s + 1):
                mean += points[r + i, c + j, 0] * nx + points[r + i, c + j, 1] * ny + points[r + i, c + j, 2] * nz
        mean /= (s + 1) * (s + 1)
        worst = 0.0
        for i in range(s + 1):
            for j in range(s + 1):
                off = points[r + i, c + j, 0] * nx + points[r + i, c + j, 1] * ny + points[r + i, c + j, 2] * nz - mean
                worst = max(worst, abs(off))
        out[b] = worst
    return out


@numba.njit(cache=True)
def _grid_coords(vx, vy, vz, length, h, w, phase):
    """Where the ray (vx, vy, vz) of ``length`` meets the grid: (row, column), fractional, with
    vertex row r and column c at (r, c)."""
    x = ((math.atan2(vx, vy) / (2 * math.pi) + 0.5) * w - phase) % w
    y = (0.5 - math.asin(min(1.0, max(-1.0, vz / length))) / math.pi) * h - phase  # lifted rows
    # on the grid: pole row 0, lifted rows 1..H, pole row H+1 (the caps span from the pole to
    # the first or last row's centre: phase and 1 - phase of a cell)
    if y < 0:
        return 1 + y / phase, x
    if y > h - 1:
        return h + (y - (h - 1)) / (1 - phase), x
    return y + 1, x


@numba.njit(cache=True)
def _owners(i, points, depth, centres, depths, cell_good, phase, see_abs, see_rel, see_slope):
    """(H + 2, W) index of the view owning each of view i's grid points (-1: no depth).

    The owner is the nearest view whose own surface passes through the point: the point projects
    into a cell of that view's grid whose triangles lie on a surface and whose depth, interpolated
    there, matches the point's distance.
    """
    rows, w = depth.shape
    h = rows - 2
    out = np.full((rows, w), -1, np.int32)
    sep = np.sqrt(((centres - centres[i]) ** 2).sum(axis=1))
    order = np.argsort(sep)
    for r in range(rows):
        for c in range(w):
            dist = depth[r, c]
            if dist <= 0:
                continue
            best, best_d = i, dist
            px, py, pz = points[r, c, 0], points[r, c, 1], points[r, c, 2]
            for j in order:
                if sep[j] >= dist + best_d:
                    break  # this view and all farther ones are farther from the point than the best
                if j == i:
                    continue
                vx, vy, vz = px - centres[j, 0], py - centres[j, 1], pz - centres[j, 2]
                dj = math.sqrt(vx * vx + vy * vy + vz * vz)
                if dj >= best_d or dj <= 0:
                    continue
                gy, x = _grid_coords(vx, vy, vz, dj, h, w, phase)
                r0 = min(int(gy), rows - 2)
                c0 = int(x) % w
                c1 = (c0 + 1) % w
                if not cell_good[j, r0, c0]:
                    continue
                fy, fx = gy - r0, x - int(x)
                d00, d01 = depths[j, r0, c0], depths[j, r0, c1]
                d10, d11 = depths[j, r0 + 1, c0], depths[j, r0 + 1, c1]
                dd = (d00 * (1 - fx) + d01 * fx) * (1 - fy) + (d10 * (1 - fx) + d11 * fx) * fy
                spread = max(max(d00, d01), max(d10, d11)) - min(min(d00, d01), min(d10, d11))
                if abs(dj - dd) <= see_abs + see_rel * dj + see_slope * spread:
                    best, best_d = j, dj
            out[r, c] = best
    return out
