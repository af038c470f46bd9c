"""Procedural solid textures: colour as a function of the 3D surface point, rich enough for SIFT."""

from __future__ import annotations

import numba
import numpy as np

@numba.njit(cache=True)
def _hash(ix: int, iy: int, iz: int, seed: int) -> float:
    """Lattice hash → uniform [0, 1)."""
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791) ^ (seed * 2654435761)
    h &= 0xFFFFFFFF
    h ^= h >> 13
    h = (h * 0x5BD1E995) & 0xFFFFFFFF
    h ^= h >> 15
    return (h & 0xFFFFFF) / 16777216.0


@numba.njit(cache=True)
def value_noise(p: np.ndarray, seed: int) -> np.ndarray:
    """Smooth value noise in [0, 1) at (N, 3) points (unit lattice, smoothstep-weighted trilinear)."""
    out = np.empty(p.shape[0])
    for n in range(p.shape[0]):
        bx, by, bz = np.floor(p[n, 0]), np.floor(p[n, 1]), np.floor(p[n, 2])
        fx, fy, fz = p[n, 0] - bx, p[n, 1] - by, p[n, 2] - bz
        ux, uy, uz = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy), fz * fz * (3 - 2 * fz)
        ix, iy, iz = int(bx), int(by), int(bz)
        acc = 0.0
        for dx in range(2):
            wx = ux if dx else 1.0 - ux
            for dy in range(2):
                wy = uy if dy else 1.0 - uy
                for dz in range(2):
                    wz = uz if dz else 1.0 - uz
                    acc += wx * wy * wz * _hash(ix + dx, iy + dy, iz + dz, seed)
        out[n] = acc
    return out


OCTAVE_RATIO = 2.03  # feature size of one octave over the next's (not 2, so that lattices do not line up)


def resolved(feature: float, footprint: np.ndarray | None) -> np.ndarray | float:
    """Share of a noise octave's contrast a pixel keeps: 1 where its features span 2 pixel footprints or more, 0 at
    half a footprint or less (the pixel averages them out), smooth between. A point sample would alias them instead."""
    if footprint is None:
        return 1.0
    x = np.clip((feature / footprint - 0.5) / 1.5, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def fbm(p: np.ndarray, *, seed: int, scale: float, octaves: int = 4, footprint: np.ndarray | None = None) -> np.ndarray:
    """Multi-octave noise in about [0, 1]; `scale` is the largest feature size in metres. With `footprint` (m on the
    surface per pixel, one per point) the octaves a pixel cannot resolve fade to their mean (band-limited texture)."""
    total = np.zeros(len(p))
    amp, norm = 1.0, 0.0
    q = p / scale
    for o in range(octaves):
        keep = resolved(scale / OCTAVE_RATIO ** o, footprint)
        total += amp * (keep * value_noise(np.ascontiguousarray(q, dtype=np.float64), seed + 17 * o) + (1 - keep) * 0.5)
        norm += amp
        amp *= 0.5
        q = q * OCTAVE_RATIO
    return total / norm


# Materials: base colour (B, G, R, 0..1) and how the texture is built.
MATERIALS = {
    0: ("sand", (0.55, 0.68, 0.74)),
    1: ("steel", (0.45, 0.50, 0.52)),
    2: ("paint_yellow", (0.15, 0.70, 0.85)),
    3: ("rust", (0.20, 0.33, 0.55)),
    4: ("panel", (0.55, 0.45, 0.30)),
    5: ("concrete", (0.62, 0.64, 0.63)),
    6: ("mud", (0.35, 0.45, 0.50)),
    7: ("paint_hazard", (0.15, 0.70, 0.85)),
}


GRAIN_SCALE = 0.012  # m: the finest surface detail (sediment, marine growth, pitting), resolved only at close range
GRAIN_CONTRAST = 0.6


def albedo(points: np.ndarray, material: np.ndarray, seed: int, footprint: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) BGR albedo in [0, 1] at surface points of the given material ids, band-limited to each point's pixel
    footprint (m) when given."""
    out = np.zeros((len(points), 3))
    coarse = fbm(points, seed=seed, scale=1.5, octaves=3, footprint=footprint)
    fine = fbm(points, seed=seed + 101, scale=0.12, octaves=3, footprint=footprint)
    grain = GRAIN_CONTRAST * (fbm(points, seed=seed + 202, scale=GRAIN_SCALE, octaves=2, footprint=footprint) - 0.5)
    for mid, (name, colour) in MATERIALS.items():
        sel = material == mid
        if not np.any(sel):
            continue
        c, f, g, p = coarse[sel], fine[sel], grain[sel], points[sel]
        fp = None if footprint is None else footprint[sel]
        base = np.asarray(colour)[None, :]
        if name in ("sand", "mud"):
            ripples = 0.5 + 0.5 * np.sin(p[:, 0] * 2.1 + 1.3 * np.sin(p[:, 1] * 0.7))
            shade = 0.25 + 0.45 * c + 0.7 * f + 0.15 * ripples + g
        elif name == "concrete":
            shade = 0.45 + 0.3 * c + 0.45 * f + g
        else:
            rust = np.clip((fbm(p, seed=seed + 7, scale=0.4, footprint=fp) - 0.55) * 4.0, 0.0, 1.0)[:, None]
            shade = 0.5 + 0.25 * c + 0.4 * f + g
            base = base * (1 - rust) + np.asarray(MATERIALS[3][1])[None, :] * rust
            if name == "paint_hazard":  # hazard stripes: markings a matcher can lock onto
                stripes = (np.floor((p[:, 0] + p[:, 1] + p[:, 2]) / 0.15) % 2 == 0)[:, None]
                base = np.where(stripes, base, base * 0.25)
        out[sel] = np.clip(base * shade[:, None], 0.0, 1.0)
    return out
