"""The classical baselines of the dreamer: per semantic class, colour transfer in Lab, and
A's shading times B's class colour.

``colour_transfer`` (``dream.method: transfer``): for each semantic class of A's panorama, A's pixels of that class are shifted and scaled, per
Lab channel, to the mean and standard deviation of the same class in B's source view
(Reinhard et al. 2001, per class: "AdaIN in pixel space"). A class B's view does not show takes
the statistics of B's whole view. It costs nothing to train and keeps A's pixels where they are,
so it is what the learned dreamer has to beat.

``shading_transfer`` (``dream.method: shading``): the renderer shades a texel by a scalar,
pixel = albedo * shade, on the stored 8-bit values (``stages/world/render.py``), and the ground
truth is B's albedo under A's shade. So per class c of A, with Y the luma (0.299 R + 0.587 G +
0.114 B) of A's pixel values, m_A(c) the mean of Y over A's class c and mu_B(c) the mean RGB of
class c in B's view (B's whole view when it shows fewer than ``MIN_CLASS_PIXELS`` of it):

    out(p) = mu_B(c) * Y_A(p) / m_A(c)          (per channel, on 0..255 values, then clipped)

Y_A / m_A is A's shading relative to its class mean (it also carries A's own texture's
lightness pattern, which no recolouring can remove), and mu_B B's albedo times B's mean shade of
the class. It is exact, out = albedo_B * shade_A, for classes of one albedo in each house when
A's and B's class means of shade are equal; otherwise it is off by their ratio. The class mean of
the output is B's class mean colour. A class of A that is black (m_A below 1 of 255) takes mu_B flat.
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


LUMA = np.array([0.299, 0.587, 0.114])
"""Rec. 601 weights: the luma the shading ratio is taken of (on the stored values, as cv2's grey)."""


def shading_transfer(image_a: np.ndarray, sem_a: np.ndarray, image_b: np.ndarray, sem_b: np.ndarray) -> np.ndarray:
    """A's uint8 RGB panorama [H,W,3]: per class, A's relative luma times B's class mean colour.

    Arguments as ``colour_transfer``'s; vectorised over classes (one ``bincount`` per channel).
    """
    if sem_a.shape != image_a.shape[:2] or sem_b.shape != image_b.shape[:2]:
        raise ValueError("each semantic map must match its panorama's size")
    rgb_a, rgb_b = image_a.reshape(-1, 3).astype(np.float64), image_b.reshape(-1, 3).astype(np.float64)
    classes, cls_a = np.unique(sem_a.reshape(-1), return_inverse=True)
    cls_a = cls_a.reshape(-1)
    luma = rgb_a @ LUMA
    n_a = np.bincount(cls_a, minlength=len(classes))
    mean_luma = np.bincount(cls_a, luma, len(classes)) / n_a
    # B's class means, for A's classes only (index -1: a class A does not show)
    flat_b = sem_b.reshape(-1)
    idx_b = np.searchsorted(classes, flat_b).clip(0, len(classes) - 1)
    idx_b = np.where(classes[idx_b] == flat_b, idx_b, len(classes))
    n_b = np.bincount(idx_b, minlength=len(classes) + 1)[: len(classes)]
    sum_b = np.stack([np.bincount(idx_b, rgb_b[:, k], len(classes) + 1)[: len(classes)] for k in range(3)], 1)
    mean_b = np.where((n_b >= MIN_CLASS_PIXELS)[:, None], sum_b / np.maximum(n_b, 1)[:, None], rgb_b.mean(0))
    dark = mean_luma < 1.0
    ratio = np.where(dark[cls_a], 1.0, luma / np.where(dark, 1.0, mean_luma)[cls_a])
    out = mean_b[cls_a] * ratio[:, None]
    return np.clip(out + 0.5, 0, 255).astype(np.uint8).reshape(image_a.shape)
