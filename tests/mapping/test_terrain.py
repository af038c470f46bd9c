"""The sounding grid: streamed in any order it bins like one batch; holes fill within the radius only."""

from __future__ import annotations

import numpy as np

from auvpost.mapping.rays import RayBatch
from auvpost.mapping.terrain import COVERAGE_INTERPOLATED, COVERAGE_SOUNDED, SoundingGrid, gridded_elevation


def _batch(points: np.ndarray) -> RayBatch:
    n = len(points)
    return RayBatch(np.zeros((n, 3)), points, np.ones(n, bool), np.array([0, n]))


def test_streamed_batches_grow_the_grid_and_bin_like_one_batch():
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-60, 80, 4000), rng.uniform(-70, 50, 4000), rng.normal(-40, 0.5, 4000)])
    order = np.argsort(-np.hypot(points[:, 0], points[:, 1]))  # far first: the grid grows every way
    one, streamed = SoundingGrid(0.5), SoundingGrid(0.5)
    one.add(_batch(points))
    for part in np.array_split(points[order[::-1]], 37):
        streamed.add(_batch(part))
    a, cov_a = gridded_elevation(one, 0.0)
    b, cov_b = gridded_elevation(streamed, 0.0)
    assert (a.x0, a.y0) == (b.x0, b.y0) and a.values.shape == b.values.shape
    assert np.array_equal(cov_a, cov_b)
    assert np.allclose(a.values, b.values, equal_nan=True, atol=1e-9)
    rows, cols = np.nonzero(cov_a == COVERAGE_SOUNDED)
    x, y = a.cell_centers(rows, cols)
    cell = np.floor(points[:, :2] / 0.5)
    for r, c, xc, yc in list(zip(rows, cols, x, y))[:50]:  # each cell is the mean of its own soundings
        mine = (cell[:, 0] == np.floor(xc / 0.5)) & (cell[:, 1] == np.floor(yc / 0.5))
        assert np.isclose(a.values[r, c], points[mine, 2].mean())


def test_holes_fill_within_the_radius_and_no_further():
    xs, ys = np.meshgrid(np.arange(0, 20, 0.1) + 0.05, np.arange(0, 20, 0.1) + 0.05)
    z = 0.05 * xs - 40.0  # a 5 % slope
    keep = ~((np.abs(xs - 5) < 0.25) | ((np.abs(xs - 15) < 1.5) & (np.abs(ys - 10) < 1.5)))  # a 0.5 m stripe, a 3 m hole
    grid = SoundingGrid(0.1)
    grid.add(_batch(np.column_stack([xs[keep], ys[keep], z[keep]])))
    elevation, coverage = gridded_elevation(grid, 0.4)
    stripe = np.abs(xs - 5) < 0.25
    assert (coverage[stripe] == COVERAGE_INTERPOLATED).all()
    # inverse-distance weighting is a weighted mean: off the stripe's middle it is off by up to slope × half-width
    assert np.abs(elevation.values[stripe] - z[stripe]).max() <= 0.05 * 0.25
    hole_centre = (np.abs(xs - 15) < 1.0) & (np.abs(ys - 10) < 1.0)
    assert np.isnan(elevation.values[hole_centre]).all()  # 1.5 m from any sounding: stays empty
