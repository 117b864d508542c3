"""Image measures of a dreamt panorama against its ground truth, and of periodic artefacts.

All take uint8 RGB panoramas [H,W,3] of one size (and, where a measure is per class, the
semantic map [H,W] the two share: A's, which a ground-truth swap keeps exactly).

- ``psnr``: peak signal-to-noise ratio in dB over RGB (higher is better);
- ``ssim``: the structural similarity of Wang et al. (2004) on luminance, an 11-tap Gaussian
  window of sigma 1.5 and the usual constants (1 is identical);
- ``colour_distance``: per semantic class, the 2-Wasserstein distance between Gaussians fitted
  to the class's pixels in CIE Lab, averaged over classes by pixel count (0 is identical). It
  compares colour distributions, not pixels, so a texture whose planks lie elsewhere but have
  the right colours scores well, and it is in Lab units (a difference of about 2 is visible);
- ``structure_score``: the F1 score of the image's Canny edges against the ground truth's,
  an edge counting as found within one pixel (1 is every edge, and only those);
- ``texture_distance``: per semantic class, how far the image's texture statistics are from the
  truth's (0 is identical; lower is better), averaged over classes by pixel count. The
  statistics are of oriented gradient energy on Lab lightness: derivative-of-Gaussian filters at
  scales sigma 1, 2 and 4 pixels and 4 orientations (0, 45, 90, 135 degrees, steered from the x
  and y derivatives), the magnitude of each response, and its mean and standard deviation over
  the class's *interior* at that scale (its pixels whose whole filter support, radius 3 sigma,
  lies in the class; the width wraps). That is 24 numbers per class and panorama; the distance
  is the root mean square difference of ``log(1 + s / 1 L unit)`` over them. So it is: 0 for
  the truth against itself; blind to the colour of a class (colour_distance measures that) and
  nearly blind to a small shift of it; far for a flat fill, whose gradient energy is 0 at every
  scale, while the truth's planks and tiles have some; and blind to what lies outside the class
  masks, since no filter at an interior pixel reaches out of its class. The logarithm weighs a
  faint texture's error as much as a strong one's, relatively. A class with fewer than
  ``MIN_CLASS_PIXELS`` interior pixels at a scale leaves that scale out; one with none at any
  scale is left out. Gram matrices of a filter bank were the other candidate; they mix colour
  and texture and cost more, and KED's class-sized regions need statistics that a flat region
  cannot match, which these are.
- ``nyquist_peak``: how far the power at a period of 2 pixels (the Nyquist frequency) and of 4
  stands out from the frequencies around it: the signature of a checkerboard, which a stride-2
  transposed convolution or pixel shuffle leaves. About 1 or less for a rendered image.
"""
from __future__ import annotations

import cv2
import numpy as np

EDGE_LOW, EDGE_HIGH = 40, 100
"""Canny hysteresis thresholds on 8-bit luminance (after a 3x3 Gaussian blur)."""
EDGE_TOLERANCE = 1
"""Pixels an edge may be off and still count as found."""
MIN_CLASS_PIXELS = 16
"""Classes covering fewer pixels of a panorama are left out of the colour distance."""


def _check(a: np.ndarray, b: np.ndarray) -> None:
    if a.shape != b.shape or a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"images must be RGB of one size, got {a.shape} and {b.shape}")


