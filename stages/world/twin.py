"""A twin's geometry: a procedural house built around a real Matterport3D navigation graph.

The graph is kept exactly (positions, edges); everything else is built around it:

- **Levels.** A viewpoint's floor is its camera height (the pose's z) less its connectivity
  ``height``. Floors cluster into storeys: the peaks of the floor heights' density that hold
  enough viewpoints, at least ``STOREY`` apart; a viewpoint within ``LEVEL_BAND`` of a peak is on
  that level, any other (on a staircase, between storeys) is a landing of its own.
- **Rooms.** KED's betweenness rooms (``stages.partition.partition_graph``): the components left
  when the key nodes are removed, the key nodes' own components (corridors and doorways every
  route passes) as rooms too, each split by level.
- **Footprints** on one grid (``CELL``) for all levels: a level holds the cells within ``REACH``
  of its viewpoints (a landing: ``LANDING_REACH``) and within ``CORRIDOR`` of its edges; a cell
  belongs to the room of its nearest viewpoint on the level (Voronoi cells clipped to a margin)
  and has that viewpoint's floor. Where two levels hold a cell and their spaces overlap in
  height, the nearer viewpoint's level keeps it.
- **Walls** between cells of different rooms and around each level, but not within ``DOOR_HALF``
  of an edge of the level: a doorway wherever a navigable edge crosses a wall.
- **Stairs.** Every edge whose floors differ gets steps along it (``STEP_RISE`` high, ``STAIR_W``
  wide) and, climbing more than ``RAIL_MIN_RISE``, railings on both sides. Floor and ceiling
  slabs of any level that would lie between the steps and the head of a person climbing them are
  cut out (the stairwell).
- Floors, ceilings and walls get the procedural houses' materials by room type; lights hang in
  each room above its viewpoints.

Checks: every camera has its floor ``height`` below it and a ceiling above, and no edge is cut
by a wall or slab; the twin source ray-casts both (``sources.twin.blocked``, ``column_hits``) and
counts what remains (``edges_blocked``, ``cameras_blocked``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from stages.world.catalog import MPCAT40_INDEX
from stages.world.house import STEP_RISE, box_uvs
from stages.world.materials import MaterialBank, surface_material

CELL = 0.2  # metres: the footprint grid
REACH = 1.6  # a level's floor reaches this far from its viewpoints
LANDING_REACH = 0.6
CORRIDOR = 0.7  # and this far from its edges
DOOR_HALF = 0.45  # no wall this close to an edge of the level
STOREY = 1.8  # storeys' floors are at least this far apart
LEVEL_BAND = 1.0  # a viewpoint this close to a storey's floor is on it
LANDING_BAND = 0.15  # landings this close in height are one level
MIN_LEVEL_SHARE = 0.05
TREAD = 0.25  # depth of a step's slab under its top
STEPS_MIN_RISE = 0.25  # an edge climbing less crosses a riser between cells, not steps
STAIR_W = 1.0
RAIL_MIN_RISE = 0.5
RAIL_H = 0.9
HEADROOM = 0.3
PAD = 0.4  # metres around a viewpoint where its floor and ceiling are never cut  # kept clear above a climbing person's eyes
PLENUM = 1.5  # walls close the space between two levels' slabs up to this deep
WALL_PIECE = 0.6  # walls are cut into pieces this tall, so the per-vertex lighting follows the lights
MAX_LIGHTS = 3


@dataclass
class TwinGraph:
    """A scan's included viewpoints and edges, as the builder needs them."""

    ids: list[str]
    cameras: np.ndarray  # (N, 3) pose translations
    heights: np.ndarray  # (N,) camera height above the floor
    edges: np.ndarray  # (E, 2) int, i < j

    @property
    def floors(self) -> np.ndarray:
        return self.cameras[:, 2] - self.heights


