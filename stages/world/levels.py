"""Procedural houses of several levels (``world.max_levels``), joined by stair halls.

With ``max_levels`` 1 (the default) a house is ``house.generate_house`` and its graph
``navgraph.build_graph``, as always. Above 1, a house draws its number of levels from
``level_shares`` and then:

- **Levels.** One floor plan per level (``layout.make_layout``), each with its corner at the
  origin, so the footprints overlap; level k+1's floor lies level k's ceiling height and a
  ``SLAB`` above level k's. Upper levels have no front door. Each level is furnished and gets its
  own viewpoint graph (``build_graph`` on that level alone), then all are stacked.
- **Stair halls.** Levels k and k+1 are joined by a hall built outside the footprints against an
  outer wall both plans share: the y = 0 wall for the first flight, the x = 0 wall for the second
  (so two halls never meet). A straight flight runs along the wall, between a landing viewpoint
  in front of a doorway of level k and one in front of a doorway of level k+1, both doorways cut
  into rooms of the plans before they are furnished. The treads and railings are the twins'
  (``twin.stair_meshes``: ``twin.STEP_RISE`` risers, here ``RUN`` deep); ``STAIR_STOPS``
  viewpoints stand on treads of the flight, each camera ``CAMERA_HEIGHT`` above its tread, so the
  flight is a chain of navigable edges climbing about 0.6 m each, and each of its viewpoints is
  also joined to the next but one (``SKIP``). The hall has its own floor,
  walls (doorways at both ends) and ceiling above the upper doorway; nothing of a level lies over
  the flight, so no slab is cut. The hall is a room of type ``stairs`` on the lower level.
- The landing viewpoints are joined to their level's viewpoints in clear sight at knee, hip and eye
  height (``navgraph.CLEAR_HEIGHTS`` above their floor) and the whole graph is pruned with the
  levels' rule; a house whose graph comes out disconnected, or whose plans leave no place for a
  hall, is drawn again, and after ``ATTEMPTS`` it has one level fewer.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import open3d as o3d
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from stages.world import shapes, twin
from stages.world.catalog import MPCAT40_INDEX
from stages.world.furnish import DOOR_H, WALL_T
from stages.world.house import SURFACE_EDGE, House, Soup, SoupBuilder, generate_house, house_from_layout
from stages.world.layout import DOOR_MARGIN, EPS, Door, Layout, Room, make_layout
from stages.world.materials import MaterialBank, surface_material
from stages.world.navgraph import CAMERA_HEIGHT, CLEAR_HEIGHTS, NavGraph, build_graph, pairs_where, prune
from stages.world.render import Renderer

SLAB = 0.25  # metres between a level's ceiling and the next level's floor
HALL_W = 1.4  # inside width of a stair hall (1 m treads, railings either side)
RUN = 0.27  # going of a step
END = 0.7  # the hall reaches this far past each landing viewpoint
DOOR_W = 0.9
SIDES = ("y", "x")  # flight k stands against the wall line y = 0 (k = 0) or x = 0 (k = 1)
STAIR_STOPS = 4
"""Viewpoints on the treads of a flight. Four split a storey's 2.75-3.15 m rise into five climbs of
0.52-0.65 m (three or four steps each), as Matterport3D's stairs have a camera every metre or so."""
SKIP = 2
"""A flight's viewpoints are also joined to the one ``SKIP`` along (a camera on the stairs sees the
next but one in a straight flight, as Matterport3D's stair viewpoints link to several): these edges
are kept whatever the pruning rule, which only looks at floor-plan distances and so would drop
them, and a shortest path crosses a storey in 3 edges (4 viewpoints of R2R's 4-7)."""
ATTEMPTS = 6
DEFAULT_SHARES = (0.34, 0.45, 0.21)


def _setting(world, key: str, default=None):
    if isinstance(world, dict):
        return world.get(key, default)
    return getattr(world, key, default)


