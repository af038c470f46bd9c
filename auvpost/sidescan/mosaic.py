"""The georeferenced mosaic of side-scan lines: every ground-range sample placed by its ping's fix and heading,
overlapping samples resolved in favour of the one nearer its nadir (the sharper look, as mosaicking tools do)."""

from __future__ import annotations

import numba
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
        self.nearest = np.full((rows, cols), np.inf)  # float64: equal ground ranges stay equal (the first wins)

    def add(self, x: np.ndarray, y: np.ndarray, ground: np.ndarray, values: np.ndarray) -> None:
        """A side's swath: world points x, y (pings × offsets × bins), each bin's ground range (bins,) and each
        ping's value per bin (pings × bins; NaN is skipped)."""
        _add_nearest(self.values, self.nearest, np.ascontiguousarray(x, np.float64), np.ascontiguousarray(y, np.float64),
                     np.ascontiguousarray(ground, np.float64), np.ascontiguousarray(values, np.float64),
                     self.x0, self.y0, self.resolution)


@numba.njit(cache=True)
def _add_nearest(grid, nearest, x, y, ground, values, x0, y0, resolution):
    """Per cell, the sample with the smallest ground range so far (the first of equals, in the swath's order)."""
    rows, cols = grid.shape
    for p in range(x.shape[0]):
        for o in range(x.shape[1]):
            for b in range(x.shape[2]):
                v, xs, ys = values[p, b], x[p, o, b], y[p, o, b]
                if not (np.isfinite(v) and np.isfinite(xs) and np.isfinite(ys)):
                    continue
                c = int(np.floor((xs - x0) / resolution))
                r = int(np.floor((ys - y0) / resolution))
                if r < 0 or r >= rows or c < 0 or c >= cols:
                    continue
                if ground[b] < nearest[r, c]:
                    nearest[r, c] = ground[b]
                    grid[r, c] = v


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
