"""Where the world stage's houses come from: one reader per ``world.source``.

A source lists its houses (``scans``: (scan id, split) pairs), checks that it can run
(``check``), names the files a house is built from (``inputs``, hashed for resuming) and builds
one house into a task's outputs (``build``).
"""
from __future__ import annotations


def make_source(params):
    """The reader of ``params.source`` (``stages.world.WorldConfig``)."""
    if params.source == "procedural":
        from stages.world.sources.procedural import ProceduralSource

        return ProceduralSource(params)
    if params.source == "mp3d":
        from stages.world.sources.mp3d import Mp3dSource

        return Mp3dSource(params)
    if params.source == "twin":
        from stages.world.sources.twin import TwinSource

        return TwinSource(params)
    raise ValueError(f"unknown world source {params.source!r}")
