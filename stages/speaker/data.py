"""What the speaker sees of a trajectory: per step, all 36 views, the one walked along, its angles.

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
from dataclasses import dataclass, fields

import numpy as np
import torch
import torch.nn.functional as F

from schemas.views import N_VIEWS, angle_feature, view_elevation, view_heading, view_index
from stages.speaker.model import ANGLE_DIM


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
    return int(view_index(math.atan2(dx, dy), math.atan2(dz, math.hypot(dx, dy))))


def trajectory_view_indices(positions, path: Sequence[str], heading: float) -> np.ndarray:
    """[len(path)] int64: per step the view towards the next viewpoint; at the goal, level ahead."""
    pos = _positions(positions)
    views = [view_towards(pos[a], pos[b]) for a, b in zip(path[:-1], path[1:])]
    last_heading = heading if not views else float(view_heading(views[-1]))
    views.append(int(view_index(last_heading)))  # level, ahead
    return np.asarray(views, dtype=np.int64)


def trajectory_angle_features(view_ix: Sequence[int], heading: float) -> np.ndarray:
    """[T, 4] float32 (sin h, cos h, sin e, cos e) of each view relative to the agent's heading."""
    view_ix = np.asarray(view_ix, dtype=np.int64)
    arrive = np.concatenate([[heading], view_heading(view_ix[:-1])]) if len(view_ix) else np.zeros(0)
    rel_h = view_heading(view_ix) - arrive
    feats = angle_feature(rel_h, view_elevation(view_ix))
    assert feats.shape[-1] == ANGLE_DIM
    return feats


def trajectory_inputs(positions, path: Sequence[str], heading: float) -> tuple[np.ndarray, np.ndarray]:
    """(view indices [T], angle features [T, 4]) of one trajectory: what the speaker reads."""
    ix = trajectory_view_indices(positions, path, heading)
    return ix, trajectory_angle_features(ix, heading)


def positions_of(root, scan: str) -> dict[str, tuple[float, float, float]]:
    """Viewpoint positions of a house, from its connectivity file."""
    from schemas.layout import Dataset

    return {e.image_id: e.position for e in Dataset(root).connectivity(scan)}


@dataclass
class TrajectoryFeatures:
    """Speaker inputs of trajectories, with each viewpoint's 36 view features stored once.

    ``views`` [V,36,D] float32 are the CLIP features of every view of the viewpoints the
    trajectories visit; ``vp`` [N,T] indexes them per step, ``view_ix`` [N,T] is the view
    walked along, ``angles`` [N,T,4] its angle features and ``steps`` [N] the real lengths
    (steps past them are padding).
    """

    views: torch.Tensor
    vp: torch.Tensor
    view_ix: torch.Tensor
    angles: torch.Tensor
    steps: torch.Tensor

    def __len__(self) -> int:
        return len(self.steps)

    def batch(self, rows, device=None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(pano features [b,T,36,D], view indices, angles, steps) of ``rows`` (a slice or ids)."""
        vp = self.vp[rows]
        out = (self.views[vp], self.view_ix[rows], self.angles[rows], self.steps[rows])
        return tuple(x.to(device) for x in out) if device is not None else out

    def to(self, device) -> "TrajectoryFeatures":
        return TrajectoryFeatures(*(getattr(self, f.name).to(device) for f in fields(self)))

    @staticmethod
    def concat(parts: Sequence["TrajectoryFeatures"]) -> "TrajectoryFeatures":
        """One set of several houses' trajectories (viewpoint ids offset, steps padded)."""
        width = max(p.vp.shape[1] for p in parts)

        def pad(x):
            return F.pad(x, (0, 0) * (x.dim() - 2) + (0, width - x.shape[1]))

        offsets = np.cumsum([0] + [len(p.views) for p in parts[:-1]])
        return TrajectoryFeatures(
            views=torch.cat([p.views for p in parts]),
            vp=torch.cat([pad(p.vp + int(o)) for p, o in zip(parts, offsets)]),
            view_ix=torch.cat([pad(p.view_ix) for p in parts]),
            angles=torch.cat([pad(p.angles) for p in parts]),
            steps=torch.cat([p.steps for p in parts]))


def house_trajectory_features(clip, root, scan: str, episodes: Sequence[tuple[Sequence[str], float]],
                              device="cpu") -> TrajectoryFeatures:
    """Speaker inputs of trajectories (path, heading) in one house, padded to the longest.

    The speaker attends over the whole panorama at each step, so it reads all 36 views of every
    viewpoint the trajectories visit, once each. ``clip`` encodes them; None reads them from the
    features stage's shard of the house (``features/clip/<scan>.npy``, the same encoder's
    vectors): the stages after ``features`` (caption, filter, validate) never encode a view again.
    """
    from schemas.errors import DataError
    from schemas.layout import Dataset

    pos = positions_of(root, scan)
    for n, (path, _) in enumerate(episodes):
        missing = [vp for vp in path if vp not in pos]
        if missing:
            raise DataError(Dataset(root).connectivity_path(scan), n, "path",
                            f"viewpoint {missing[0]!r} of trajectory {n} is not in the house")
    inputs = [trajectory_inputs(pos, path, heading) for path, heading in episodes]
    visited = sorted({vp for path, _ in episodes for vp in path})
    index = {vp: i for i, vp in enumerate(visited)}
    if clip is None:
        from stages.features.stage import stored_views

        views = stored_views(root, scan, visited)
    else:
        views = _encoded_views(clip, root, scan, visited, device)
    steps = max((len(p) for p, _ in episodes), default=0)
    vp_ix = np.zeros((len(episodes), steps), dtype=np.int64)
    view_ix = np.zeros((len(episodes), steps), dtype=np.int64)
    angles = np.zeros((len(episodes), steps, ANGLE_DIM), dtype=np.float32)
    lengths = np.zeros(len(episodes), dtype=np.int64)
    for n, ((path, _), (ix, ang)) in enumerate(zip(episodes, inputs)):
        lengths[n] = len(path)
        vp_ix[n, : len(path)] = [index[vp] for vp in path]
        view_ix[n, : len(path)] = ix
        angles[n, : len(path)] = ang
    return TrajectoryFeatures(*(torch.from_numpy(x) for x in (views, vp_ix, view_ix, angles, lengths)))


def _encoded_views(clip, root, scan: str, vps: list[str], device) -> np.ndarray:
    """[len(vps), 36, D] float32 CLIP features of every view of ``vps``."""
    from stages.clip.data import encode_views

    feats = encode_views(clip, root, scan, {vp: set(range(N_VIEWS)) for vp in vps}, device)
    dim = next(iter(feats.values())).shape[0] if feats else 0
    views = np.zeros((len(vps), N_VIEWS, dim), dtype=np.float32)
    index = {vp: i for i, vp in enumerate(vps)}
    for (vp, k), f in feats.items():
        views[index[vp], k] = f
    return views
