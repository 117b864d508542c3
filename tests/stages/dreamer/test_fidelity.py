"""The swap-fidelity measures and the classical baselines (colour transfer, shading), on hand-made images."""
from __future__ import annotations

import numpy as np
import pytest

from stages.dreamer import fidelity
from stages.dreamer.transfer import colour_transfer, shading_transfer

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


def test_identical_images_have_no_texture_distance():
    img, sem = room()
    assert fidelity.texture_distance(img, img, sem) == 0.0
    assert set(fidelity.texture_distances(img, img, sem)) == {WALL, FLOOR, CEILING, TABLE}


def flat_fill(img: np.ndarray, sem: np.ndarray) -> np.ndarray:
    """Every class painted its own mean colour: right colours, no texture."""
    out = img.copy()
    for cls in np.unique(sem):
        out[sem == cls] = np.round(img[sem == cls].mean(0))
    return out


def test_a_flat_fill_of_the_right_colour_is_far_in_texture_and_a_colour_shift_is_not():
    truth, sem = room()
    flat = flat_fill(truth, sem)
    shifted = np.clip(truth.astype(int) + [12, 0, -8], 0, 255).astype(np.uint8)
    assert fidelity.colour_distance(flat, truth, sem) < fidelity.colour_distance(shifted, truth, sem), \
        "the flat fill has the right mean colours"
    far, near = fidelity.texture_distance(flat, truth, sem), fidelity.texture_distance(shifted, truth, sem)
    assert far > 0.3 and far > 20 * near, (far, near)
    # Class by class too, where the truth has a pattern (planks, door frames) beyond its noise.
    per_flat, per_shift = fidelity.texture_distances(flat, truth, sem), fidelity.texture_distances(shifted, truth, sem)
    for cls in (WALL, FLOOR):
        assert per_flat[cls][0] > 0.3 and per_flat[cls][0] > 20 * per_shift[cls][0], cls


def test_another_pattern_of_the_same_colours_is_farther_than_a_colour_shift():
    truth, sem = room()
    other = truth.copy()
    floor = sem == FLOOR
    boards = np.zeros_like(floor)
    boards[44:, ::3] = True  # joints every 3 pixels instead of the truth's irregular ~11
    other[floor] = np.round(truth[floor].mean(0))
    other[floor & boards] = (other[floor & boards] * 0.6).astype(np.uint8)
    shifted = np.clip(truth.astype(int) + [12, 0, -8], 0, 255).astype(np.uint8)
    assert fidelity.texture_distances(other, truth, sem)[FLOOR][0] > 5 * fidelity.texture_distances(shifted, truth, sem)[FLOOR][0]


def test_the_texture_distance_of_a_class_ignores_what_lies_outside_it():
    truth, sem = room()
    image = np.clip(truth.astype(int) + [5, -3, 2], 0, 255).astype(np.uint8)
    image[FLOOR != sem] = 0  # everything but the floor replaced, in the image ...
    before = fidelity.texture_distances(image, truth, sem)[FLOOR][0]
    rng = np.random.default_rng(3)
    noisy, noisy_truth = image.copy(), truth.copy()
    outside = sem != FLOOR
    noisy[outside] = rng.integers(0, 256, (outside.sum(), 3))
    noisy_truth[outside] = rng.integers(0, 256, (outside.sum(), 3))  # ... and in the truth
    assert fidelity.texture_distances(noisy, noisy_truth, sem)[FLOOR][0] == pytest.approx(before, abs=1e-12)
    # The panorama wraps: a floor that crosses the seam is one region, and its seam pixels are inside.
    rolled = fidelity.texture_distances(np.roll(noisy, 40, 1), np.roll(noisy_truth, 40, 1), np.roll(sem, 40, 1))
    assert rolled[FLOOR][0] == pytest.approx(before, rel=1e-6)


def test_shading_puts_b_s_albedo_on_a_s_shading():
    """A = albedo_A * shade_A and B = albedo_B * shade_B, class by class, as the renderer shades
    (on 8-bit values); B's layout and shading field differ from A's but its class means of shade
    match: the result is albedo_B * shade_A."""
    rng = np.random.default_rng(5)
    _, sem_a = room(0)
    sem_b = np.roll(np.flipud(sem_a), 50, axis=1)  # another layout: the floor on top
    yy, xx = np.mgrid[:H, :W]
    shade_a = 0.55 + 0.35 * np.cos(xx / W * 2 * np.pi) * np.sin(yy / H * np.pi) + rng.uniform(-0.05, 0.05, (H, W))
    shade_b = 0.7 + 0.25 * np.sin(3 * xx / W * 2 * np.pi + 1) * np.cos(yy / H * 2.0)
    albedo_a = {WALL: (200, 170, 150), FLOOR: (140, 90, 50), CEILING: (240, 240, 235), TABLE: (90, 110, 150)}
    albedo_b = {WALL: (90, 150, 100), FLOOR: (210, 205, 215), CEILING: (250, 230, 200), TABLE: (160, 60, 40)}
    for cls in albedo_a:  # B's class mean of shade is A's (the method's assumption)
        shade_b[sem_b == cls] *= shade_a[sem_a == cls].mean() / shade_b[sem_b == cls].mean()
    assert shade_b.max() < 1.05

    def render(albedo, shade, sem):
        colour = np.zeros((H, W, 3))
        for cls, rgb in albedo.items():
            colour[sem == cls] = rgb
        return np.clip(colour * shade[..., None], 0, 255)

    a = render(albedo_a, shade_a, sem_a).astype(np.uint8)  # truncated, as the renderer does
    b = render(albedo_b, shade_b, sem_b).astype(np.uint8)
    want = render(albedo_b, shade_a, sem_a)
    out = shading_transfer(a, sem_a, b, sem_b).astype(float)
    err = np.abs(out - want)
    assert err.mean() < 1.0 and err.max() <= 3.0, (err.mean(), err.max())
    # The per-class Lab transfer does not get there: it matches B's spread of shade, not A's shading.
    assert np.abs(colour_transfer(a, sem_a, b, sem_b) - want).mean() > 2 * err.mean()
    # A class B's view does not show takes B's whole view's mean colour, on A's shading.
    sem_b2 = np.where(sem_b == TABLE, WALL, sem_b)
    out2 = shading_transfer(a, sem_a, b, sem_b2).astype(float)
    table = sem_a == TABLE
    rel = shade_a[table] / shade_a[table].mean()
    assert np.allclose(out2[table], b.reshape(-1, 3).mean(0) * rel[:, None], atol=2.0)
