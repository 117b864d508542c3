"""What the speaker sees of a trajectory: per step, one of the 36 views and its relative angles.

Conventions (docs/design.md): heading 0 along world +y, clockwise from above, ``atan2(dx, dy)``;
elevation positive up; view ``ix = 12*e + h`` looks at heading ``h*30°`` and elevation
``(e-1)*30°`` in the world frame.

The agent acts as the R2R teacher does: at each viewpoint it turns to the discrete view that
best sees the next viewpoint and steps there, so it arrives facing that view's heading. The
start heading is the episode's ``heading``. At the goal it looks level, straight ahead. The
angle features of a step are (sin, cos) of the chosen view's heading relative to the agent's
heading on arriving at that viewpoint, and of the view's elevation.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from stages.speaker.model import ANGLE_DIM

STEP = math.radians(30)


def view_heading(ix: np.ndarray | int) -> np.ndarray:
    return (np.asarray(ix) % 12) * STEP


def view_elevation(ix: np.ndarray | int) -> np.ndarray:
    return (np.asarray(ix) // 12 - 1) * STEP


def _positions(where) -> Mapping[str, Sequence[float]]:
    """A viewpoint -> (x, y, z) mapping, from a mapping or a graph that has ``positions``."""
    if isinstance(where, Mapping):
        return where
    pos = getattr(where, "positions", None)
    if pos is None:
        raise TypeError("expected a mapping viewpoint -> (x, y, z) or a graph with .positions")
    if isinstance(pos, Mapping):
        return pos
    # A graph whose positions are an array in node order, with its node ids alongside.
    ids = getattr(where, "ids", None) or getattr(where, "nodes")
    return {vp: pos[i] for i, vp in enumerate(ids)}


def view_towards(src: Sequence[float], dst: Sequence[float]) -> int:
    """The discrete view index (0..35) of ``src``'s panorama that best sees ``dst``."""
    dx, dy, dz = (float(b) - float(a) for a, b in zip(src, dst))
    heading = math.atan2(dx, dy) % (2 * math.pi)
    elevation = math.atan2(dz, math.hypot(dx, dy))
    h = int(round(heading / STEP)) % 12
    e = min(2, max(0, int(round(elevation / STEP)) + 1))
    return 12 * e + h


def trajectory_view_indices(positions, path: Sequence[str], heading: float) -> np.ndarray:
    """[len(path)] int64: per step the view towards the next viewpoint; at the goal, level ahead."""
    pos = _positions(positions)
    views = [view_towards(pos[a], pos[b]) for a, b in zip(path[:-1], path[1:])]
    last_heading = heading if not views else float(view_heading(views[-1]))
    views.append(12 + int(round((last_heading % (2 * math.pi)) / STEP)) % 12)
    return np.asarray(views, dtype=np.int64)


def trajectory_angle_features(view_ix: Sequence[int], heading: float) -> np.ndarray:
    """[T, 4] float32 (sin h, cos h, sin e, cos e) of each view relative to the agent's heading."""
    view_ix = np.asarray(view_ix, dtype=np.int64)
    arrive = np.concatenate([[heading], view_heading(view_ix[:-1])]) if len(view_ix) else np.zeros(0)
    rel_h = view_heading(view_ix) - arrive
    elev = view_elevation(view_ix)
    feats = np.stack([np.sin(rel_h), np.cos(rel_h), np.sin(elev), np.cos(elev)], axis=-1)
    assert feats.shape[-1] == ANGLE_DIM
    return feats.astype(np.float32)


def trajectory_inputs(positions, path: Sequence[str], heading: float) -> tuple[np.ndarray, np.ndarray]:
    """(view indices [T], angle features [T, 4]) of one trajectory: what the speaker reads."""
    ix = trajectory_view_indices(positions, path, heading)
    return ix, trajectory_angle_features(ix, heading)


def positions_of(root, scan: str) -> dict[str, tuple[float, float, float]]:
    """Viewpoint positions of a house, from its connectivity file."""
    from schemas.layout import Dataset

    return {e.image_id: e.position for e in Dataset(root).connectivity(scan)}


def house_trajectory_features(clip, root, scan: str, episodes: Sequence[tuple[Sequence[str], float]],
                              device="cpu") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Speaker inputs of trajectories (path, heading) in one house, padded to the longest.

    Returns view features [N,T,D] float32, angle features [N,T,4] float32 and lengths [N].
    """
    from schemas.errors import DataError
    from schemas.layout import Dataset
    from stages.clip.data import encode_views

    pos = positions_of(root, scan)
    for n, (path, _) in enumerate(episodes):
        missing = [vp for vp in path if vp not in pos]
        if missing:
            raise DataError(Dataset(root).connectivity_path(scan), n, "path",
                            f"viewpoint {missing[0]!r} of trajectory {n} is not in the house")
    inputs = [trajectory_inputs(pos, path, heading) for path, heading in episodes]
    wanted: dict[str, set[int]] = {}
    for (path, _), (ix, _) in zip(episodes, inputs):
        for vp, k in zip(path, ix):
            wanted.setdefault(vp, set()).add(int(k))
    feats = encode_views(clip, root, scan, wanted, device)
    dim = next(iter(feats.values())).shape[0] if feats else 0
    steps = max((len(p) for p, _ in episodes), default=0)
    out_f = np.zeros((len(episodes), steps, dim), dtype=np.float32)
    out_a = np.zeros((len(episodes), steps, ANGLE_DIM), dtype=np.float32)
    lengths = np.zeros(len(episodes), dtype=np.int64)
    for n, ((path, _), (ix, ang)) in enumerate(zip(episodes, inputs)):
        lengths[n] = len(path)
        out_a[n, : len(path)] = ang
        for t, (vp, k) in enumerate(zip(path, ix)):
            out_f[n, t] = feats[(vp, int(k))]
    return out_f, out_a, lengths