def storeys(floors: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(level of each viewpoint, (L,) the level's reference floor, (L,) whether it is a landing):
    storeys first (by height), then one landing level per viewpoint between storeys."""
    n = len(floors)
    bins = np.arange(floors.min() - 1.0, floors.max() + 1.0, 0.05)
    hist, _ = np.histogram(floors, bins=np.append(bins, bins[-1] + 0.05))
    kernel = np.exp(-0.5 * (np.arange(-6, 7) * 0.05 / 0.15) ** 2)
    density = np.convolve(hist, kernel, mode="same")
    peaks = [i for i in range(1, len(density) - 1) if density[i] >= density[i - 1] and density[i] > density[i + 1]]
    mass = {i: int((np.abs(floors - bins[i]) <= LEVEL_BAND).sum()) for i in peaks}
    chosen: list[float] = []
    for i in sorted(peaks, key=lambda i: (-density[i], i)):
        if mass[i] >= max(3, MIN_LEVEL_SHARE * n) and all(abs(bins[i] - c) >= STOREY for c in chosen):
            chosen.append(float(bins[i]))
    if not chosen:
        chosen = [float(np.median(floors))]
    chosen.sort()
    ref = np.array(chosen)
    gap = np.abs(floors[:, None] - ref[None])
    level = gap.argmin(1)
    landing = gap.min(1) > LEVEL_BAND
    refs = list(ref)
    # landings at one height (within LANDING_BAND, chained in height order) share a level
    for i in sorted(np.flatnonzero(landing), key=lambda i: floors[i]):
        if len(refs) > len(ref) and abs(floors[i] - refs[-1]) <= LANDING_BAND:
            level[i] = len(refs) - 1
            continue
        level[i] = len(refs)
        refs.append(float(floors[i]))
    return level, np.array(refs), np.arange(len(refs)) >= len(ref)


@dataclass
class Cells:
    """One level's footprint on the shared grid."""

    held: np.ndarray  # (ny, nx) bool
    owner: np.ndarray  # (ny, nx) int viewpoint index (-1 where not held)
    floor: np.ndarray  # (ny, nx) float
    ceiling: np.ndarray  # (ny, nx) float
    has_floor: np.ndarray  # (ny, nx) bool (False in a stairwell)
    has_ceiling: np.ndarray


@dataclass
class TwinGeometry:
    level: np.ndarray  # (N,) level of each viewpoint
    level_floor: np.ndarray  # (L,) reference floor of each level
    landing: np.ndarray  # (L,) bool
    room: np.ndarray  # (N,) room of each viewpoint (0..R-1)
    room_level: list[int]
    room_cells: list[np.ndarray]  # per room: (K, 2) cell centres (x, y)
    origin: np.ndarray  # (2,) grid origin (x, y) of cell (0, 0)'s corner
    cells: list[Cells]
    stair_edges: list[int]  # indices into graph.edges
    ceiling_height: float
    chunks: list[tuple] = field(default_factory=list)  # (tris (T,3,3), material (T,), sem, inst, room)


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance of each 2-D point to segment ab, the projection parameter t in [0, 1])."""
    d = b - a
    length2 = float(d @ d)
    t = np.clip(((points - a) @ d) / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1), t


def key_node_rooms(graph: TwinGraph, key_node_fraction: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """(component label of each viewpoint, whether it is a key node): KED's rooms, and the key
    nodes' own components as further rooms (the corridors)."""
    from stages.lib.graphlib import Graph
    from stages.partition.stage import partition_graph

    pos = graph.cameras
    g = Graph.from_edges(graph.ids, [(graph.ids[i], graph.ids[j], float(np.linalg.norm(pos[i] - pos[j])))
                                     for i, j in graph.edges])
    rooms = partition_graph("twin", g, key_node_fraction)
    index = {vp: k for k, vp in enumerate(graph.ids)}
    label = np.full(len(graph.ids), -1)
    for r, members in enumerate(rooms.rooms):
        label[[index[v] for v in members]] = r
    key = np.zeros(len(graph.ids), bool)
    key[[index[v] for v in rooms.key_nodes]] = True
    next_label = len(rooms.rooms)
    for members in g.subgraph(rooms.key_nodes).components():
        label[[index[v] for v in members]] = next_label
        next_label += 1
    return label, key


def build_cells(graph: TwinGraph, level: np.ndarray, level_floor: np.ndarray, landing: np.ndarray, ceiling_height: float):
    """(grid origin, shape, per-level Cells) before the stairwells are cut."""
    cams, floors = graph.cameras, graph.floors
    lo = cams[:, :2].min(0) - REACH - CELL
    hi = cams[:, :2].max(0) + REACH + CELL
    nx, ny = (np.ceil((hi - lo) / CELL)).astype(int)
    xs = lo[0] + (np.arange(nx) + 0.5) * CELL
    ys = lo[1] + (np.arange(ny) + 0.5) * CELL
    centres = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)  # (ny * nx, 2), row-major in y
    n_levels = len(landing)
    out, dist_of = [], []
    for lv in range(n_levels):
        members = np.flatnonzero(level == lv)
        if not len(members):  # a storey whose viewpoints all went to a nearer one
            empty = np.zeros((ny, nx), bool)
            out.append(Cells(empty, np.full((ny, nx), -1), np.zeros((ny, nx)), np.zeros((ny, nx)), empty.copy(), empty.copy()))
            dist_of.append(np.full((ny, nx), np.inf))
            continue
        reach = LANDING_REACH if landing[lv] else REACH
        tree = cKDTree(cams[members, :2])
        dist, nearest = tree.query(centres, distance_upper_bound=max(reach, CORRIDOR) + 2 * REACH)
        ok = np.isfinite(dist)
        owner = np.full(len(centres), -1)
        owner[ok] = members[nearest[ok]]
        held = dist <= reach
        corridor = np.zeros(len(centres), bool)  # within CORRIDOR of an edge of the level: it must stay
        for e, (i, j) in enumerate(graph.edges):
            if level[i] != lv and level[j] != lv:
                continue
            a, b = cams[i, :2], cams[j, :2]
            box = (centres[:, 0] >= min(a[0], b[0]) - CORRIDOR) & (centres[:, 0] <= max(a[0], b[0]) + CORRIDOR) & \
                  (centres[:, 1] >= min(a[1], b[1]) - CORRIDOR) & (centres[:, 1] <= max(a[1], b[1]) + CORRIDOR)
            k = np.flatnonzero(box)
            d, _ = _segment_distance(centres[k], a, b)
            near = k[d <= CORRIDOR]
            held[near] = True
            if level[i] == level[j]:
                corridor[near] = True
            # a corridor cell of an edge that leaves the level belongs to the end on the level
            end = i if level[i] == lv else j
            far = near[owner[near] < 0]
            owner[far] = end
        held &= owner >= 0
        fl = np.where(held, floors[np.maximum(owner, 0)], 0.0)
        base = float(np.median(floors[members])) + ceiling_height
        # under a storey less than a ceiling height above, the ceiling is that storey's floor
        higher = [f for f, is_landing in zip(level_floor, landing) if not is_landing and f > float(np.median(floors[members])) + 0.5]
        if higher:
            base = min(base, min(higher) - 0.05)
        ceil = np.where(held, np.maximum(base, cams[np.maximum(owner, 0), 2] + HEADROOM + 0.1), 0.0)
        out.append(Cells(held.reshape(ny, nx), owner.reshape(ny, nx), fl.reshape(ny, nx), ceil.reshape(ny, nx),
                         held.reshape(ny, nx).copy(), held.reshape(ny, nx).copy()))
        # who keeps a contested cell: a camera's pad first, then an edge's corridor, then the nearer
        d2 = np.linalg.norm(centres - cams[np.maximum(owner, 0), :2], axis=1)
        d2 = np.where(d2 < PAD, d2, np.where(corridor, 100.0, 200.0 + d2))
        dist_of.append(np.where(held, d2, np.inf).reshape(ny, nx))
    # Two levels whose spaces overlap in height cannot both hold a cell: the nearer viewpoint's does.
    for a in range(n_levels):
        for b in range(a + 1, n_levels):
            both = out[a].held & out[b].held
            if not both.any():
                continue
            overlap = both & (out[a].floor < out[b].ceiling) & (out[b].floor < out[a].ceiling)
            lose_a = overlap & (dist_of[a] > dist_of[b])
            lose_b = overlap & ~lose_a
            for lv, lose in ((a, lose_a), (b, lose_b)):
                c = out[lv]
                c.held[lose] = c.has_floor[lose] = c.has_ceiling[lose] = False
                c.owner[lose] = -1
                dist_of[lv][lose] = np.inf
    return lo, (ny, nx), out


