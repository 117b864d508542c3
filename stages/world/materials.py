"""Per-house materials: tileable texture images made from seeded noise.

Every material is a square RGB texture plus the size in metres one tile covers on a surface;
surfaces get world-space UVs (see ``geometry.box_uvs``), so textures keep their scale on any
object. Noise is filtered in the Fourier domain so every texture tiles seamlessly.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

TEXTURE_SIZE = 128

SURFACE_KINDS = ("paint", "planks", "tiles", "carpet", "stone")


@dataclass
class Material:
    name: str
    kind: str
    texture: np.ndarray  # (T, T, 3) uint8
    tile_m: float  # metres covered by one texture tile


@dataclass
class MaterialBank:
    """All materials of one house, indexed by position."""

    materials: list[Material] = field(default_factory=list)
    _by_name: dict[str, int] = field(default_factory=dict)

    def add(self, mat: Material) -> int:
        if mat.name in self._by_name:
            return self._by_name[mat.name]
        self._by_name[mat.name] = len(self.materials)
        self.materials.append(mat)
        return self._by_name[mat.name]

    def index(self, name: str) -> int:
        return self._by_name[name]

    def atlas(self) -> tuple[np.ndarray, np.ndarray]:
        """(textures (M, T, T, 3) uint8, tile sizes (M,) float32) for the renderer."""
        tex = np.stack([m.texture for m in self.materials])
        tile = np.array([m.tile_m for m in self.materials], dtype=np.float32)
        return tex, tile


def periodic_noise(rng: np.random.Generator, size: int, cutoff: float) -> np.ndarray:
    """Tileable noise in [0, 1]: white noise low-passed at ``cutoff`` cycles per tile."""
    white = rng.standard_normal((size, size))
    f = np.fft.fftfreq(size) * size
    radius = np.hypot(f[:, None], f[None, :])
    spectrum = np.fft.fft2(white) * np.exp(-((radius / cutoff) ** 2))
    out = np.real(np.fft.ifft2(spectrum))
    out -= out.min()
    return out / max(out.max(), 1e-9)


def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _jitter(rng: np.random.Generator, rgb: np.ndarray, amount: float) -> np.ndarray:
    return np.clip(rgb + rng.uniform(-amount, amount, 3), 0.0, 1.0)


def paint(rng, rgb, size=TEXTURE_SIZE) -> np.ndarray:
    n = periodic_noise(rng, size, 6.0) - 0.5
    return _to_u8(np.asarray(rgb)[None, None, :] * (1.0 + 0.08 * n[..., None]))


def planks(rng, rgb, size=TEXTURE_SIZE, n_planks=4) -> np.ndarray:
    rgb = np.asarray(rgb)
    ys, xs = np.mgrid[0:size, 0:size] / size
    plank = np.floor(xs * n_planks).astype(int)
    tone = rng.uniform(0.8, 1.15, n_planks)[plank]
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (ys * 3 + periodic_noise(rng, size, 4.0) * 2.0) * 4)
    gap = (np.abs(xs * n_planks - np.round(xs * n_planks)) < 0.03).astype(float)
    shift = rng.integers(0, size, n_planks)[plank]
    joint = (((ys * size + shift) % size) < 2).astype(float)
    img = rgb[None, None, :] * (tone * (0.88 + 0.12 * grain) * (1 - 0.45 * np.maximum(gap, joint)))[..., None]
    return _to_u8(img)


def tiles(rng, rgb, size=TEXTURE_SIZE, n_tiles=4, grout=(0.85, 0.85, 0.82)) -> np.ndarray:
    rgb = np.asarray(rgb)
    ys, xs = np.mgrid[0:size, 0:size] / size
    cell = np.floor(xs * n_tiles).astype(int) * n_tiles + np.floor(ys * n_tiles).astype(int)
    tone = rng.uniform(0.92, 1.06, n_tiles * n_tiles)[cell]
    fx = np.abs(xs * n_tiles - np.round(xs * n_tiles))
    fy = np.abs(ys * n_tiles - np.round(ys * n_tiles))
    line = (np.minimum(fx, fy) < 0.04)[..., None]
    body = rgb[None, None, :] * tone[..., None] * (1 + 0.05 * (periodic_noise(rng, size, 20.0)[..., None] - 0.5))
    return _to_u8(np.where(line, np.asarray(grout)[None, None, :], body))


def carpet(rng, rgb, size=TEXTURE_SIZE) -> np.ndarray:
    fine = rng.uniform(-1, 1, (size, size))
    coarse = periodic_noise(rng, size, 5.0) - 0.5
    return _to_u8(np.asarray(rgb)[None, None, :] * (1 + 0.12 * fine + 0.15 * coarse)[..., None])


def stone(rng, rgb, size=TEXTURE_SIZE) -> np.ndarray:
    n = 0.6 * periodic_noise(rng, size, 3.0) + 0.3 * periodic_noise(rng, size, 10.0) + 0.1 * periodic_noise(rng, size, 40.0)
    veins = np.exp(-((np.abs(periodic_noise(rng, size, 4.0) - 0.5)) / 0.03) ** 2)
    img = np.asarray(rgb)[None, None, :] * (0.75 + 0.45 * n)[..., None] * (1 - 0.25 * veins)[..., None]
    return _to_u8(img)


def fabric(rng, rgb, size=TEXTURE_SIZE) -> np.ndarray:
    ys, xs = np.mgrid[0:size, 0:size]
    weave = 0.5 + 0.5 * np.sign(np.sin(xs * np.pi / 2) * np.sin(ys * np.pi / 2))
    n = periodic_noise(rng, size, 8.0) - 0.5
    return _to_u8(np.asarray(rgb)[None, None, :] * (0.9 + 0.1 * weave + 0.1 * n)[..., None])


def _hsv(h, s, v) -> np.ndarray:
    import colorsys
    return np.array(colorsys.hsv_to_rgb(h % 1.0, s, v))


SURFACE_MAKERS = {"paint": paint, "planks": planks, "tiles": tiles, "carpet": carpet, "stone": stone}


def surface_material(rng: np.random.Generator, name: str, kind: str, where: str) -> Material:
    """A wall, floor or ceiling material of the given kind with a colour drawn for ``where``."""
    if kind == "planks":
        rgb = _hsv(rng.uniform(0.05, 0.11), rng.uniform(0.35, 0.7), rng.uniform(0.35, 0.8))
        return Material(name, kind, planks(rng, rgb, n_planks=int(rng.integers(3, 6))), float(rng.uniform(0.9, 1.4)))
    if kind == "tiles":
        rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.35), rng.uniform(0.55, 0.95))
        n = int(rng.integers(2, 5))
        return Material(name, kind, tiles(rng, rgb, n_tiles=n), float(n * rng.uniform(0.2, 0.4)))
    if kind == "carpet":
        rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.1, 0.5), rng.uniform(0.3, 0.75))
        return Material(name, kind, carpet(rng, rgb), 1.0)
    if kind == "stone":
        rgb = _hsv(rng.uniform(0.05, 0.15), rng.uniform(0.0, 0.2), rng.uniform(0.5, 0.85))
        return Material(name, kind, stone(rng, rgb), float(rng.uniform(1.0, 2.0)))
    # paint: light walls and ceilings are the common case; a feature colour now and then
    if where == "ceiling":
        rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.06), rng.uniform(0.88, 0.98))
    elif rng.random() < 0.3:
        rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.25, 0.55), rng.uniform(0.5, 0.85))
    else:
        rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.03, 0.2), rng.uniform(0.75, 0.95))
    return Material(name, kind, paint(rng, rgb), 2.0)


# Object materials: a few named slots filled per house from its own palette.
OBJECT_SLOTS = {
    "wood": "planks", "wood_dark": "planks", "fabric": "fabric", "fabric_accent": "fabric",
    "metal": "paint", "white": "paint", "black": "paint", "ceramic": "paint", "glass": "paint",
    "leaf": "stone", "terracotta": "paint", "countertop": "stone", "cabinet": "paint",
    "book": "stone", "lampshade": "paint", "mirror": "paint", "bright": "paint",
}


def object_material(rng: np.random.Generator, slot: str, hue: float) -> Material:
    """The house's material for an object slot; ``hue`` is the house palette's accent hue."""
    name = f"obj-{slot}"
    if slot == "wood":
        return Material(name, "planks", planks(rng, _hsv(rng.uniform(0.06, 0.11), rng.uniform(0.4, 0.7), rng.uniform(0.5, 0.85)), n_planks=2), 0.8)
    if slot == "wood_dark":
        return Material(name, "planks", planks(rng, _hsv(rng.uniform(0.04, 0.09), rng.uniform(0.5, 0.8), rng.uniform(0.2, 0.4)), n_planks=2), 0.8)
    if slot == "fabric":
        return Material(name, "fabric", fabric(rng, _hsv(hue, rng.uniform(0.2, 0.6), rng.uniform(0.35, 0.8))), 0.4)
    if slot == "fabric_accent":
        return Material(name, "fabric", fabric(rng, _hsv(hue + rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7), rng.uniform(0.4, 0.85))), 0.4)
    if slot == "leaf":
        return Material(name, "stone", stone(rng, _hsv(rng.uniform(0.22, 0.36), rng.uniform(0.5, 0.8), rng.uniform(0.35, 0.6))), 0.3)
    if slot == "countertop":
        return Material(name, "stone", stone(rng, _hsv(rng.uniform(0, 1), rng.uniform(0, 0.15), rng.choice([0.25, 0.85]))), 1.0)
    if slot == "book":
        return Material(name, "stone", stone(rng, _hsv(hue + 0.5, 0.6, 0.6)), 0.15)
    fixed = {
        "metal": (0.0, 0.0, rng.uniform(0.55, 0.75)), "white": (0.0, 0.0, 0.93),
        "black": (0.0, 0.0, 0.07), "ceramic": (0.55, 0.03, 0.97), "glass": (0.55, 0.15, 0.85),
        "terracotta": (0.05, 0.6, 0.65), "cabinet": (hue + rng.uniform(-0.1, 0.1), rng.uniform(0.0, 0.4), rng.uniform(0.4, 0.95)),
        "lampshade": (0.12, 0.2, 0.97), "mirror": (0.58, 0.1, 0.8), "bright": (0.6, 0.2, 0.98),
    }[slot]
    return Material(name, "paint", paint(rng, _hsv(*fixed)), 2.0)


def outdoor_material(rng: np.random.Generator, name: str, kind: str, hue: float = 0.0) -> Material:
    """Materials of outdoor places (``stages/world/outdoor.py``): grass, paving, decking, concrete,
    water, and a car's paint (``hue``)."""
    if kind == "grass":
        rgb = _hsv(rng.uniform(0.22, 0.3), rng.uniform(0.45, 0.65), rng.uniform(0.45, 0.6))
        blades = rng.uniform(-1, 1, (TEXTURE_SIZE, TEXTURE_SIZE))
        patches = periodic_noise(rng, TEXTURE_SIZE, 4.0) - 0.5
        return Material(name, "grass", _to_u8(rgb[None, None, :] * (1 + 0.18 * blades + 0.3 * patches)[..., None]), 2.0)
    if kind == "paving":
        rgb = _hsv(rng.uniform(0.05, 0.12), rng.uniform(0.05, 0.3), rng.uniform(0.5, 0.75))
        n = int(rng.integers(2, 4))
        return Material(name, "paving", tiles(rng, rgb, n_tiles=n, grout=(0.45, 0.44, 0.4)), float(n * rng.uniform(0.3, 0.45)))
    if kind == "decking":
        rgb = _hsv(rng.uniform(0.04, 0.09), rng.uniform(0.3, 0.55), rng.uniform(0.35, 0.6))
        return Material(name, "decking", planks(rng, rgb, n_planks=int(rng.integers(6, 9))), float(rng.uniform(0.9, 1.2)))
    if kind == "concrete":
        rgb = _hsv(0.1, rng.uniform(0.0, 0.06), rng.uniform(0.5, 0.65))
        return Material(name, "concrete", stone(rng, rgb), float(rng.uniform(1.5, 2.5)))
    if kind == "water":
        ripple = periodic_noise(rng, TEXTURE_SIZE, 8.0)
        rgb = _hsv(rng.uniform(0.5, 0.56), rng.uniform(0.55, 0.75), rng.uniform(0.7, 0.85))
        return Material(name, "water", _to_u8(rgb[None, None, :] * (0.85 + 0.3 * ripple)[..., None]), 1.5)
    if kind == "car":
        return Material(name, "paint", paint(rng, _hsv(hue, rng.uniform(0.0, 0.7), rng.uniform(0.3, 0.85))), 2.0)
    raise ValueError(f"unknown outdoor material {kind!r}")
