"""The swap-fidelity measures and the colour-transfer baseline, on hand-made images."""
from __future__ import annotations

import numpy as np
import pytest

from stages.dreamer import fidelity
from stages.dreamer.transfer import colour_transfer

H, W = 64, 128
FLOOR, WALL, CEILING, TABLE = 2, 1, 17, 5


def room(seed: int = 0, wall=(180, 160, 140), floor=(120, 80, 40)) -> tuple[np.ndarray, np.ndarray]:
    """A panorama-like room: ceiling, a wall with door frames, a planked floor, one table; and its classes."""
    rng = np.random.default_rng(seed)
    img = np.empty((H, W, 3), np.float64)
    sem = np.empty((H, W), np.uint16)
    img[:] = wall
    sem[:] = WALL
    img[:18], sem[:18] = (235, 235, 230), CEILING
    img[44:], sem[44:] = floor, FLOOR
    img[44:, [3, 14, 24, 37, 49, 58, 71, 83, 92, 104, 117]] *= 0.6  # plank joints (irregular: no period)
    for x in (20, 70):
        img[20:44, x : x + 3] = (60, 50, 40)
    img[36:50, 95:115], sem[36:50, 95:115] = (90, 110, 150), TABLE
    img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), sem


def test_identical_images_score_perfectly():
    img, sem = room()
    assert fidelity.psnr(img, img) == float("inf")
    assert fidelity.ssim(img, img) == pytest.approx(1.0)
    assert fidelity.colour_distance(img, img, sem) == pytest.approx(0.0, abs=1e-3)
    assert fidelity.structure_score(img, img) == 1.0


def test_a_shifted_image_loses_pixels_and_edges_but_keeps_colours():
    img, sem = room()
    shifted = np.roll(img, 4, axis=1)  # along the heading: the horizontal edges stay
    assert 10 < fidelity.psnr(shifted, img) < 30
    assert fidelity.ssim(shifted, img) < 0.8
    assert fidelity.structure_score(np.roll(img, (2, 2), axis=(0, 1)), img) < 0.5
    # Colours per class barely move (the class map is the truth's; a few pixels cross borders).
    colour_shifted = np.clip(img.astype(int) + [40, 0, -20], 0, 255).astype(np.uint8)
    assert fidelity.colour_distance(shifted, img, sem) < 0.5 * fidelity.colour_distance(colour_shifted, img, sem)


def test_a_colour_shifted_image_keeps_structure_but_not_colour():
    img, sem = room()
    shifted = np.clip(img.astype(int) + [40, 0, -20], 0, 255).astype(np.uint8)
    assert fidelity.psnr(shifted, img) < 25
    assert fidelity.structure_score(shifted, img) > 0.9
    assert fidelity.ssim(shifted, img) > 0.8  # SSIM is on luminance, which moved little
    # Lab distance of the shift itself, class by class (the W2 of two Gaussians with one covariance
    # is the distance of their means).
    want = np.linalg.norm(fidelity.to_lab(shifted).reshape(-1, 3).mean(0) - fidelity.to_lab(img).reshape(-1, 3).mean(0))
    assert fidelity.colour_distance(shifted, img, sem) == pytest.approx(want, rel=0.35)
    assert fidelity.colour_distance(shifted, img, sem) > 10


def test_gaussian_w2():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(20000, 3))
    assert fidelity.gaussian_w2(x, x + [3.0, 0, 0]) == pytest.approx(3.0, rel=0.01)
    # Scaling by 2 moves every standard deviation by 1: W2^2 = 3 * (2 - 1)^2.
    assert fidelity.gaussian_w2(x, 2 * x) == pytest.approx(np.sqrt(3), rel=0.02)


def test_the_checkerboard_measure_finds_a_checkerboard():
    img, _ = room()
    yy, xx = np.mgrid[:H, :W]
    for pattern, key in (((xx + yy) % 2, "nyquist_peak"), ((xx // 2 + yy // 2) % 2, "period4_peak")):
        marked = np.clip(img.astype(int) + 6 * (2 * pattern[..., None] - 1), 0, 255).astype(np.uint8)
        clean, dirty = fidelity.spectral_peaks(img)[key], fidelity.spectral_peaks(marked)[key]
        assert clean < 3, f"a plain image has no {key}"
        assert dirty > 10 and dirty > 5 * clean, f"a checkerboard of amplitude 6 stands out at {key}"


def test_transfer_takes_b_s_colours_class_by_class_and_keeps_a_s_layout():
    a, sem_a = room(0)
    b, sem_b = room(1, wall=(90, 140, 90), floor=(200, 200, 210))
    b = np.roll(b, 30, axis=1)
    sem_b = np.roll(sem_b, 30, axis=1)
    out = colour_transfer(a, sem_a, b, sem_b)
    lab_out, lab_b = fidelity.to_lab(out), fidelity.to_lab(b)
    for cls in (WALL, FLOOR, TABLE):
        assert np.allclose(lab_out[sem_a == cls].mean(0), lab_b[sem_b == cls].mean(0), atol=1.5), cls
    # Against the truth (B's colours on A's layout) it keeps the edges, and beats A unchanged on colour.
    truth, _ = room(0, wall=(90, 140, 90), floor=(200, 200, 210))
    assert fidelity.structure_score(out, truth) > 0.8
    assert fidelity.colour_distance(out, truth, sem_a) < 0.3 * fidelity.colour_distance(a, truth, sem_a)