def stair_ramp(graph: TwinGraph, i: int, j: int):
    """(low end, high end, xy start, xy end of the steps, t0, t1): the steps run from t0 to t1 of
    the edge (low to high), leaving each viewpoint its own floor around it."""
    floors, cams = graph.floors, graph.cameras
    lo, hi = (i, j) if floors[i] <= floors[j] else (j, i)
    length = float(np.linalg.norm(cams[hi, :2] - cams[lo, :2]))
    t0 = min(0.3 / max(length, 1e-6), 0.25)
    return lo, hi, t0, 1.0 - t0


def cut_stairwells(graph: TwinGraph, geo_cells: list[Cells], origin: np.ndarray, stair_edges: list[int]) -> None:
    """Open the stairwells: a floor or ceiling slab that would lie between a staircase's steps and
    the head of a person on it is cut out, and where no other level's space lies beyond the cut,
    the slab moves instead -- a ceiling up above the climber's head, a floor down under the steps
    (the stair's own soffit and sides), so that a view up or down a stairwell meets a surface."""
    cams, floors = graph.cameras, graph.floors
    ny, nx = geo_cells[0].held.shape
    xs = origin[0] + (np.arange(nx) + 0.5) * CELL
    ys = origin[1] + (np.arange(ny) + 0.5) * CELL
    centres = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    need_ceiling = [np.full(len(centres), -np.inf) for _ in geo_cells]
    need_floor = [np.full(len(centres), np.inf) for _ in geo_cells]
    for e in stair_edges:
        i, j = graph.edges[e]
        lo, hi, t0, t1 = stair_ramp(graph, i, j)
        a, b = cams[lo, :2], cams[hi, :2]
        d, t = _segment_distance(centres, a, b)
        near = np.flatnonzero(d <= CORRIDOR)
        t = t[near]
        ramp = floors[lo] + np.clip((t - t0) / max(t1 - t0, 1e-6), 0, 1) * (floors[hi] - floors[lo])
        eye = cams[lo, 2] + t * (cams[hi, 2] - cams[lo, 2])
        for k, c in enumerate(geo_cells):
            fl, ce = c.floor.reshape(-1), c.ceiling.reshape(-1)
            # a viewpoint's own pad keeps its floor and ceiling: a camera stands on it
            pad = np.linalg.norm(centres[near] - cams[np.maximum(c.owner.reshape(-1)[near], 0), :2], axis=1) < PAD
            held = c.held.reshape(-1)[near] & ~pad
            hf = c.has_floor.reshape(-1)
            hc = c.has_ceiling.reshape(-1)
            # a pad's ceiling too low for the line leaving it up a steep stair is raised over it
            low = c.held.reshape(-1)[near] & pad & c.has_ceiling.reshape(-1)[near] & (ce[near] > ramp + 0.2) & (ce[near] < eye + 0.1)
            raised = eye + HEADROOM + 0.05
            low &= ~_inside_another([o for o in geo_cells if o is not c], _scatter(len(centres), near, raised))[near]
            ce[near[low]] = np.maximum(ce[near[low]], raised[low])
            cut_f = held & (fl[near] > ramp + 0.2) & (fl[near] < eye + HEADROOM)
            cut_c = held & (ce[near] > ramp + 0.2) & (ce[near] < eye + 0.1)
            hf[near[cut_f]] = False
            hc[near[cut_c]] = False
            np.minimum.at(need_floor[k], near[cut_f], ramp[cut_f] - TREAD)
            np.maximum.at(need_ceiling[k], near[cut_c], eye[cut_c] + HEADROOM + 0.05)
    for k, c in enumerate(geo_cells):
        fl, ce = c.floor.reshape(-1), c.ceiling.reshape(-1)
        hf, hc = c.has_floor.reshape(-1), c.has_ceiling.reshape(-1)
        others = [o for m, o in enumerate(geo_cells) if m != k]
        # another level's space right above (below) the cut: its own slabs close the view there
        above = np.zeros(len(centres), bool)
        below = np.zeros(len(centres), bool)
        for o in others:
            oh = o.held.reshape(-1)
            above |= oh & (o.floor.reshape(-1) >= ce - HEADROOM - 1.0) & (o.floor.reshape(-1) > fl)
            below |= oh & (o.ceiling.reshape(-1) <= fl + 1.0) & (o.ceiling.reshape(-1) < ce)
        up = np.isfinite(need_ceiling[k]) & ~hc & ~above & ~_inside_another(others, need_ceiling[k])
        ce[up] = need_ceiling[k][up]
        hc[up] = True
        down = np.isfinite(need_floor[k]) & ~hf & ~below & ~_inside_another(others, need_floor[k])
        fl[down] = need_floor[k][down]
        hf[down] = True


