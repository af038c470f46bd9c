"""The georeferenced mosaic of side-scan lines: every ground-range sample placed by its ping's fix and heading,
overlapping samples resolved in favour of the one nearer its nadir (the sharper look, as mosaicking tools do)."""

from __future__ import annotations

import numpy as np


class Mosaic:
    """A north-up grid in a projected CRS, filled line by line: per cell the value of the sample with the
    smallest ground range so far."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, resolution: float) -> None:
        self.resolution = resolution
        self.x0, self.y0 = float(np.floor(lo[0] / resolution) * resolution), float(np.floor(lo[1] / resolution) * resolution)
        cols = int(np.ceil((hi[0] - self.x0) / resolution)) + 1
        rows = int(np.ceil((hi[1] - self.y0) / resolution)) + 1
        self.values = np.full((rows, cols), np.nan, np.float32)  # row 0 south
        self.nearest = np.full((rows, cols), np.inf, np.float32)

    def add(self, x: np.ndarray, y: np.ndarray, ground: np.ndarray, values: np.ndarray) -> None:
        """Samples at world points (x, y) with their ground ranges and values (NaN values are skipped)."""
        keep = np.isfinite(values) & np.isfinite(x) & np.isfinite(y)
        col = np.floor((x[keep] - self.x0) / self.resolution).astype(np.int64)
        row = np.floor((y[keep] - self.y0) / self.resolution).astype(np.int64)
        inside = (row >= 0) & (row < self.values.shape[0]) & (col >= 0) & (col < self.values.shape[1])
        row, col, g, v = row[inside], col[inside], ground[keep][inside], values[keep][inside]
        order = np.lexsort((g, row * self.values.shape[1] + col))  # per cell, the nearest-nadir sample first
        flat = (row * self.values.shape[1] + col)[order]
        first = np.concatenate([[True], flat[1:] != flat[:-1]])
        flat, g, v = flat[first], g[order][first], v[order][first]
        better = g < self.nearest.ravel()[flat]
        self.nearest.ravel()[flat[better]] = g[better]
        self.values.ravel()[flat[better]] = v[better]


def sample_positions(east: np.ndarray, north: np.ndarray, heading_deg: np.ndarray, ground: np.ndarray,
                     side: str, along: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of ground-range samples (pings × bins): starboard to the right of the heading (clockwise
    from north), port to the left, each spread `along` m behind and ahead of its ping (pings × offsets) so a
    ping's swath covers the gap to the next."""
    h = np.deg2rad(heading_deg)
    fwd = np.stack([np.sin(h), np.cos(h)], axis=-1)
    right = np.stack([np.cos(h), -np.sin(h)], axis=-1) * (1.0 if side == "starboard" else -1.0)
    px = east[:, None, None] + right[:, 0, None, None] * ground[None, None, :] + fwd[:, 0, None, None] * along[:, :, None]
    py = north[:, None, None] + right[:, 1, None, None] * ground[None, None, :] + fwd[:, 1, None, None] * along[:, :, None]
    return px, py
