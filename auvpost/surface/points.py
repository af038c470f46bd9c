"""The returns of a dive's range sensor, each placed with the pose at its own time (as the map places them),
thinned to one per cube as they stream in: memory follows the modelled surface, not the dive's length."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvpost.mapping.config import MapConfig
from auvpost.mapping.rays import RayStats, dive_rays, log_poses
from auvpost.surface.errors import SurfaceError
from auvpost.surface.registration import Registration, register_scans

COMPACT_EVERY = 64  # batches between thinning passes
SWEEP_MIN_RETURNS = 5000  # a ping with this many returns in the region is a scanner's sweep (a multibeam's has hundreds)


@dataclass
class Returns:
    """Thinned returns (the mean of each cube's) with the mean sensor position they were seen from, and per ping
    its footprint (Footprints: what it could see)."""

    points: np.ndarray  # (N, 3) world
    origins: np.ndarray  # (N, 3)
    counts: np.ndarray  # (N,) raw returns per cube
    footprints: Footprints
    frame: str
    stats: RayStats
    registration: Registration | None = None  # the sweeps' corrections, where a scanner's sweeps were registered


@dataclass
class Footprints:
    """Per ping, the window its beams covered: from `origins`, around the mean beam direction `axes`, the angles
    α = atan2(d·u, d·axis) across its widest spread u and β = asin(d·v) off it (v = axis × u) spanned by its
    returns, out to the farthest return. A multibeam's fan is a window of zero β width, a scanner's sweep a
    rectangle of both."""

    origins: np.ndarray  # (K, 3)
    axes: np.ndarray  # (K, 3)
    u: np.ndarray  # (K, 3)
    alpha: np.ndarray  # (K, 2) rad: min, max
    beta: np.ndarray  # (K, 2) rad: min, max
    reach: np.ndarray  # (K,) m

    @classmethod
    def of(cls, windows: list[tuple]) -> Footprints:
        if not windows:
            return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
        return cls(*(np.array([w[i] for w in windows]) for i in range(6)))

    def __len__(self) -> int:
        return len(self.origins)

    def angles(self, k: int, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(α, β) of unit directions in ping k's window frame."""
        axis, u = self.axes[k], self.u[k]
        v = np.cross(axis, u)
        return np.arctan2(directions @ u, directions @ axis), np.arcsin(np.clip(directions @ v, -1.0, 1.0))


class _Thinned:
    def __init__(self, spacing: float) -> None:
        self.spacing = spacing
        self.keys = np.zeros((0, 3), np.int64)
        self.sums = np.zeros((0, 6))
        self.counts = np.zeros(0, np.int64)

    def add(self, points: np.ndarray, origins: np.ndarray, counts: np.ndarray | None = None) -> None:
        """Raw returns, or means of `counts` returns each."""
        weights = np.ones(len(points), np.int64) if counts is None else counts
        self.keys = np.concatenate([self.keys, np.floor(points / self.spacing).astype(np.int64)])
        self.sums = np.concatenate([self.sums, np.hstack([points, origins]) * weights[:, None]])
        self.counts = np.concatenate([self.counts, weights])

    def means(self) -> tuple[np.ndarray, np.ndarray]:
        """(points, origins) of each cube (after compact)."""
        m = self.sums / np.maximum(self.counts, 1)[:, None]
        return m[:, :3], m[:, 3:]

    def compact(self) -> None:
        if not len(self.keys):
            return
        keys, inverse = np.unique(self.keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        sums = np.zeros((len(keys), 6))
        np.add.at(sums, inverse, self.sums)
        self.keys, self.sums, self.counts = keys, sums, np.bincount(inverse, weights=self.counts).astype(np.int64)


def collect(log, map_config: MapConfig, *, spacing: float, box: tuple[np.ndarray, np.ndarray] | None,
            register: bool = True, advance=lambda n: None) -> Returns:
    """Every hit of the log's sonar (within box, if given), thinned to `spacing`, with the pings' footprints;
    with register, a scanner's sweeps (pings of at least SWEEP_MIN_RETURNS returns) are registered onto each other
    first (surface.registration). advance(n) after each batch of n pings."""
    poses, frame = log_poses(log, map_config)
    stats = RayStats()
    thinned = _Thinned(spacing)
    sweeps: list[tuple[_Thinned, int]] = []  # a scanner's sweeps, kept apart until registered: (cloud, window)
    windows: list[tuple] = []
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
            if register and len(ends) >= SWEEP_MIN_RETURNS:
                sweep = _Thinned(spacing)
                sweep.add(ends, origins)
                sweep.compact()
                sweeps.append((sweep, len(windows)))
            else:
                thinned.add(ends, origins)
            windows.append(_window(ends, origins))
        if n % COMPACT_EVERY == COMPACT_EVERY - 1:
            thinned.compact()
    if stats.hits == 0:
        raise SurfaceError(f"no usable sonar returns in {log.path} ({stats.beams} beams, {stats.invalid} invalid, "
                           f"{stats.no_navigation} without navigation)", hint="check the sonar topic and the navigation")
    registration = register_scans([s.means()[0] for s, _ in sweeps], spacing) if len(sweeps) >= 2 else None
    for k, (sweep, w) in enumerate(sweeps):
        points, origins = sweep.means()
        if registration is not None:
            c = registration.corrections[k]
            points, origins = points @ c[:3, :3].T + c[:3, 3], origins @ c[:3, :3].T + c[:3, 3]
            o, axis, u, *rest = windows[w]
            windows[w] = (c[:3, :3] @ o + c[:3, 3], c[:3, :3] @ axis, c[:3, :3] @ u, *rest)
        thinned.add(points, origins, sweep.counts)
    thinned.compact()
    points, origins = thinned.means()
    return Returns(points, origins, thinned.counts, Footprints.of(windows), frame, stats, registration)


def _window(ends: np.ndarray, origins: np.ndarray) -> tuple:
    """A ping's footprint (the fields of Footprints, one ping's): its beams' directions about their mean, the
    widest spread u first."""
    origin = origins.mean(axis=0)
    d = ends - origin
    dist = np.linalg.norm(d, axis=1)
    d /= dist[:, None]
    axis = d.mean(axis=0)
    axis /= np.linalg.norm(axis)
    across = d - np.outer(d @ axis, axis)
    u = np.linalg.svd(across, full_matrices=False)[2][0]
    u -= (u @ axis) * axis
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    alpha, beta = np.arctan2(d @ u, d @ axis), np.arcsin(np.clip(d @ v, -1.0, 1.0))
    return origin, axis, u, (alpha.min(), alpha.max()), (beta.min(), beta.max()), float(dist.max())
