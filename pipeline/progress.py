"""Progress bars with an ETA for every long stage (tqdm on stderr).

The runner draws one bar per stage over its tasks. A task that runs long by itself (training,
one task per stage) draws a bar over its steps with ``step_range``; the runner turns those on
only for tasks that run in the main process, so worker processes never fight over the terminal.
"""
from __future__ import annotations

import sys
from collections.abc import Iterable

from tqdm import tqdm

_step_bars = False


def bar(total: int, desc: str, enabled: bool = True, unit: str = "task") -> tqdm:
    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled or total == 0,
                file=sys.stderr, dynamic_ncols=True, smoothing=0.1)


def set_step_bars(enabled: bool) -> None:
    global _step_bars
    _step_bars = enabled


def step_range(start: int, stop: int, desc: str, unit: str = "step") -> Iterable[int]:
    """``range(start, stop)``, with a bar (resumed runs start part-way) when step bars are on."""
    steps = range(start, stop)
    if not _step_bars or stop <= start:
        return steps
    return tqdm(steps, total=stop, initial=start, desc=desc, unit=unit, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.05, leave=False)
