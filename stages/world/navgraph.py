"""Viewpoints in free space and the navigation graph between them.

Viewpoints sit on a jittered grid in each room (about ``spacing`` apart, nudged off furniture)
plus one in every doorway, at camera height; where furniture splits the graph, stepping stones
are added in front of doors and then between the parts. Two viewpoints are joined when the straight
segment between them is clear at several heights (so an agent could walk it) and no shorter
detour through a third viewpoint makes the edge redundant; pruning longest-first keeps the
graph connected. Matterport3D graphs are sparse in the same way: mean degree about 4.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from stages.world.furnish import PASSAGE, WALL_T
from stages.world.house import House

CAMERA_HEIGHT = 1.5
CLEAR_HEIGHTS = (0.3, 0.75, 1.5)  # a walkable segment is clear at knee, hip and eye height
BLOCKING_FLOOR = 1.0  # objects whose bottom is above this (wall cabinets, lights) do not block


@dataclass
class NavGraph:
    ids: list[str]
    positions: np.ndarray  # (N, 3) camera positions
    rooms: list[int]
    doorways: list[int]  # door id of a viewpoint standing in a doorway, else -1
    adjacency: np.ndarray  # (N, N) bool, symmetric, false diagonal

    def edges(self) -> np.ndarray:
        i, j = np.nonzero(np.triu(self.adjacency, 1))
        return np.stack([i, j], axis=1)

    def lengths(self) -> np.ndarray:
        e = self.edges()
        return np.linalg.norm(self.positions[e[:, 0]] - self.positions[e[:, 1]], axis=1)


def _obstacles(house: House) -> np.ndarray:
    boxes = [np.r_[o.lo[:2], o.hi[:2]] for o in house.objects
             if o.lo[2] - room_floor(house, o.room) < BLOCKING_FLOOR and o.hi[2] - o.lo[2] > 0.05 and o.category not in ("door", "rug")]
    return np.array(boxes).reshape(-1, 4)


def _free(x, y, room, obstacles, margin) -> bool:
    if not room.contains(x, y, WALL_T + margin):
        return False
    inside = (obstacles[:, 0] - margin < x) & (x < obstacles[:, 2] + margin) & (obstacles[:, 1] - margin < y) & (y < obstacles[:, 3] + margin)
    return not inside.any()


NUDGES = [(0.0, 0.0)] + [(r * np.cos(a), r * np.sin(a)) for r in (0.3, 0.6, 0.9) for a in np.arange(8) * np.pi / 4]


def sample_viewpoints(house: House, rng: np.random.Generator, spacing: float, margin: float = 0.35):
    obstacles = _obstacles(house)
    points, rooms, doorways = [], [], []
    for room in house.rooms:
        before = len(points)
        w, d = room.x1 - room.x0, room.y1 - room.y0
        nx, ny = max(1, int(round(w / spacing))), max(1, int(round(d / spacing)))
        for i in range(nx):
            for j in range(ny):
                jx, jy = rng.uniform(-0.15, 0.15, 2) * spacing
                x0 = room.x0 + (i + 0.5) * w / nx + jx
                y0 = room.y0 + (j + 0.5) * d / ny + jy
                for dx, dy in NUDGES:
                    if _free(x0 + dx, y0 + dy, room, obstacles, margin):
                        points.append((x0 + dx, y0 + dy))
                        rooms.append(room.id)
                        doorways.append(-1)
                        break
        if len(points) == before:
            # a small furnished room (bathroom, closet): the free spot nearest its centre
            xs, ys = np.meshgrid(np.arange(room.x0, room.x1, 0.1), np.arange(room.y0, room.y1, 0.1))
            cand = sorted(zip(xs.ravel(), ys.ravel()), key=lambda q: (q[0] - room.center[0]) ** 2 + (q[1] - room.center[1]) ** 2)
            for x, y in cand:
                if _free(x, y, room, obstacles, 0.25):
                    points.append((float(x), float(y)))
                    rooms.append(room.id)
                    doorways.append(-1)
                    break
    for door in house.doors:
        if door.kind != "front":
            points.append(door.center)
            rooms.append(door.rooms[0])
            doorways.append(door.id)
    floors = [room_floor(house, r) if d < 0 else door_floor(house, house.doors[d]) for r, d in zip(rooms, doorways)]
    pos = np.array([(x, y, f + CAMERA_HEIGHT) for (x, y), f in zip(points, floors)], dtype=np.float64)
    return pos, rooms, doorways


def room_floor(house: House, room: int) -> float:
    """Height of a room's floor above its level's floor (a raised room's ``Room.floor``, else 0)."""
    return house.rooms[room].floor if 0 <= room < len(house.rooms) else 0.0


def door_floor(house: House, door) -> float:
    """A doorway's camera stands on its threshold: the higher of the two floors it joins."""
    return max(room_floor(house, r) for r in door.rooms)


def clear_segments(renderer, a: np.ndarray, b: np.ndarray, heights=CLEAR_HEIGHTS) -> np.ndarray:
    """(K,) bool: the segment a[k] -> b[k] is clear at every one of ``heights`` above the floors
    under its ends (cameras ``CAMERA_HEIGHT`` above them): floor-parallel where the floors are
    level, sloping up or down a raised room's steps where they are not."""
    delta = b - a
    dist = np.linalg.norm(delta, axis=1)
    dirs = delta / np.maximum(dist, 1e-9)[:, None]
    clear = np.ones(len(a), dtype=bool)
    for h in heights:
        rays = np.concatenate([a[:, :2], a[:, 2:3] - CAMERA_HEIGHT + h, dirs], axis=1).astype(np.float32)
        t = renderer.scene.cast_rays(o3d.core.Tensor(rays), nthreads=renderer.nthreads)["t_hit"].numpy()
        clear &= t >= dist - 1e-3
    return clear


def pairs_where(pos: np.ndarray, max_dist: float, clear, dims: int = 2) -> np.ndarray:
    """(N, N) bool, symmetric: the viewpoint pairs within ``max_dist`` of each other (over the
    first ``dims`` coordinates) for which ``clear(a, b)`` ((K, 3) ends -> (K,) bool) holds."""
    n = len(pos)
    ii, jj = np.triu_indices(n, 1)
    near = np.linalg.norm(pos[jj, :dims] - pos[ii, :dims], axis=1) <= max_dist
    ii, jj = ii[near], jj[near]
    ok = clear(pos[ii], pos[jj])
    adj = np.zeros((n, n), dtype=bool)
    adj[ii[ok], jj[ok]] = True
    return adj | adj.T


def line_of_sight(renderer, pos: np.ndarray, max_dist: float, heights=CLEAR_HEIGHTS) -> np.ndarray:
    """(N, N) bool: the segment between two viewpoints is clear at every one of ``heights``."""
    return pairs_where(pos, max_dist, lambda a, b: clear_segments(renderer, a, b, heights))


def prune(adj: np.ndarray, pos: np.ndarray, beta: float) -> np.ndarray:
    """Drop edge ab, longest first, when some c joined to both has |ac|^2 + |cb|^2 < beta |ab|^2.

    beta = 1 is the Gabriel rule. The witnesses' edges are shorter and, if they go later, have
    witnesses of their own, so every removed edge keeps a path: connectivity is preserved.
    """
    adj = adj.copy()
    d2 = ((pos[:, None, :2] - pos[None, :, :2]) ** 2).sum(-1)
    i, j = np.nonzero(np.triu(adj, 1))
    for k in np.argsort(-d2[i, j], kind="stable"):
        a, b = i[k], j[k]
        common = adj[a] & adj[b]
        if common.any() and (d2[a, common] + d2[b, common] < beta * d2[a, b]).any():
            adj[a, b] = adj[b, a] = False
    return adj


def _approach_points(house: House, door_id: int, obstacles) -> list[tuple[float, float, int]]:
    """Free spots a step in front of a door on each side: (x, y, room)."""
    door = house.doors[door_id]
    cx, cy = door.center
    out = []
    for room_id in door.rooms:
        if room_id < 0:
            continue
        room = house.rooms[room_id]
        for step in (0.8, 1.1, 0.6):
            sign = 1.0 if (room.center[0 if door.axis == "x" else 1] > door.coord) else -1.0
            x, y = (cx + sign * step, cy) if door.axis == "x" else (cx, cy + sign * step)
            if _free(x, y, room, obstacles, 0.25):
                out.append((x, y, room_id))
                break
    return out


BRIDGE_GRID = 0.25  # metres between candidate stepping stones
BRIDGE_MARGIN = PASSAGE  # their clearance from walls and furniture
BRIDGE_MIN_GAP = 0.5  # and from other viewpoints (an edge needs a length)
MAX_BRIDGES = 10  # each joins two components; more would mean a house nothing can repair


def _bridge(house: House, renderer, pos: np.ndarray, labels: np.ndarray, obstacles, max_dist: float):
    """A free spot joined by clear segments to the largest component and to another one.

    Furniture can cut a room in two (a bed across a narrow bedroom) so that the grid's viewpoints
    cannot see each other; a stepping stone between the parts joins them. Of the candidates on a
    fine grid, the one with the shortest pair of links wins. Returns (x, y, room) or None.
    """
    main = np.argmax(np.bincount(labels))
    cands = []
    for room in house.rooms:
        xs = np.arange(room.x0 + BRIDGE_MARGIN, room.x1 - BRIDGE_MARGIN, BRIDGE_GRID)
        ys = np.arange(room.y0 + BRIDGE_MARGIN, room.y1 - BRIDGE_MARGIN, BRIDGE_GRID)
        cands += [(float(x), float(y), room.id) for x in xs for y in ys
                  if _free(x, y, room, obstacles, BRIDGE_MARGIN)]
    if not cands:
        return None
    c = np.array([(x, y, room_floor(house, r) + CAMERA_HEIGHT) for x, y, r in cands])
    dist = np.linalg.norm(c[:, None, :2] - pos[None, :, :2], axis=-1)
    dist[dist.min(axis=1) < BRIDGE_MIN_GAP] = np.inf
    ci, vi = np.nonzero(dist <= max_dist)
    ok = clear_segments(renderer, c[ci], pos[vi])
    ci, vi = ci[ok], vi[ok]
    to_main = np.full(len(c), np.inf)
    to_other = np.full(len(c), np.inf)
    is_main = labels[vi] == main
    np.minimum.at(to_main, ci[is_main], dist[ci[is_main], vi[is_main]])
    np.minimum.at(to_other, ci[~is_main], dist[ci[~is_main], vi[~is_main]])
    score = to_main + to_other
    best = int(np.argmin(score))
    return cands[best] if np.isfinite(score[best]) else None


def build_graph(house: House, renderer, rng: np.random.Generator, spacing: float, max_dist: float, beta: float) -> NavGraph:
    pos, rooms, doorways = sample_viewpoints(house, rng, spacing)
    obstacles = _obstacles(house)
    tried_doors = False
    for attempt in range(MAX_BRIDGES + 2):  # the door stones, the bridges, then a last look
        adj = prune(line_of_sight(renderer, pos, max_dist), pos, beta)
        n_comp, labels = connected_components(csr_matrix(adj), directed=False)
        if n_comp == 1 or attempt == MAX_BRIDGES + 1:
            break
        main = np.argmax(np.bincount(labels))
        extra = []
        if not tried_doors:
            # a doorway cut off by furniture: add stepping stones just in front of it
            tried_doors = True
            cut = sorted({doorways[i] for i in range(len(pos)) if labels[i] != main and doorways[i] >= 0})
            extra = [q for d in cut for q in _approach_points(house, d, obstacles)]
        if not extra:
            stone = _bridge(house, renderer, pos, labels, obstacles, max_dist)
            if stone is None:
                break
            extra = [stone]
        pos = np.concatenate([pos, [(x, y, room_floor(house, r) + CAMERA_HEIGHT) for x, y, r in extra]])
        rooms = rooms + [r for _, _, r in extra]
        doorways = doorways + [-1] * len(extra)
    if n_comp > 1:
        # viewpoints nothing can reach (boxed in by furniture) are dropped
        keep = labels == np.argmax(np.bincount(labels))
        pos, adj = pos[keep], adj[np.ix_(keep, keep)]
        rooms = [r for r, k in zip(rooms, keep) if k]
        doorways = [d for d, k in zip(doorways, keep) if k]
    ids = [rng.bytes(16).hex() for _ in range(len(pos))]
    return NavGraph(ids, pos, rooms, doorways, adj)
