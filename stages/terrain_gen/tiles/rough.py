"""Rough ground: fractal Perlin noise, blended to flat on the spawn patch and goal ring."""

from __future__ import annotations

import numpy as np

from ..config import RoughConfig
from ..grid import GridLayout
from .base import TileBuild, cells, lerp, metres

_BLEND_M = 0.3
"""Distance over which the noise fades in from a flat patch (m); avoids a step at the patch edge."""


def _fade(t: np.ndarray) -> np.ndarray:
    return t * t * t * (t * (t * 6 - 15) + 10)


def perlin(x: np.ndarray, y: np.ndarray, wavelength: float, rng: np.random.Generator) -> np.ndarray:
    """Gradient noise on a square lattice of spacing ``wavelength``; x [n], y [m] >= 0 -> [m, n]."""
    gx, gy = x / wavelength, y / wavelength
    ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
    fx, fy = gx - ix, gy - iy  # [n], [m] position inside the lattice cell
    angles = rng.uniform(0.0, 2 * np.pi, size=(iy.max() + 2, ix.max() + 2))
    grad_x, grad_y = np.cos(angles), np.sin(angles)

    def corner(dj: int, di: int) -> np.ndarray:
        jj, ii = (iy + dj)[:, None], (ix + di)[None, :]
        return grad_x[jj, ii] * (fx - di)[None, :] + grad_y[jj, ii] * (fy - dj)[:, None]

    ux, uy = _fade(fx)[None, :], _fade(fy)[:, None]
    bottom = corner(0, 0) * (1 - ux) + corner(0, 1) * ux
    top = corner(1, 0) * (1 - ux) + corner(1, 1) * ux
    return bottom * (1 - uy) + top * uy


def build_rough(sec: RoughConfig, d: float, layout: GridLayout, feature_cells: int,
                rng: np.random.Generator) -> TileBuild:
    """Noise with peak |height| exactly ``amplitude``, zero on the spawn patch and beyond the feature square."""
    res = layout.resolution
    amplitude = lerp(sec.amplitude, d)
    x = layout.local_axis + layout.tile_size / 2  # [n] >= 0
    noise = np.zeros((layout.tile_cells, layout.tile_cells))
    weight = 1.0
    for octave in range(sec.octaves):
        noise += weight * perlin(x, x, sec.wavelength / 2**octave, rng)
        weight *= 0.5
    p = metres(cells(sec.platform / 2, res), res)
    fh = metres(feature_cells, res)
    a = np.abs(layout.local_axis)
    cheb = np.maximum(a[None, :], a[:, None])
    mask = np.clip((cheb - p) / _BLEND_M, 0, 1) * np.clip((fh - cheb) / _BLEND_M, 0, 1)
    noise *= mask
    peak = np.abs(noise).max()
    heights = noise * (amplitude / peak) if amplitude > 0 and peak > 0 else np.zeros_like(noise)
    return TileBuild(heights=heights, feature="noise_amplitude", params={
        "noise_amplitude": amplitude,
        "noise_wavelength": sec.wavelength,
        "noise_octaves": int(sec.octaves),
        "platform_width": round(2 * p, 9),
        "platform_height": 0.0,
    })