def _scatter(n: int, index: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.full(n, np.nan)
    out[index] = values
    return out


def _inside_another(others: list[Cells], z: np.ndarray) -> np.ndarray:
    """(cells,) whether height ``z`` lies inside the space another level holds at each cell: a
    moved slab may not end up in a room of another level."""
    out = np.zeros(len(z), bool)
    for o in others:
        out |= o.held.reshape(-1) & (z > o.floor.reshape(-1) - 0.05) & (z < o.ceiling.reshape(-1) + 0.05)
    return out


class SoupParts:
    """Triangles with their per-triangle attributes, gathered chunk by chunk."""

    def __init__(self):
        self.chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, tris: np.ndarray, material, sem, inst, room) -> None:
        n = len(tris)
        if n == 0:
            return
        full = lambda v, dt: np.broadcast_to(np.asarray(v, dt), (n,)).copy()  # noqa: E731
        self.chunks.append((np.asarray(tris, np.float32), full(material, np.int32), full(sem, np.uint16),
                            full(inst, np.uint16), full(room, np.int16)))

    def add_mesh(self, mesh: trimesh.Trimesh, material, sem, inst, room) -> None:
        self.add(mesh.triangles, material, sem, inst, room)


def quads(corners: np.ndarray) -> np.ndarray:
    """(Q, 4, 3) quads (corners in order) -> (2Q, 3, 3) triangles."""
    return np.concatenate([corners[:, [0, 1, 2]], corners[:, [0, 2, 3]]])


