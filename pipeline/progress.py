"""Progress bars with an ETA for every long stage (tqdm on stderr)."""
from __future__ import annotations

import sys

from tqdm import tqdm


def bar(total: int, desc: str, enabled: bool = True, unit: str = "task") -> tqdm:
    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled or total == 0,
                file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