def psnr(image: np.ndarray, truth: np.ndarray) -> float:
    """dB; infinite for identical images."""
    _check(image, truth)
    mse = float(np.mean((image.astype(np.float64) - truth.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def _luma(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float64)


def ssim(image: np.ndarray, truth: np.ndarray) -> float:
    """Mean SSIM on luminance; panoramas wrap around, so the window wraps along the width."""
    _check(image, truth)
    x, y = _luma(image), _luma(truth)
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2

    def blur(z):
        # Wrap the width by padding, reflect at the poles; then crop the padding back off.
        pad = cv2.copyMakeBorder(z, 0, 0, 5, 5, cv2.BORDER_WRAP)
        return cv2.GaussianBlur(pad, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)[:, 5:-5]

    mx, my = blur(x), blur(y)
    sxx, syy, sxy = blur(x * x) - mx**2, blur(y * y) - my**2, blur(x * y) - mx * my
    num = (2 * mx * my + c1) * (2 * sxy + c2)
    den = (mx**2 + my**2 + c1) * (sxx + syy + c2)
    return float(np.mean(num / den))


def to_lab(image: np.ndarray) -> np.ndarray:
    """uint8 RGB -> float32 CIE Lab (L in 0..100)."""
    return cv2.cvtColor(image.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)


def _psd_sqrt(m: np.ndarray) -> np.ndarray:
    """Square root of a symmetric positive semi-definite matrix (a flat class has a singular one)."""
    w, v = np.linalg.eigh((m + m.T) / 2)
    return (v * np.sqrt(np.clip(w, 0, None))) @ v.T


def gaussian_w2(x: np.ndarray, y: np.ndarray) -> float:
    """2-Wasserstein distance between Gaussians fitted to the rows of x and of y ([N,3] each)."""
    mx, my = x.mean(0), y.mean(0)
    cx, cy = np.cov(x, rowvar=False), np.cov(y, rowvar=False)
    root_y = _psd_sqrt(cy)
    cross = _psd_sqrt(root_y @ cx @ root_y)
    w2 = float(((mx - my) ** 2).sum() + np.trace(cx + cy - 2 * cross))
    return float(np.sqrt(max(w2, 0.0)))


def colour_distance(image: np.ndarray, truth: np.ndarray, sem: np.ndarray) -> float:
    """Per-class Lab distribution distance, weighted by class area (Lab units)."""
    _check(image, truth)
    if sem.shape != image.shape[:2]:
        raise ValueError(f"semantic map {sem.shape} does not match the images {image.shape[:2]}")
    lab_i, lab_t = to_lab(image).reshape(-1, 3), to_lab(truth).reshape(-1, 3)
    labels = sem.reshape(-1)
    total, weight = 0.0, 0
    for cls, count in zip(*np.unique(labels, return_counts=True)):
        if count < MIN_CLASS_PIXELS:
            continue
        sel = labels == cls
        total += count * gaussian_w2(lab_i[sel].astype(np.float64), lab_t[sel].astype(np.float64))
        weight += count
    return total / weight if weight else float("nan")


TEXTURE_SIGMAS = (1.0, 2.0, 4.0)
"""Scales of the texture measure's derivative-of-Gaussian filters, in pixels."""
TEXTURE_ANGLES = (0.0, np.pi / 4, np.pi / 2, 3 * np.pi / 4)
TEXTURE_FLOOR = 1.0
"""Lab lightness units per pixel: gradient energies are compared as log(1 + energy / this)."""


def _wrap_pad(z: np.ndarray, r: int) -> np.ndarray:
    """Pad by r: wrapped along the width (a panorama's heading), reflected at the poles."""
    z = cv2.copyMakeBorder(z, 0, 0, r, r, cv2.BORDER_WRAP)
    return cv2.copyMakeBorder(z, r, r, 0, 0, cv2.BORDER_REFLECT)


def _gradient_energies(image: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Per scale: (support radius, |oriented derivative of Gaussian| of Lab L as [H,W,angles])."""
    lum = np.ascontiguousarray(to_lab(image)[..., 0], np.float32)
    out = []
    for sigma in TEXTURE_SIGMAS:
        r = int(np.ceil(3 * sigma))
        x = np.arange(-r, r + 1, dtype=np.float64)
        g = np.exp(-(x**2) / (2 * sigma**2))
        g /= g.sum()
        dg = -x / sigma**2 * g  # d/dx of the normalised Gaussian
        padded = _wrap_pad(lum, r)
        gx = cv2.sepFilter2D(padded, cv2.CV_32F, dg, g, borderType=cv2.BORDER_ISOLATED)[r:-r, r:-r]
        gy = cv2.sepFilter2D(padded, cv2.CV_32F, g, dg, borderType=cv2.BORDER_ISOLATED)[r:-r, r:-r]
        # sigma-normalised, so a given edge gives about the same energy at every scale
        out.append((r, np.abs(np.stack([np.cos(t) * gx + np.sin(t) * gy for t in TEXTURE_ANGLES], -1)) * sigma))
    return out


def _interior(mask: np.ndarray, r: int) -> np.ndarray:
    """The pixels of ``mask`` whose (2r+1)^2 neighbourhood, padded as the filters pad, is all in it."""
    kernel = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
    return cv2.erode(_wrap_pad(mask.astype(np.uint8), r), kernel, borderType=cv2.BORDER_ISOLATED)[r:-r, r:-r] > 0


def _log_stats(energies: np.ndarray) -> np.ndarray:
    """log(1 + x / TEXTURE_FLOOR) of the mean and standard deviation of [N, angles] energies."""
    px = energies.astype(np.float64)
    return np.log1p(np.concatenate([px.mean(0), px.std(0)]) / TEXTURE_FLOOR)


def texture_distances(image: np.ndarray, truth: np.ndarray, sem: np.ndarray) -> dict[int, tuple[float, int]]:
    """{class: (texture distance, pixel count)} for the classes the measure can see (see the module)."""
    _check(image, truth)
    if sem.shape != image.shape[:2]:
        raise ValueError(f"semantic map {sem.shape} does not match the images {image.shape[:2]}")
    ours, theirs = _gradient_energies(image), _gradient_energies(truth)
    out = {}
    for cls, count in zip(*np.unique(sem, return_counts=True)):
        if count < MIN_CLASS_PIXELS:
            continue
        mask = sem == cls
        diffs = []
        for (r, e_i), (_, e_t) in zip(ours, theirs):
            inner = _interior(mask, r)
            if inner.sum() < MIN_CLASS_PIXELS:
                continue
            diffs.append(_log_stats(e_i[inner]) - _log_stats(e_t[inner]))
        if diffs:
            out[int(cls)] = (float(np.sqrt(np.mean(np.concatenate(diffs) ** 2))), int(count))
    return out


def texture_distance(image: np.ndarray, truth: np.ndarray, sem: np.ndarray) -> float:
    """Per-class texture statistics distance, weighted by class area; NaN when no class is seen."""
    per_class = texture_distances(image, truth, sem)
    weight = sum(n for _, n in per_class.values())
    return sum(d * n for d, n in per_class.values()) / weight if weight else float("nan")


def edges(image: np.ndarray) -> np.ndarray:
    """Boolean Canny edge map of the image's luminance."""
    g = cv2.GaussianBlur(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), (3, 3), 0)
    return cv2.Canny(g, EDGE_LOW, EDGE_HIGH) > 0


def edge_f1(found: np.ndarray, truth: np.ndarray, tolerance: int = EDGE_TOLERANCE) -> float:
    """F1 of edge map ``found`` against ``truth``, each edge pixel matched within ``tolerance``."""
    kernel = np.ones((2 * tolerance + 1, 2 * tolerance + 1), np.uint8)
    near_truth = cv2.dilate(truth.astype(np.uint8), kernel) > 0
    near_found = cv2.dilate(found.astype(np.uint8), kernel) > 0
    n_found, n_truth = int(found.sum()), int(truth.sum())
    if n_found == 0 and n_truth == 0:
        return 1.0
    if n_found == 0 or n_truth == 0:
        return 0.0
    precision = float((found & near_truth).sum()) / n_found
    recall = float((truth & near_found).sum()) / n_truth
    return 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)


def structure_score(image: np.ndarray, truth: np.ndarray) -> float:
    _check(image, truth)
    return edge_f1(edges(image), edges(truth))


def _power_1d(x: np.ndarray, axis: int, window: bool) -> np.ndarray:
    """Mean power spectrum along ``axis`` (rfft bins 0..N/2), mean removed per line."""
    x = x - x.mean(axis=axis, keepdims=True)
    if window:
        shape = [1, 1]
        shape[axis] = x.shape[axis]
        x = x * np.hanning(x.shape[axis]).reshape(shape)
    p = np.abs(np.fft.rfft(x, axis=axis)) ** 2
    return p.mean(axis=1 - axis)


def _peak(power: np.ndarray, period: int) -> float:
    """Power at 1/period cycles per pixel over the median power of the bins around it."""
    n = 2 * (len(power) - 1)  # signal length
    k = n // period
    lo, hi = max(1, int(k * 0.8)), min(len(power) - 1, int(np.ceil(k * 1.2)))
    around = np.r_[power[lo : max(lo, k - 1)], power[k + 2 : hi + 1]]
    if k >= len(power) - 1:  # the Nyquist bin: compare with the band just below it
        around = power[int(k * 0.75) : k - 1]
    return float(power[k] / max(np.median(around), 1e-12))


def spectral_peaks(image: np.ndarray) -> dict[str, float]:
    """Peaks at periods 2 (Nyquist) and 4 pixels, the larger of the horizontal and vertical one.

    Horizontally the panorama is periodic and needs no window; vertically a Hann window keeps
    the poles from leaking into every bin.
    """
    y = _luma(image)
    out = {}
    for period, key in ((2, "nyquist_peak"), (4, "period4_peak")):
        h = _peak(_power_1d(y, 1, window=False), period)
        v = _peak(_power_1d(y, 0, window=True), period)
        out[key] = max(h, v)
    return out


def nyquist_peak(image: np.ndarray) -> float:
    return spectral_peaks(image)["nyquist_peak"]