def _repeat2(values: np.ndarray) -> np.ndarray:
    return np.concatenate([values, values])


def slab_triangles(c: Cells, origin: np.ndarray, room_of_vp: np.ndarray, mats: dict, parts: SoupParts,
                   edges: list = ()) -> None:
    """Floor and ceiling quads of a level's cells, and the risers between cells of different height
    (``edges``: (a, b, lowest floor, highest camera) of every edge, kept clear of ceiling steps)."""
    ny, nx = c.held.shape
    iy, ix = np.nonzero(c.held)
    x0 = origin[0] + ix * CELL
    y0 = origin[1] + iy * CELL
    rooms = room_of_vp[c.owner[iy, ix]]
    for kind, has, z, sem in (("floor", c.has_floor, c.floor, "floor"), ("ceiling", c.has_ceiling, c.ceiling, "ceiling")):
        k = has[iy, ix]
        zz = z[iy, ix][k]
        xa, ya = x0[k], y0[k]
        corners = np.stack([np.stack([xa, ya, zz], -1), np.stack([xa + CELL, ya, zz], -1),
                            np.stack([xa + CELL, ya + CELL, zz], -1), np.stack([xa, ya + CELL, zz], -1)], 1)
        r = rooms[k]
        tris = quads(corners)
        parts.add(tris, _repeat2(np.array([mats[int(q)][kind] for q in r], np.int32)), MPCAT40_INDEX[sem], 0, _repeat2(r))
    # Risers and ceiling steps between neighbouring cells of the level.
    for axis in (0, 1):
        a = c.held[:, :-1] & c.held[:, 1:] if axis == 1 else c.held[:-1] & c.held[1:]
        for z, has in ((c.floor, c.has_floor), (c.ceiling, c.has_ceiling)):
            za, zb = (z[:, :-1], z[:, 1:]) if axis == 1 else (z[:-1], z[1:])
            ha, hb = (has[:, :-1], has[:, 1:]) if axis == 1 else (has[:-1], has[1:])
            m = a & ha & hb & (np.abs(za - zb) > 1e-3)
            jy, jx = np.nonzero(m)
            if not len(jy):
                continue
            z0, z1 = np.minimum(za[m], zb[m]), np.maximum(za[m], zb[m])
            if axis == 1:  # the boundary x = origin + (jx + 1) * CELL, from y to y + CELL
                xb = origin[0] + (jx + 1) * CELL
                ya = origin[1] + jy * CELL
                corners = np.stack([np.stack([xb, ya, z0], -1), np.stack([xb, ya + CELL, z0], -1),
                                    np.stack([xb, ya + CELL, z1], -1), np.stack([xb, ya, z1], -1)], 1)
                owner = c.owner[jy, jx]
            else:
                yb = origin[1] + (jy + 1) * CELL
                xa = origin[0] + jx * CELL
                corners = np.stack([np.stack([xa, yb, z0], -1), np.stack([xa + CELL, yb, z0], -1),
                                    np.stack([xa + CELL, yb, z1], -1), np.stack([xa, yb, z1], -1)], 1)
                owner = c.owner[jy, jx]
            if z is c.ceiling and edges:
                # a ceiling step where an edge passes under it is left open, as a doorway is
                mid = corners[:, [0, 2], :2].mean(1)
                keep = np.ones(len(mid), bool)
                for a, b, zlo, zhi in edges:
                    d, _ = _segment_distance(mid, a, b)
                    keep &= ~((d < DOOR_HALF) & (z0 < zhi + HEADROOM) & (z1 > zlo))
                corners, owner = corners[keep], owner[keep]
            r = room_of_vp[owner]
            parts.add(quads(corners), _repeat2(np.array([mats[int(q)]["wall"] for q in r], np.int32)),
                      MPCAT40_INDEX["wall"], 0, _repeat2(r))


