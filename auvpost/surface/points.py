"""The returns of a dive's range sensor, each placed with the pose at its own time (as the map places them),
thinned to one per cube as they stream in: memory follows the modelled surface, not the dive's length."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvpost.mapping.config import MapConfig
from auvpost.mapping.rays import RayStats, dive_rays, log_poses
from auvpost.surface.errors import SurfaceError

COMPACT_EVERY = 64  # batches between thinning passes


@dataclass
class Returns:
    """Thinned returns (the mean of each cube's) with the mean sensor position they were seen from, and per ping
    the sonar's fan: origin, the fan plane's normal, its centre axis and half-width (for what it could see)."""

    points: np.ndarray  # (N, 3) world
    origins: np.ndarray  # (N, 3)
    counts: np.ndarray  # (N,) raw returns per cube
    ping_origins: np.ndarray  # (K, 3)
    fan_normals: np.ndarray  # (K, 3)
    fan_axes: np.ndarray  # (K, 3)
    half_swath: np.ndarray  # (K,) rad
    frame: str
    stats: RayStats


class _Thinned:
    def __init__(self, spacing: float) -> None:
        self.spacing = spacing
        self.keys = np.zeros((0, 3), np.int64)
        self.sums = np.zeros((0, 6))
        self.counts = np.zeros(0, np.int64)

    def add(self, points: np.ndarray, origins: np.ndarray) -> None:
        self.keys = np.concatenate([self.keys, np.floor(points / self.spacing).astype(np.int64)])
        self.sums = np.concatenate([self.sums, np.hstack([points, origins])])
        self.counts = np.concatenate([self.counts, np.ones(len(points), np.int64)])

    def compact(self) -> None:
        if not len(self.keys):
            return
        keys, inverse = np.unique(self.keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        sums = np.zeros((len(keys), 6))
        np.add.at(sums, inverse, self.sums)
        self.keys, self.sums, self.counts = keys, sums, np.bincount(inverse, weights=self.counts).astype(np.int64)


def collect(log, map_config: MapConfig, *, spacing: float, box: tuple[np.ndarray, np.ndarray] | None,
            advance=lambda n: None) -> Returns:
    """Every hit of the log's sonar (within box, if given), thinned to `spacing`, with the pings' fans; advance(n)
    after each batch of n pings."""
    poses, frame = log_poses(log, map_config)
    stats = RayStats()
    thinned = _Thinned(spacing)
    fans: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = []
    for n, (pings, rays) in enumerate(dive_rays(log, map_config, stats, poses)):
        advance(pings)
        for a, b in zip(rays.scan_starts[:-1], rays.scan_starts[1:]):
            hit = rays.hits[a:b]
            ends, origins = rays.ends[a:b][hit], rays.origins[a:b][hit]
            if box is not None and len(ends):
                inside = np.all((ends >= box[0]) & (ends <= box[1]), axis=1)
                ends, origins = ends[inside], origins[inside]
            if len(ends) < 3:
                continue
            thinned.add(ends, origins)
            fans.append(_fan(ends, origins))
        if n % COMPACT_EVERY == COMPACT_EVERY - 1:
            thinned.compact()
    thinned.compact()
    if stats.hits == 0:
        raise SurfaceError(f"no usable sonar returns in {log.path} ({stats.beams} beams, {stats.invalid} invalid, "
                           f"{stats.no_navigation} without navigation)", hint="check the sonar topic and the navigation")
    counts = np.maximum(thinned.counts, 1)[:, None]
    means = thinned.sums / counts
    if fans:
        o, nrm, ax, half = (np.array([f[i] for f in fans]) for i in range(4))
    else:
        o = nrm = ax = np.zeros((0, 3))
        half = np.zeros(0)
    return Returns(means[:, :3], means[:, 3:], thinned.counts, o, nrm, ax, half, frame, stats)


def _fan(ends: np.ndarray, origins: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A ping's fan: (origin, unit normal of the beams' plane, its centre axis, half its angular width)."""
    origin = origins.mean(axis=0)
    d = ends - origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    normal = np.linalg.svd(d - d.mean(axis=0), full_matrices=False)[2][-1]
    axis = d.mean(axis=0)
    axis -= (axis @ normal) * normal
    axis /= np.linalg.norm(axis)
    half = float(np.max(np.arccos(np.clip(d @ axis, -1.0, 1.0))))
    return origin, normal, axis, half
