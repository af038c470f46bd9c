"""The 3D DDA (Amanatides & Woo) over a dense voxel grid, shared by the coverage audit and the NBV planner."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def dda_start(eye, d, origin, res):
    """(voxel index, step, t_max, t_delta) of a ray from eye along unit d through the grid whose voxel [0, 0, 0]
    has its corner at origin; t in metres along the ray."""
    g = (eye - origin) / res
    idx = np.floor(g).astype(np.int64)
    step = np.zeros(3, np.int64)
    t_max = np.full(3, np.inf)
    t_delta = np.full(3, np.inf)
    for a in range(3):
        if d[a] > 0:
            step[a], t_max[a], t_delta[a] = 1, (idx[a] + 1 - g[a]) * res / d[a], res / d[a]
        elif d[a] < 0:
            step[a], t_max[a], t_delta[a] = -1, (g[a] - idx[a]) * res / -d[a], res / -d[a]
    return idx, step, t_max, t_delta


@numba.njit(cache=True)
def dda_axis(t_max):
    """The axis whose voxel boundary the ray crosses next."""
    a = 0
    if t_max[1] < t_max[a]:
        a = 1
    if t_max[2] < t_max[a]:
        a = 2
    return a