def procedural_house(rng: np.random.Generator, world, threads: int = 0) -> tuple[House, Renderer, NavGraph]:
    """(house, its renderer, its graph) of the procedural source for the world settings ``world``
    (a ``WorldConfig`` or the run manifest's dict); the same seed gives the same house."""
    min_rooms, max_rooms = int(_setting(world, "min_rooms")), int(_setting(world, "max_rooms"))
    spacing, max_dist, beta = (float(_setting(world, k)) for k in ("viewpoint_spacing", "max_edge_length", "prune_beta"))
    max_levels = int(_setting(world, "max_levels", 1) or 1)
    outdoor = bool(_setting(world, "outdoor", False))
    raised = float(_setting(world, "raised_rooms", 0.0) or 0.0)
    n_levels = 1
    if max_levels > 1:
        shares = np.array(list(_setting(world, "level_shares", DEFAULT_SHARES))[:max_levels], float)
        n_levels = 1 + int(rng.choice(len(shares), p=shares / shares.sum()))
    for levels in range(n_levels, 1, -1):
        for _ in range(ATTEMPTS):
            built = _stacked(rng, levels, min_rooms, max_rooms, spacing, max_dist, beta, threads, outdoor, raised)
            if built is not None:
                return built
    house = generate_house(rng, min_rooms, max_rooms, outdoor=outdoor, raised=raised)
    renderer = Renderer(house, nthreads=threads)
    return house, renderer, build_graph(house, renderer, rng, spacing, max_dist, beta)


# ---------------------------------------------------------------- placing the flights


@dataclasses.dataclass
class Flight:
    lower: int  # the level at its foot
    axis: str  # "y": the hall lies at y in [-HALL_W, 0], the flight runs along x; "x": the same, x and y swapped
    s_bottom: float  # along the wall: the foot's landing viewpoint and doorway
    s_top: float
    floor_lo: float
    floor_hi: float
    top: float  # the hall's ceiling
    doors: tuple[int, int] = (-1, -1)  # the doorways' ids in their level's plan

    @property
    def span(self) -> tuple[float, float]:
        return min(self.s_bottom, self.s_top) - END, max(self.s_bottom, self.s_top) + END


def _xy(axis: str, s: float, n: float) -> tuple[float, float]:
    return (s, n) if axis == "y" else (n, s)


def flight_length(rise: float) -> float:
    """Horizontal distance between a flight's two landing viewpoints: ``twin.stair_ramp`` leaves
    0.3 m of floor at each end, the steps ``RUN`` deep between."""
    return 0.6 + max(1, int(round(rise / twin.STEP_RISE))) * RUN


def _door_room(layout: Layout, axis: str, s: float) -> int | None:
    """The room of ``layout`` on the wall line ``axis`` = 0 whose wall holds a doorway at ``s``."""
    for r in layout.rooms:
        lo, hi, on = (r.x0, r.x1, abs(r.y0) < EPS) if axis == "y" else (r.y0, r.y1, abs(r.x0) < EPS)
        if on and lo + DOOR_MARGIN + 0.1 <= s - DOOR_W / 2 and s + DOOR_W / 2 <= hi - DOOR_MARGIN - 0.1:
            return r.id
    return None


def _wall_clear(layout: Layout, axis: str, s0: float, s1: float) -> bool:
    """No door of ``layout`` in the wall line ``axis`` = 0 between s0 and s1."""
    return not any(d.axis == axis and abs(d.coord) < EPS and d.s1 > s0 - 0.2 and d.s0 < s1 + 0.2 for d in layout.doors)


def _place_flight(rng, lower: Layout, upper: Layout, axis: str, length: float) -> tuple[float, float, int, int] | None:
    """(s_bottom, s_top, room at the foot, room at the head) of a flight of ``length`` along the
    wall line ``axis`` = 0, drawn among the places both plans allow, or None."""
    extent = max(max(r.x1 if axis == "y" else r.y1 for r in lay.rooms) for lay in (lower, upper))
    options = []
    for s_b in np.round(np.arange(0.1 + END, extent, 0.1), 3):
        for sign in (1.0, -1.0):
            s_t = round(float(s_b + sign * length), 3)
            lo, hi = min(s_b, s_t) - END, max(s_b, s_t) + END
            if lo < 0.1:
                continue
            ra, rb = _door_room(lower, axis, float(s_b)), _door_room(upper, axis, s_t)
            if ra is None or rb is None or not _wall_clear(lower, axis, lo, hi) or not _wall_clear(upper, axis, lo, hi):
                continue
            options.append((float(s_b), s_t, ra, rb))
    if not options:
        return None
    return options[int(rng.integers(len(options)))]