def plenum_bounds(cells: list[Cells], lv: int) -> tuple[np.ndarray, np.ndarray]:
    """(bottom, top) a wall of level ``lv`` spans at each cell: from its floor down to the ceiling
    of a level below, and from its ceiling up to the floor of a level above, where those are
    within ``PLENUM`` -- the space between two storeys' slabs is closed at the walls, or a view up a
    stairwell would see out through it."""
    c = cells[lv]
    bottom, top = c.floor - 0.1, c.ceiling + 0.05
    for k, o in enumerate(cells):
        if k == lv:
            continue
        below = c.held & o.held & (o.ceiling <= c.floor + 0.05) & (o.ceiling > c.floor - PLENUM)
        bottom = np.where(below, np.minimum(bottom, o.ceiling), bottom)
        above = c.held & o.held & (o.floor >= c.ceiling - 0.05) & (o.floor < c.ceiling + PLENUM)
        top = np.where(above, np.maximum(top, o.floor), top)
    return bottom, top


def wall_triangles(graph: TwinGraph, lv: int, level: np.ndarray, cells: list[Cells], origin: np.ndarray,
                   room_of_vp: np.ndarray, mats: dict, parts: SoupParts) -> None:
    """Walls on the level's cell boundaries between rooms and around it, less the doorways."""
    cams = graph.cameras
    c = cells[lv]
    held = np.pad(c.held, 1)
    owner = np.pad(c.owner, 1, constant_values=-1)
    room = np.where(held & (owner >= 0), room_of_vp[np.maximum(owner, 0)], -1)
    bottom, top = plenum_bounds(cells, lv)
    floor = np.pad(bottom, 1)
    ceil = np.pad(top, 1)
    floors = graph.floors
    # every edge whose walking span (its lower floor to its higher camera) meets the level's
    # walls can need a doorway in them: the level's own, and others' passing through its space
    edges = [(cams[i, :2], cams[j, :2], min(floors[i], floors[j]), max(cams[i, 2], cams[j, 2])) for i, j in graph.edges]
    segs = []  # (p0 (2,), p1 (2,), side cell (y, x) in padded coords, normal (2,))
    for axis in (0, 1):
        if axis == 1:  # boundary between (y, x) and (y, x + 1)
            ra, rb = room[:, :-1], room[:, 1:]
        else:
            ra, rb = room[:-1], room[1:]
        diff = ra != rb
        jy, jx = np.nonzero(diff)
        for y, x in zip(jy, jx):
            if axis == 1:
                bx = origin[0] + x * CELL  # padded x index x is grid x - 1; boundary after grid cell x - 1
                p0, p1 = np.array([bx, origin[1] + (y - 1) * CELL]), np.array([bx, origin[1] + y * CELL])
                sides = ((y, x, np.array([-1.0, 0.0])), (y, x + 1, np.array([1.0, 0.0])))
            else:
                by = origin[1] + y * CELL
                p0, p1 = np.array([origin[0] + (x - 1) * CELL, by]), np.array([origin[0] + x * CELL, by])
                sides = ((y, x, np.array([0.0, -1.0])), (y + 1, x, np.array([0.0, 1.0])))
            segs.append((p0, p1, sides))
    if not segs:
        return
    mids = np.array([(p0 + p1) / 2 for p0, p1, _ in segs])
    spans = np.array([(min(floor[y, x] for y, x, _ in sides if held[y, x]), max(ceil[y, x] for y, x, _ in sides if held[y, x]))
                      for _, _, sides in segs])
    door = np.zeros(len(segs), bool)
    for a, b, zlo, zhi in edges:
        d, _ = _segment_distance(mids, a, b)
        door |= (d < DOOR_HALF) & (spans[:, 0] < zhi) & (spans[:, 1] > zlo)
    quads_out, mat_out, room_out = [], [], []
    for (p0, p1, sides), is_door in zip(segs, door):
        if is_door:
            continue
        held_sides = [(y, x, n) for y, x, n in sides if held[y, x]]
        z0 = min(floor[y, x] for y, x, _ in held_sides)
        z1 = max(ceil[y, x] for y, x, _ in held_sides)
        pieces = max(1, int(math.ceil((z1 - z0) / WALL_PIECE)))
        zs = np.linspace(z0, z1, pieces + 1)
        for y, x, n in held_sides:
            # each side's face sits a little inside its own cell, lit by its own room
            off = -n * 0.03  # n points from the boundary towards the other side
            along = (p1 - p0) / CELL * 0.03  # and a little longer, closing the corners
            q0, q1 = p0 + off - along, p1 + off + along
            r = int(room[y, x])
            for za, zb in zip(zs[:-1], zs[1:]):
                quads_out.append([[q0[0], q0[1], za], [q1[0], q1[1], za], [q1[0], q1[1], zb], [q0[0], q0[1], zb]])
                mat_out.append(mats[r]["wall"])
                room_out.append(r)
    if quads_out:
        parts.add(quads(np.array(quads_out)), _repeat2(np.array(mat_out, np.int32)), MPCAT40_INDEX["wall"], 0,
                  _repeat2(np.array(room_out)))


