"""Simulated 3D scanners: the ideal one of the NBV closed loop (rays cast through the true scene from a viewpoint,
up to the scanner's range), the laser scanner a scanning dive logs (a line swept across a window from the moving
vehicle, with range noise and dropouts), and the points of the true objects' surfaces that a scan's coverage is
measured on. Knows nothing of planning: the closed loop of `plan scan` against the ideal scanner lives with the
tests and benchmarks (tests/planning/closed_loop.py)."""

from __future__ import annotations

import numpy as np

from auvpost.geometry import quat_to_matrix
from auvpost.io.records import SonarPing
from auvpost.sim.config import ScannerSimConfig
from auvpost.sim.scene import Scene
from auvpost.sim.sensors import RayScene

SCANNER_FRAME = "scanner"
WATER_ATTENUATION = 0.15  # 1/m: a green laser's two-way loss in coastal water (intensity only)


def object_surface_samples(scene: Scene, spacing: float = 0.25) -> np.ndarray:
    """Points on the objects' surfaces a scanner can see: not facing down, above the seabed by a voxel or more.
    Uniform over the area, drawn from the scene's seed, so that a coverage score is the same on every run."""
    rng = np.random.default_rng(scene.seed)
    pts = []
    for obj in scene.objects:
        mesh = obj.world_mesh()
        mesh.compute_triangle_normals()
        v, tri = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
        a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
        areas = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        idx = rng.choice(len(tri), size=max(100, int(areas.sum() / spacing ** 2)), p=areas / areas.sum())
        r1, r2 = np.sqrt(rng.random(len(idx)))[:, None], rng.random(len(idx))[:, None]
        p = (1 - r1) * a[idx] + r1 * (1 - r2) * b[idx] + r1 * r2 * c[idx]
        n = np.asarray(mesh.triangle_normals)[idx]
        keep = (n[:, 2] > -0.5) & (p[:, 2] > scene.seabed.height(p[:, 0], p[:, 1]) + 0.6)
        pts.append(p[keep])
    return np.concatenate(pts)


class RangeScanner:
    """scan(position, directions, max_range) → (ray ends (N, 3), hit (N,)): a miss ends at max_range."""

    def __init__(self, scene: Scene) -> None:
        self.rays = RayScene(scene)

    def scan(self, position: np.ndarray, directions: np.ndarray, max_range: float) -> tuple[np.ndarray, np.ndarray]:
        hit = self.rays.cast(np.asarray(position, float)[None], directions)
        got = hit["hit"] & (hit["t"] <= max_range)
        t = np.where(got, hit["t"], max_range)
        return position + directions * t[:, None], got


class LaserScanner:
    """sweep(t0, tilt, poses, rng) → one sweep as a SonarPing in the scanner's frame (axes as base_link's):
    `columns` lines across the window (azimuth −hfov/2 … hfov/2 left to right of the bow), each of `rows`
    points from tilt − vfov/2 to tilt + vfov/2, measured one line at a time from where the vehicle is then
    (time_offsets after t0); misses and dropouts invalid."""

    def __init__(self, rays: RayScene, config: ScannerSimConfig) -> None:
        self.rays, self.config = rays, config
        self.mount = np.asarray(config.mount_xyz, float)

    def sweep(self, t0: float, tilt: float, poses, rng: np.random.Generator) -> SonarPing:
        c = self.config
        az = np.deg2rad(np.linspace(c.hfov_deg / 2, -c.hfov_deg / 2, c.columns))
        el = tilt + np.deg2rad(np.linspace(-c.vfov_deg / 2, c.vfov_deg / 2, c.rows))
        a, e = np.meshgrid(az, el, indexing="ij")  # (columns, rows)
        dirs = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)
        offsets = np.repeat(np.arange(c.columns) * (c.sweep_time / c.columns), c.rows)
        pos, quat = poses(t0 + offsets[:: c.rows])
        r_wb = quat_to_matrix(quat)
        origins = np.repeat(pos + r_wb @ self.mount, c.rows, axis=0)
        world = np.einsum("nij,nj->ni", np.repeat(r_wb, c.rows, axis=0), dirs)
        hit = self.rays.cast(origins, world)
        t = hit["t"]
        valid = hit["hit"] & (t <= c.range) & (rng.random(len(t)) >= c.dropout)
        t = np.where(valid, t, 0.0)
        ranges = np.where(valid, t + rng.normal(0.0, 1.0, len(t)) * (c.range_noise + c.range_noise_rel * t), np.nan)
        cos_inc = np.abs(np.sum(hit["normal"] * world, axis=1))
        intensity = np.where(valid, 1000.0 * cos_inc * np.exp(-WATER_ATTENUATION * t), 0.0)
        return SonarPing(t=float(t0), frame_id=SCANNER_FRAME, directions=dirs, ranges=ranges, intensities=intensity,
                         valid=valid, angles=a.ravel(), time_offsets=offsets, max_range=c.range)