def _add_door(layout: Layout, room: int, axis: str, s: float) -> int:
    layout.doors.append(Door(len(layout.doors), (room, -1), axis, 0.0, round(s - DOOR_W / 2, 3), round(s + DOOR_W / 2, 3), "door"))
    return len(layout.doors) - 1


# ---------------------------------------------------------------- the stacked house


def _stacked(rng, n_levels, min_rooms, max_rooms, spacing, max_dist, beta, threads, outdoor=False, raised=0.0):
    """A house of ``n_levels`` levels (see the module docstring), or None where this draw fails."""
    layouts = [make_layout(rng, int(rng.integers(min_rooms, max_rooms + 1))) for _ in range(n_levels)]
    heights = [float(np.round(rng.uniform(2.5, 2.9), 2)) for _ in range(n_levels)]
    floors = [0.0]
    for h in heights[:-1]:
        floors.append(round(floors[-1] + h + SLAB, 4))
    for lay in layouts[1:]:  # upstairs: no front door
        kept = [d for d in lay.doors if d.kind != "front"]
        lay.doors[:] = [dataclasses.replace(d, id=i) for i, d in enumerate(kept)]
    flights = []
    for k in range(n_levels - 1):
        axis = SIDES[k]
        length = flight_length(floors[k + 1] - floors[k])
        placed = _place_flight(rng, layouts[k], layouts[k + 1], axis, length)
        if placed is None:
            return None
        s_b, s_t, ra, rb = placed
        f = Flight(k, axis, s_b, s_t, floors[k], floors[k + 1], floors[k + 1] + heights[k + 1])
        f.doors = (_add_door(layouts[k], ra, axis, s_b), _add_door(layouts[k + 1], rb, axis, s_t))
        flights.append(f)
    houses, graphs = [], []
    for lv, (lay, h) in enumerate(zip(layouts, heights)):
        # outdoor places (stages/world/outdoor.py) on the far walls, upstairs a balcony at most
        house = house_from_layout(rng, lay, height=h, outdoor=outdoor, level=lv, raised=raised)
        houses.append(house)
        graphs.append(build_graph(house, Renderer(house, nthreads=threads), rng, spacing, max_dist, beta))
    house = _compose(rng, houses, floors, flights)
    renderer = Renderer(house, nthreads=threads)
    graph = _compose_graph(rng, house, renderer, graphs, floors, flights, max_dist, beta)
    if graph is None:
        return None
    return house, renderer, graph