def stair_meshes(graph: TwinGraph, e: int) -> tuple[list[trimesh.Trimesh], list[trimesh.Trimesh]]:
    """(step boxes, railing pieces) along edge ``e``."""
    i, j = graph.edges[e]
    lo, hi, t0, t1 = stair_ramp(graph, i, j)
    cams, floors = graph.cameras, graph.floors
    a, b = cams[lo, :2], cams[hi, :2]
    rise = float(floors[hi] - floors[lo])
    n = max(1, int(round(rise / STEP_RISE)))
    d = b - a
    length = float(np.linalg.norm(d))
    yaw = math.atan2(d[1], d[0])
    run = length * (t1 - t0) / n
    steps = []
    for k in range(n):
        tm = t0 + (k + 0.5) * (t1 - t0) / n
        top = floors[lo] + (k + 1) * rise / n
        # a tread on its stringer, not a solid block: the space under the upper steps stays open,
        # as under real stairs (a flat edge on the level below may pass there)
        bottom = max(floors[lo] - 0.02, top - max(TREAD, rise / n + 0.05))
        centre = np.array([*(a + tm * d), (top + bottom) / 2])
        m = trimesh.creation.box((run + 0.01, STAIR_W, top - bottom))
        m.apply_transform(trimesh.transformations.rotation_matrix(yaw, (0, 0, 1)))
        m.apply_translation(centre)
        steps.append(m)
    rails = []
    if abs(rise) > RAIL_MIN_RISE:
        side = np.array([-d[1], d[0]]) / max(length, 1e-9) * (STAIR_W / 2 + 0.04)
        start = a + t0 * d
        end = a + t1 * d
        for s in (side, -side):
            p0 = np.array([*(start + s), floors[lo] + RAIL_H])
            p1 = np.array([*(end + s), floors[hi] + RAIL_H])
            rail = [trimesh.creation.cylinder(radius=0.025, segment=[p0, p1], sections=8)]
            for f in np.linspace(0, 1, max(2, int(length / 0.8) + 1)):
                q = start + f * (end - start) + s
                z = floors[lo] + f * rise
                rail.append(trimesh.creation.cylinder(radius=0.015, segment=[[*q, z], [*q, z + RAIL_H]], sections=6))
            rails.append(trimesh.util.concatenate(rail))
    return steps, rails


