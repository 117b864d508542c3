"""Assertions several test files share."""
from __future__ import annotations

from pathlib import Path


def assert_is_a_plot(path: Path) -> None:
    """A PNG that decodes to a figure with something drawn on it (not a blank or tiny canvas)."""
    import cv2

    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] >= 200 and img.shape[1] >= 300, path
    assert (img < 128).mean() > 0.005 and img.std() > 20, f"{path}: the plot is blank"
