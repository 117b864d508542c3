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
    "laundry room": "#e8b5c8", "entryway": "#f0e68c", "closet": "#c9b79c",
}


def write_previews(root: Path, out: Path, panoramas: int = 3) -> list[Path]:
    """One PNG per house under ``root`` (a dataset written by the world stage) into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    root, out = Path(root), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    data = Dataset(root)
    for scan in data.houses():
        house = data.house(scan)
        conn = data.connectivity(scan)
        fig = plt.figure(figsize=(14, 6 + 1.8 * panoramas), dpi=90)
        grid = fig.add_gridspec(2 + panoramas, 2, height_ratios=[3, 3] + [1.4] * panoramas)
        ax = fig.add_subplot(grid[:2, :])
        for r in house.rooms:
            x0, y0, x1, y1 = r.bbox
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=ROOM_COLOURS.get(r.type, "#eeeeee"), edgecolor="#333333", lw=2))
            ax.text((x0 + x1) / 2, y1 - 0.25, f"{r.id}: {r.type}", ha="center", va="top", fontsize=9, weight="bold")
        for d in house.doors:
            ax.plot(*d.center, marker="s", color="#8b4513" if d.kind == "front" else "white", mec="#333333", ms=6)
        for o in house.objects:
            if o.center[2] - o.size[2] / 2 > 1.2 or o.category in ("door", "window", "curtain"):
                continue  # wall- and ceiling-mounted things would hide the floor plan
            colour = MPCAT40[o.mpcat40_index][1]
            ax.add_patch(Rectangle((o.center[0] - o.size[0] / 2, o.center[1] - o.size[1] / 2), o.size[0], o.size[1],
                                   facecolor=colour, edgecolor="#555555", lw=0.5, alpha=0.85))
            if o.size[0] * o.size[1] > 0.5:
                ax.text(o.center[0], o.center[1], o.category.replace("_", " "), fontsize=6, ha="center", va="center")
        pos = np.array([e.pose[3::4][:3] for e in conn])
        for i, e in enumerate(conn):
            for j, u in enumerate(e.unobstructed):
                if u and j > i:
                    ax.plot(pos[[i, j], 0], pos[[i, j], 1], color="#cc2222", lw=0.8, alpha=0.8)
        ax.scatter(pos[:, 0], pos[:, 1], s=14, color="#cc2222", zorder=3)
        xmax = max(r.bbox[2] for r in house.rooms)
        ymax = max(r.bbox[3] for r in house.rooms)
        ax.set_xlim(-0.3, xmax + 0.3)
        ax.set_ylim(-0.3, ymax + 0.3)
        ax.set_aspect("equal")
        n_edges = sum(sum(e.unobstructed) for e in conn) // 2
        ax.set_title(f"{house.scan} ({house.split}): {len(house.rooms)} rooms, {len(house.objects)} objects, "
                     f"{len(conn)} viewpoints, {n_edges} edges  (x right, y up = heading 0)")
        picks = _spread(house, panoramas)
        for k, i in enumerate(picks):
            vp = house.viewpoints[i]
            img = cv2.imread(str(data.pano_path(house.scan, vp.id)))[:, :, ::-1]
            a = fig.add_subplot(grid[2 + k, :])
            a.imshow(img, aspect="auto")
            a.set_axis_off()
            a.set_title(f"viewpoint {vp.id[:8]} in room {vp.room} ({house.rooms[vp.room].type}), centre = heading 0", fontsize=8)
            ax.annotate(str(k + 1), vp.position[:2], fontsize=10, color="black", weight="bold", xytext=(3, 3), textcoords="offset points")
        fig.tight_layout()
        path = out / f"{house.scan}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written


def _spread(house: HouseFile, k: int) -> list[int]:
    """Viewpoints in as many different rooms as possible, first viewpoint of each."""
    picks, seen = [], set()
    for i, vp in enumerate(house.viewpoints):
        if vp.doorway < 0 and vp.room not in seen:
            picks.append(i)
            seen.add(vp.room)
    return picks[:k]