def build(graph: TwinGraph, rng: np.random.Generator, bank: MaterialBank, room_types: "callable", key_fraction: float = 0.1):
    """(geometry with the structure's soup chunks, room types, room materials, the stairs' pieces).

    ``room_types(members, landings, corridors)`` gets, per room, its viewpoint indices, whether
    it is a landing and whether it is made of key nodes, and returns one type per room (the caller
    knows the objects). The stairs' pieces (treads and railings) are returned apart, so that the
    caller's edge check can drop one that cuts another edge."""
    from stages.world.house import _materials

    ceiling_height = float(np.round(rng.uniform(2.5, 2.9), 2))
    level, level_floor, landing = storeys(graph.floors)
    label, key = key_node_rooms(graph, key_fraction)
    # a room: a component on one level; each landing its own room
    pairs = {}
    room = np.empty(len(graph.ids), int)
    for k in range(len(graph.ids)):
        tag = (int(label[k]), int(level[k])) if not landing[level[k]] else ("landing", k)
        room[k] = pairs.setdefault(tag, len(pairs))
    n_rooms = len(pairs)
    room_level = [0] * n_rooms
    for k in range(len(graph.ids)):
        room_level[room[k]] = int(level[k])
    origin, shape, cells = build_cells(graph, level, level_floor, landing, ceiling_height)
    floors = graph.floors
    stair_edges = [e for e, (i, j) in enumerate(graph.edges) if abs(floors[i] - floors[j]) > STEPS_MIN_RISE]
    cut_stairwells(graph, cells, origin, stair_edges)
    ny, nx = shape
    xs = origin[0] + (np.arange(nx) + 0.5) * CELL
    ys = origin[1] + (np.arange(ny) + 0.5) * CELL
    room_cells = [[] for _ in range(n_rooms)]
    for c in cells:
        iy, ix = np.nonzero(c.held)
        for r, x, y in zip(room[c.owner[iy, ix]], xs[ix], ys[iy]):
            room_cells[r].append((x, y))
    room_cells = [np.array(rc, float).reshape(-1, 2) for rc in room_cells]
    kinds = room_types([np.flatnonzero(room == r) for r in range(n_rooms)], [bool(landing[room_level[r]]) for r in range(n_rooms)],
                       [bool(key[room == r].all()) for r in range(n_rooms)])
    rooms_for_mats = [_RoomStub(r, kinds[r]) for r in range(n_rooms)]
    mats = _materials(rng, rooms_for_mats, bank)
    parts = SoupParts()
    spans = [(graph.cameras[i, :2], graph.cameras[j, :2], min(floors[i], floors[j]), max(graph.cameras[i, 2], graph.cameras[j, 2]))
             for i, j in graph.edges]
    for lv, c in enumerate(cells):
        slab_triangles(c, origin, room, mats, parts, spans)
        if not landing[lv]:
            wall_triangles(graph, lv, level, cells, origin, room, mats, parts)
    stair_mat = bank.add(surface_material(rng, "stairs", "planks", "floor"))
    rail_mat = bank.add(surface_material(rng, "railing", "paint", "wall"))
    stairs = []  # (edge, "step" | "railing", mesh, material, class, room): each may be dropped where it cuts another edge
    for e in stair_edges:
        steps, rail = stair_meshes(graph, e)
        i, j = graph.edges[e]
        r = int(room[i] if floors[i] <= floors[j] else room[j])
        stairs += [(e, "step", m, stair_mat, MPCAT40_INDEX["stairs"], r) for m in steps]
        stairs += [(e, "railing", m, rail_mat, MPCAT40_INDEX["railing"], r) for m in rail]
    geo = TwinGeometry(level, level_floor, landing, room, room_level, room_cells, origin, cells, stair_edges,
                       ceiling_height, parts.chunks)
    return geo, kinds, mats, stairs


@dataclass
class _RoomStub:
    id: int
    type: str


def lights(geo: TwinGeometry, graph: TwinGraph, rng: np.random.Generator) -> np.ndarray:
    """(R, MAX_LIGHTS, 4) lights: in each room, above up to three of its viewpoints, spread out."""
    out = np.zeros((len(geo.room_level), MAX_LIGHTS, 4), np.float32)
    for r in range(len(geo.room_level)):
        members = np.flatnonzero(geo.room == r)
        pick = members[np.linspace(0, len(members) - 1, min(MAX_LIGHTS, len(members))).astype(int)]
        for k, v in enumerate(np.unique(pick)):
            c = geo.cells[geo.level[v]]
            x, y = graph.cameras[v, :2]
            iy = int((y - geo.origin[1]) // CELL)
            ix = int((x - geo.origin[0]) // CELL)
            top = c.ceiling[iy, ix] if c.held[iy, ix] else graph.cameras[v, 2] + 1.0
            out[r, k] = (x, y, top - 0.15, rng.uniform(0.8, 1.1))
    return out


def soup_arrays(chunks: list[tuple], bank: MaterialBank):
    """(tris, uvs, material, sem, inst, room) of all chunks, with world-space UVs."""
    tris = np.concatenate([c[0] for c in chunks]).astype(np.float32)
    material = np.concatenate([c[1] for c in chunks])
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    tile = np.array([m.tile_m for m in bank.materials], np.float32)[material]
    uvs = np.empty((len(tris), 3, 2), np.float32)
    for t in np.unique(tile):
        sel = tile == t
        uvs[sel] = box_uvs(tris[sel], normals[sel], float(t))
    return (tris, uvs, material, np.concatenate([c[2] for c in chunks]), np.concatenate([c[3] for c in chunks]),
            np.concatenate([c[4] for c in chunks]))
