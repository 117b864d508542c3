"""The classical baseline of the dreamer: per semantic class, colour transfer in Lab.

For each semantic class of A's panorama, A's pixels of that class are shifted and scaled, per
Lab channel, to the mean and standard deviation of the same class in B's source view
(Reinhard et al. 2001, per class: "AdaIN in pixel space"). A class B's view does not show takes
the statistics of B's whole view. It costs nothing to train and keeps A's pixels where they are,
so it is what the learned dreamer has to beat.
"""
from __future__ import annotations

import cv2
import numpy as np

from stages.dreamer.fidelity import MIN_CLASS_PIXELS, to_lab

MIN_STD = 1.0
"""Lab units: a flat class of A (one paint colour) is not scaled up from its JPEG noise."""


def _stats(lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return lab.mean(0), np.maximum(lab.std(0), MIN_STD)


def colour_transfer(image_a: np.ndarray, sem_a: np.ndarray, image_b: np.ndarray, sem_b: np.ndarray) -> np.ndarray:
    """A's uint8 RGB panorama [H,W,3] re-coloured class by class with B's statistics.

    ``sem_a`` and ``sem_b`` are the class maps of the two panoramas at their own sizes; B's view
    may have another size than A's.
    """
    if sem_a.shape != image_a.shape[:2] or sem_b.shape != image_b.shape[:2]:
        raise ValueError("each semantic map must match its panorama's size")
    lab_a, lab_b = to_lab(image_a).reshape(-1, 3), to_lab(image_b).reshape(-1, 3)
    cls_a, cls_b = sem_a.reshape(-1), sem_b.reshape(-1)
    whole_b = _stats(lab_b)
    out = lab_a.copy()
    for cls in np.unique(cls_a):
        sel = cls_a == cls
        in_b = cls_b == cls
        mean_b, std_b = _stats(lab_b[in_b]) if in_b.sum() >= MIN_CLASS_PIXELS else whole_b
        mean_a, std_a = _stats(lab_a[sel])
        out[sel] = (lab_a[sel] - mean_a) / std_a * std_b + mean_b
    out[:, 0] = np.clip(out[:, 0], 0, 100)
    rgb = cv2.cvtColor(out.reshape(image_a.shape).astype(np.float32), cv2.COLOR_LAB2RGB)
    return np.clip(rgb * 255 + 0.5, 0, 255).astype(np.uint8)