def _compose(rng, houses: list[House], floors: list[float], flights: list[Flight]) -> House:
    """The levels' houses stacked into one, with the stair halls."""
    bank = MaterialBank()
    rooms, doors, objects, lights, soups, room_level = [], [], [], [], [], []
    room_off, door_off, obj_off, mat_maps = [], [], [], []
    for lv, h in enumerate(houses):
        # each level's surfaces keep their own materials; the objects share the ground floor's
        # (one furniture palette per house, and the instructions name an object's colour by it)
        remap = []
        for m in h.bank.materials:
            if lv > 0 and m.name.startswith("obj-") and m.name in bank._by_name:
                remap.append(bank.index(m.name))
            else:
                remap.append(bank.add(m if lv == 0 else dataclasses.replace(m, name=f"L{lv}-{m.name}")))
        mat_maps.append(np.array(remap, np.int32))
        room_off.append(len(rooms))
        door_off.append(len(doors))
        obj_off.append(obj_off[-1] + max((o.id for o in houses[lv - 1].objects), default=0) if lv else 0)
        rooms += [dataclasses.replace(r, id=r.id + room_off[lv]) for r in h.rooms]
        room_level += [lv] * len(h.rooms)
    n_level_rooms = len(rooms)
    hall_ids = [n_level_rooms + k for k in range(len(flights))]
    stair_door = {}
    for k, f in enumerate(flights):
        stair_door[(f.lower, f.doors[0])] = hall_ids[k]
        stair_door[(f.lower + 1, f.doors[1])] = hall_ids[k]
    for lv, h in enumerate(houses):
        ro, dz = room_off[lv], floors[lv]
        for d in h.doors:
            other = stair_door.get((lv, d.id), d.rooms[1] + ro if d.rooms[1] >= 0 else -1)
            doors.append(dataclasses.replace(d, id=d.id + door_off[lv], rooms=(d.rooms[0] + ro, other)))
        for o in h.objects:
            shift = np.array([0.0, 0.0, dz])
            objects.append(dataclasses.replace(o, id=o.id + obj_off[lv], room=o.room + ro, z=o.z + dz, lo=o.lo + shift, hi=o.hi + shift))
        lit = h.lights.copy()
        lit[..., 2] += dz
        lights.append(lit)
        s = h.soup
        inst = np.where(s.inst > 0, s.inst.astype(np.int64) + obj_off[lv], 0)
        if inst.max(initial=0) > 65535:
            raise ValueError("more than 65535 object instances in one house")
        soups.append(Soup(s.tris + np.array([0, 0, dz], np.float32), s.uvs, mat_maps[lv][s.material], s.sem,
                          inst.astype(np.uint16), (s.room.astype(np.int64) + ro).astype(np.int16)))
    builder = SoupBuilder(bank)
    hall_mats = {}
    for k, f in enumerate(flights):
        rooms.append(_hall_room(hall_ids[k], f))
        room_level.append(f.lower)
        lights.append(_hall_lights(f, floors, [h.height for h in houses])[None])
        hall_mats[hall_ids[k]] = _hall_geometry(rng, builder, bank, f, hall_ids[k], k)
    if builder.chunks:
        soups.append(builder.build())
    soup = Soup(*(np.concatenate([getattr(s, name) for s in soups]) for name in ("tris", "uvs", "material", "sem", "inst", "room")))
    width = max(h.layout.width for h in houses)
    depth = max(h.layout.depth for h in houses)
    room_mats = {}
    for lv, h in enumerate(houses):
        for r, mats in h.room_materials.items():
            room_mats[r + room_off[lv]] = {key: int(mat_maps[lv][m]) for key, m in mats.items()}
    room_mats.update(hall_mats)  # a hall's wall, floor and ceiling, as any room's (the dreamer's truth swaps)
    return House(Layout(width, depth, rooms, doors), houses[0].height, objects, bank, room_mats,
                 np.concatenate(lights).astype(np.float32), soup, room_level=room_level, level_floor=list(floors))


def _hall_room(room_id: int, f: Flight) -> Room:
    s0, s1 = f.span
    x0, y0 = _xy(f.axis, s0, -HALL_W)
    x1, y1 = _xy(f.axis, s1, 0.0)
    return Room(room_id, "stairs", round(min(x0, x1), 4), round(min(y0, y1), 4), round(max(x0, x1), 4), round(max(y0, y1), 4))


def _hall_lights(f: Flight, floors, heights) -> np.ndarray:
    out = np.zeros((3, 4), np.float32)
    mid = (f.s_bottom + f.s_top) / 2
    for k, (s, z) in enumerate(((f.s_bottom, f.floor_lo + heights[f.lower] - 0.15), (mid, f.top - 0.15), (f.s_top, f.top - 0.15))):
        out[k] = (*_xy(f.axis, s, -HALL_W / 2), z, 0.95)
    return out


def flight_graph(f: Flight) -> twin.TwinGraph:
    """The flight as the twins' stairs take it: one edge between its two landing cameras."""
    a = (*_xy(f.axis, f.s_bottom, -HALL_W / 2), f.floor_lo + CAMERA_HEIGHT)
    b = (*_xy(f.axis, f.s_top, -HALL_W / 2), f.floor_hi + CAMERA_HEIGHT)
    return twin.TwinGraph(["foot", "head"], np.array([a, b], float), np.full(2, CAMERA_HEIGHT), np.array([[0, 1]]))


