"""The mosaic's rule per cell: the sample nearest its nadir wins, NaN is no data, the first of equals stays."""

from __future__ import annotations

import numpy as np

from auvpost.sidescan.mosaic import Mosaic


def _swath(x: float, y: float, values: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One ping, one offset, one bin per value, every bin at (x, y)."""
    n = len(values)
    return np.full((1, 1, n), x), np.full((1, 1, n), y), np.array([values], float)


def test_the_sample_nearest_its_nadir_wins_and_nan_is_no_data():
    m = Mosaic(np.zeros(2), np.full(2, 2.0), 1.0)
    x, y, v = _swath(0.5, 0.5, [np.nan, 7.0, 3.0])
    m.add(x, y, np.array([1.0, 5.0, 9.0]), v)  # the NaN bin is nearest, so the next nearest (5 m) wins
    assert m.values[0, 0] == 7.0
    x, y, v = _swath(0.5, 0.5, [4.0])
    m.add(x, y, np.array([2.0]), v)  # a later line nearer its nadir replaces it
    assert m.values[0, 0] == 4.0
    m.add(x, y, np.array([2.0]), np.array([[9.0]]))  # an equal ground range does not: the first stays
    assert m.values[0, 0] == 4.0
    m.add(np.full((1, 1, 1), 5.0), np.full((1, 1, 1), 0.5), np.array([0.1]), np.array([[1.0]]))  # off the grid
    assert np.isnan(m.values[0, 1:]).all() and np.isnan(m.values[1:]).all()
