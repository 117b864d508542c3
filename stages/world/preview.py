"""Contact sheets: a house's floor plan from above with its graph, and a few of its panoramas."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from schemas.house import HouseFile
from schemas.layout import Dataset
from stages.world.catalog import MPCAT40

ROOM_COLOURS = {
    "living room": "#f4c27a", "family room": "#f2d59b", "kitchen": "#9fd4a8", "dining room": "#c7e59a",
    "bedroom": "#a9c4ec", "bathroom": "#9ee0e6", "hallway": "#dddddd", "office": "#d4b5e8",
    "laundry room": "#e8b5c8", "entryway": "#f0e68c", "closet": "#c9b79c", "stairs": "#bbbbbb",
    "library": "#c9a37a", "lounge": "#f7b58a", "rec room": "#f29b9b", "half bath": "#b8e8ec", "utility room": "#b5b5a0",
    "tv room": "#e9c6a0", "gym": "#b0d0b0", "bar": "#d9a0c0", "spa": "#a0e0d0",
    "porch": "#e0d0b0", "patio": "#d8c8a8", "balcony": "#d0d8e0", "garage": "#a8a8a8", "yard": "#b8e0a0",
}


def write_previews(root: Path, out: Path, panoramas: int = 3) -> list[Path]:
    """One PNG per house under ``root`` (a dataset written by the world stage) into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    root, out = Path(root), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    data = Dataset(root)
    for scan in data.houses():
        house = data.house(scan)
        conn = data.connectivity(scan)
        levels = sorted({r.level for r in house.rooms if r.level is not None}) or [None]
        storeys = [lv for lv in levels if lv is None or any(r.level == lv and r.type != "stairs" for r in house.rooms)]
        fig = plt.figure(figsize=(14 * max(1, min(len(storeys), 3)) / 1.5 if len(storeys) > 1 else 14, 6 + 1.8 * panoramas), dpi=90)
        grid = fig.add_gridspec(2 + panoramas, len(storeys), height_ratios=[3, 3] + [1.4] * panoramas)
        pos = np.array([e.pose[3::4][:3] for e in conn])
        floor = pos[:, 2] - np.array([e.height for e in conn])
        room_of = {vp.id: vp.room for vp in house.viewpoints}
        level_of_room = {r.id: r.level for r in house.rooms}
        for k, lv in enumerate(storeys):
            ax = fig.add_subplot(grid[:2, k])
            _plan(ax, house, conn, pos, floor, lv, room_of, level_of_room, Polygon)
        picks = _spread(house, panoramas, conn)
        episodes = data.episodes("source") if data.source_r2r_path.is_file() else []
        for k, i in enumerate(picks):
            vp = house.viewpoints[i]
            img = cv2.imread(str(data.pano_path(house.scan, vp.id)))[:, :, ::-1]
            a = fig.add_subplot(grid[2 + k, :])
            a.imshow(img, aspect="auto")
            a.set_axis_off()
            said = next((ep.instructions[0] for ep in episodes if ep.scan == scan and ep.path[0] == vp.id), "")
            said = said or next((ep.instructions[0] for ep in episodes if ep.scan == scan and vp.id in ep.path), "")
            a.set_title(f"viewpoint {vp.id[:8]} in room {vp.room} ({house.rooms[vp.room].type}), centre = heading 0"
                        + (f"\nR2R: \"{said[:160]}\"" if said else ""), fontsize=8)
        fig.tight_layout()
        path = out / f"{house.scan}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written


