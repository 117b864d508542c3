"""The 36 discrete views of a viewpoint (docs/design.md), in one place.

View ``ix = 12 * e + h`` (h = 0..11, e = 0..2) looks at world heading ``h * 30 deg`` and
elevation ``(e - 1) * 30 deg``: views 0-11 look down, 12-23 level, 24-35 up. Headings are
world headings, ``atan2(dx, dy)``: 0 along +y, growing clockwise seen from above.

Two forms of a view's heading exist, and they differ in the last bit for h = 5, 7 and 10:
``VIEW_HEADING`` is ``np.radians(h * 30.0)`` (the candidate file and the MatterSim rule are
computed with it, so a neighbour exactly between two views falls into the same one as in
the file), ``view_heading(ix)`` is ``h * STEP`` (the speaker's features and the
environment's relative angles). Each caller keeps the form it was written with, so that
outputs stay bit for bit as they were. The elevations agree in both forms.

Numpy, plus torch where a caller works in torch; this module imports nothing from stages/.
"""
from __future__ import annotations

import math

import numpy as np

N_VIEWS = 36
HEADINGS = 12
"""Headings per elevation (and views per elevation row)."""
ELEVATIONS = 3
STEP = math.radians(30)
"""30 deg between neighbouring headings and elevations (== math.pi / 6, bit for bit)."""

VIEW_HEADING = np.radians((np.arange(N_VIEWS) % HEADINGS) * 30.0)
VIEW_ELEVATION = np.radians((np.arange(N_VIEWS) // HEADINGS - 1) * 30.0)
"""(36,) float64 heading and elevation of each view's centre, as ``np.radians(degrees)``."""


def view_heading(ix):
    """World heading of view(s) ``ix`` as ``(ix % 12) * STEP`` (see the module docstring)."""
    return (np.asarray(ix) % HEADINGS) * STEP


def view_elevation(ix):
    """Elevation of view(s) ``ix`` as ``(ix // 12 - 1) * STEP`` (equal to VIEW_ELEVATION)."""
    return (np.asarray(ix) // HEADINGS - 1) * STEP


def view_index(heading, elevation=0.0):
    """int64 index of the view nearest to (heading, elevation) in radians: heading rounded to
    a multiple of 30 deg after wrapping into [0, 2 pi) (half to even), elevation rounded and
    clamped to the three rows. With the default elevation: the level view of a heading."""
    h = np.rint(wrap_2pi(heading) / STEP).astype(np.int64) % HEADINGS
    e = np.clip(np.rint(np.asarray(elevation) / STEP).astype(np.int64) + 1, 0, ELEVATIONS - 1)
    return HEADINGS * e + h


def turn(view, dh, de):
    """The view(s) ``dh`` headings to the right (wrapping) and ``de`` elevations up (clamped)."""
    view = np.asarray(view)
    return HEADINGS * np.clip(view // HEADINGS + de, 0, ELEVATIONS - 1) + (view % HEADINGS + dh) % HEADINGS


def wrap(a):
    """Angles into [-pi, pi): ``(a + pi) % (2 pi) - pi``."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def wrap_2pi(a):
    """Angles into [0, 2 pi): ``a % (2 pi)``."""
    return np.asarray(a) % (2 * math.pi)


def angle_feature(heading, elevation, tile: int = 1) -> np.ndarray:
    """(..., 4 * tile) float32: (sin h, cos h, sin e, cos e), computed in float64, repeated
    ``tile`` times (EnvDrop's ``angle_feature`` with 128 = 4 x 32)."""
    h = np.asarray(heading, dtype=np.float64)
    e = np.asarray(elevation, dtype=np.float64)
    shape = np.broadcast_shapes(h.shape, e.shape)
    out = np.empty(shape + (tile, 4), dtype=np.float32)
    out[..., 0, 0], out[..., 0, 1] = np.sin(h), np.cos(h)
    out[..., 0, 2], out[..., 0, 3] = np.sin(e), np.cos(e)
    out[..., 1:, :] = out[..., :1, :]
    return out.reshape(shape + (4 * tile,))


def angle_feature_torch(heading, elevation, tile: int = 1):
    """Torch form of ``angle_feature`` in the inputs' dtype (broadcast together), on their device."""
    import torch  # only torch callers pay for it

    heading, elevation = torch.broadcast_tensors(heading, elevation)
    out = torch.stack([torch.sin(heading), torch.cos(heading), torch.sin(elevation), torch.cos(elevation)], -1)
    return out if tile == 1 else out.repeat(*([1] * (out.dim() - 1)), tile)


def view_heading_torch(ix, dtype):
    """``view_heading`` of an integer tensor, cast to ``dtype`` before the product."""
    return (ix % HEADINGS).to(dtype) * STEP


def view_elevation_torch(ix, dtype):
    """``view_elevation`` of an integer tensor, cast to ``dtype`` before the product."""
    return (ix // HEADINGS - 1).to(dtype) * STEP