def stair_stops(f: Flight) -> np.ndarray:
    """(STAIR_STOPS, 3) cameras on the flight's treads, each ``CAMERA_HEIGHT`` above its tread's top
    (the treads of ``twin.stair_meshes``: n steps evenly between t0 and t1 of the edge)."""
    g = flight_graph(f)
    lo, hi, t0, t1 = twin.stair_ramp(g, 0, 1)
    rise = f.floor_hi - f.floor_lo
    n = max(1, int(round(rise / twin.STEP_RISE)))
    a, b = g.cameras[lo, :2], g.cameras[hi, :2]
    out = []
    for m in range(1, STAIR_STOPS + 1):
        k = min(n - 1, max(0, int(round(n * m / (STAIR_STOPS + 1))) - 1))
        t = t0 + (k + 0.5) * (t1 - t0) / n
        out.append((*(a + t * (b - a)), f.floor_lo + (k + 1) * rise / n + CAMERA_HEIGHT))
    return np.array(out)


def _box(builder: SoupBuilder, axis: str, s0, s1, n0, n1, z0, z1, mat: int, sem: str, room: int) -> None:
    if s1 - s0 < EPS or n1 - n0 < EPS or z1 - z0 < EPS:
        return
    (x0, y0), (x1, y1) = _xy(axis, s0, n0), _xy(axis, s1, n1)
    builder.add(shapes.box((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2, abs(x1 - x0), abs(y1 - y0), z1 - z0),
                mat, MPCAT40_INDEX[sem], 0, room, SURFACE_EDGE)


def _hall_geometry(rng, builder: SoupBuilder, bank: MaterialBank, f: Flight, room: int, k: int) -> dict[str, int]:
    """The hall's floor, ceiling, walls (doorways at the flight's two ends), the top landing, and
    the flight's treads and railings (``twin.stair_meshes``); returns the hall's room materials
    ({"wall", "floor", "ceiling"}: material index, as ``House.room_materials``)."""
    wall = bank.add(surface_material(rng, f"hall{k}-wall", "paint", "wall"))
    floor = bank.add(surface_material(rng, f"hall{k}-floor", "planks", "floor"))
    ceiling = bank.add(surface_material(rng, f"hall{k}-ceiling", "paint", "ceiling"))
    tread = bank.add(surface_material(rng, "stairs", "planks", "floor"))
    rail = bank.add(surface_material(rng, "railing", "paint", "wall"))
    ax, t = f.axis, WALL_T
    s0, s1 = f.span
    zf, zt = f.floor_lo, f.top
    _box(builder, ax, s0, s1, -HALL_W, 0.0, zf - 0.02, zf, floor, "floor", room)
    _box(builder, ax, s0, s1, -HALL_W, 0.0, zt, zt + 0.02, ceiling, "ceiling", room)
    _box(builder, ax, s0 - t, s1 + t, -HALL_W - t, -HALL_W, zf - 0.02, zt + 0.02, wall, "wall", room)
    _box(builder, ax, s0 - t, s0, -HALL_W, 0.0, zf - 0.02, zt + 0.02, wall, "wall", room)
    _box(builder, ax, s1, s1 + t, -HALL_W, 0.0, zf - 0.02, zt + 0.02, wall, "wall", room)
    # the wall against the house, less the two doorways
    holes = [(f.s_bottom - DOOR_W / 2, f.s_bottom + DOOR_W / 2, zf, zf + DOOR_H),
             (f.s_top - DOOR_W / 2, f.s_top + DOOR_W / 2, f.floor_hi, f.floor_hi + DOOR_H)]
    cuts = sorted({s0, s1, *(h[0] for h in holes), *(h[1] for h in holes)})
    for a, b in zip(cuts[:-1], cuts[1:]):
        z = [zf - 0.02]
        for h0, h1, hz0, hz1 in sorted(holes, key=lambda h: h[2]):
            if h0 <= a + EPS and b <= h1 + EPS:
                z += [hz0, hz1]
        z.append(zt + 0.02)
        for za, zb in zip(z[::2], z[1::2]):
            _box(builder, ax, a, b, -t, 0.0, za, zb, wall, "wall", room)
    # the top landing, from the last tread to the hall's end
    sign = 1.0 if f.s_top > f.s_bottom else -1.0
    edge = f.s_top - sign * 0.3
    end = s1 if sign > 0 else s0
    _box(builder, ax, min(edge, end), max(edge, end), -HALL_W, 0.0, f.floor_hi - twin.TREAD, f.floor_hi, floor, "floor", room)
    steps, rails = twin.stair_meshes(flight_graph(f), 0)
    for m in steps:
        builder.add(m, tread, MPCAT40_INDEX["stairs"], 0, room)
    for m in rails:
        builder.add(m, rail, MPCAT40_INDEX["railing"], 0, room)
    return {"wall": wall, "floor": floor, "ceiling": ceiling}


# ---------------------------------------------------------------- the stacked graph


def clear_lines(renderer: Renderer, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K,) bool: the straight line from a[k] to b[k] meets no triangle."""
    d = b - a
    length = np.linalg.norm(d, axis=1)
    rays = np.c_[a, d / np.maximum(length, 1e-9)[:, None]].astype(np.float32)
    t = renderer.scene.cast_rays(o3d.core.Tensor(rays), nthreads=renderer.nthreads)["t_hit"].numpy()
    return t >= length - 1e-3


def visibility(renderer: Renderer, pos: np.ndarray, max_dist: float) -> np.ndarray:
    """(N, N) bool: cameras within ``max_dist`` with a clear line between them (any levels)."""
    return pairs_where(pos, max_dist, lambda a, b: clear_lines(renderer, a, b), dims=3)


def _compose_graph(rng, house: House, renderer: Renderer, graphs: list[NavGraph], floors, flights, max_dist, beta):
    """The levels' graphs stacked (room and door ids as in the stacked house), each flight a chain of
    landing, tread and landing viewpoints, the landings joined to their levels; None when the
    result is not connected."""
    room_off = [house.room_level.index(lv) for lv in range(len(graphs))]  # the levels' rooms come first, in order
    door_off = np.cumsum([0] + [sum(1 for d in house.doors if house.room_level[d.rooms[0]] == lv) for lv in range(len(graphs))])
    pos, ids, rooms, doorways, level = [], [], [], [], []
    for lv, g in enumerate(graphs):
        pos.append(g.positions + np.array([0.0, 0.0, floors[lv]]))
        ids += g.ids
        rooms += [r + room_off[lv] for r in g.rooms]
        doorways += [int(d + door_off[lv]) if d >= 0 else -1 for d in g.doorways]
        level += [lv] * len(g.ids)
    n_level = len(ids)
    chains = []
    for f in flights:
        g = flight_graph(f)
        stops = np.array([g.cameras[0], *stair_stops(f), g.cameras[1]])
        start = n_level + sum(len(c) for c in chains)
        chains.append(list(range(start, start + len(stops))))
        pos.append(stops)
    pos = np.concatenate(pos)
    n = len(pos)
    adj = np.zeros((n, n), bool)
    k = 0
    for g in graphs:
        m = len(g.ids)
        adj[k:k + m, k:k + m] = g.adjacency
        k += m
    level = np.array(level)
    for f, chain in zip(flights, chains):
        for a, b in zip(chain[:-1], chain[1:]):
            adj[a, b] = adj[b, a] = True
        # each landing to its level's viewpoints in clear sight at knee, hip and eye height
        for end, lv in ((chain[0], f.lower), (chain[-1], f.lower + 1)):
            cand = np.flatnonzero((level == lv) & (np.linalg.norm(pos[:n_level] - pos[end], axis=1) <= max_dist))
            ok = np.ones(len(cand), bool)
            for h in CLEAR_HEIGHTS:
                drop = np.array([0.0, 0.0, CAMERA_HEIGHT - h])
                ok &= clear_lines(renderer, np.repeat((pos[end] - drop)[None], len(cand), 0), pos[cand] - drop)
            adj[end, cand[ok]] = adj[cand[ok], end] = True
    adj = prune(adj, pos, beta)
    for chain in chains:
        for a, b in zip(chain[:-SKIP], chain[SKIP:]):
            adj[a, b] = adj[b, a] = True
    n_comp, _ = connected_components(csr_matrix(adj), directed=False)
    if n_comp != 1:
        return None
    halls = [r.id for r in house.rooms if r.type == "stairs"]
    for hall, chain in zip(halls, chains):
        rooms += [hall] * len(chain)
        doorways += [-1] * len(chain)
        ids += [rng.bytes(16).hex() for _ in chain]
    return NavGraph(ids, pos, rooms, doorways, adj)