def _plan(ax, house: HouseFile, conn, pos, floor, lv, room_of, level_of_room, Polygon) -> None:
    """One level's plan: rooms (their outlines), floor objects, the graph; edges that climb in red."""
    rooms = [r for r in house.rooms if lv is None or r.level == lv]
    ids = {r.id for r in rooms}
    for r in rooms:
        ax.add_patch(Polygon(r.polygon, closed=True, facecolor=ROOM_COLOURS.get(r.type, "#eeeeee"), edgecolor="#333333", lw=1.5))
        cx, cy = np.mean(np.array(r.polygon), axis=0)
        up = (r.floor or 0.0) - (_level_floor(house, lv) if lv is not None else 0.0)
        raised = f" (+{up:.2f} m)" if r.type != "stairs" and up > 0.2 else ""  # a raised room, a few steps up
        ax.text(cx, cy, f"{r.id}: {r.type}{raised}", ha="center", va="center", fontsize=7, weight="bold")
    for d in house.doors:
        if lv is None or set(d.rooms) & ids:
            ax.plot(*d.center, marker="s", color="#8b4513" if d.kind == "front" else "white", mec="#333333", ms=4)
    for o in house.objects:
        if o.room not in ids or o.center[2] - o.size[2] / 2 - (min(floor) if lv is None else 0) > 1.2 + (0 if lv is None else
                                                                                                   _room_floor(house, o.room)):
            continue  # wall- and ceiling-mounted things would hide the floor plan
        colour = MPCAT40[o.mpcat40_index][1]
        ax.add_patch(Polygon([(o.center[0] - o.size[0] / 2, o.center[1] - o.size[1] / 2), (o.center[0] + o.size[0] / 2, o.center[1] - o.size[1] / 2),
                              (o.center[0] + o.size[0] / 2, o.center[1] + o.size[1] / 2), (o.center[0] - o.size[0] / 2, o.center[1] + o.size[1] / 2)],
                             closed=True, facecolor=colour, edgecolor="#555555", lw=0.5, alpha=0.85))
        if o.size[0] * o.size[1] > 0.5:
            ax.text(o.center[0], o.center[1], o.category.replace("_", " "), fontsize=5, ha="center", va="center")
    on = np.array([lv is None or level_of_room.get(room_of.get(e.image_id)) == lv for e in conn])
    for i, e in enumerate(conn):
        for j, u in enumerate(e.unobstructed):
            if u and j > i and (on[i] or on[j]):
                climb = abs(floor[i] - floor[j]) >= 0.5
                ax.plot(pos[[i, j], 0], pos[[i, j], 1], color="#dd0000" if climb else "#3355cc", lw=2.2 if climb else 0.8, alpha=0.85)
    ax.scatter(pos[on, 0], pos[on, 1], s=10, color="#3355cc", zorder=3)
    pts = np.concatenate([np.array(r.polygon) for r in rooms]) if rooms else pos[:, :2]
    ax.set_xlim(pts[:, 0].min() - 0.3, pts[:, 0].max() + 0.3)
    ax.set_ylim(pts[:, 1].min() - 0.3, pts[:, 1].max() + 0.3)
    ax.set_aspect("equal")
    title = f"{house.scan} ({house.split}): {len(house.rooms)} rooms, {len(house.objects)} objects, {len(conn)} viewpoints"
    ax.set_title(title if lv is None else f"{house.scan} level {lv} (floor {_level_floor(house, lv):.2f} m): {len(rooms)} rooms; "
                 "red: edges climbing 0.5 m or more", fontsize=9)


def _room_floor(house: HouseFile, room: int) -> float:
    r = house.rooms[room]
    return r.floor if r.floor is not None else 0.0


def _level_floor(house: HouseFile, lv: int) -> float:
    return float(np.median([r.floor for r in house.rooms if r.level == lv and r.floor is not None] or [0.0]))


def _spread(house: HouseFile, k: int, conn=None) -> list[int]:
    """Viewpoints at the foot of a staircase first (twins), then in as many different rooms as
    possible, first viewpoint of each."""
    picks, seen = [], set()
    if conn is not None and any(r.level is not None for r in house.rooms):
        floor = {e.image_id: e.pose[11] - e.height for e in conn}
        ids = [e.image_id for e in conn]
        for i, e in enumerate(conn):
            if len(picks) >= max(1, k - 1):
                break
            if any(u and floor[ids[j]] - floor[e.image_id] >= 1.0 for j, u in enumerate(e.unobstructed)):
                picks.append(i)
                seen.add(house.viewpoints[i].room)
    for i, vp in enumerate(house.viewpoints):
        if vp.doorway < 0 and vp.room not in seen and i not in picks:
            picks.append(i)
            seen.add(vp.room)
    return picks[:k]
