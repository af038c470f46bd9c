"""A simulated 3D scanner: rays cast through the true scene from a viewpoint, up to the scanner's range; and the
points of the true objects' surfaces that a scan's coverage is measured on. Knows nothing of planning: the
closed loop of `plan scan` against it lives with the tests and benchmarks (tests/planning/closed_loop.py)."""

from __future__ import annotations

import numpy as np

from auvpost.sim.scene import Scene
from auvpost.sim.sensors import RayScene


def object_surface_samples(scene: Scene, spacing: float = 0.25) -> np.ndarray:
    """Points on the objects' surfaces a scanner can see: not facing down, above the seabed by a voxel or more."""
    pts = []
    for obj in scene.objects:
        mesh = obj.world_mesh()
        mesh.compute_triangle_normals()
        area = mesh.get_surface_area()
        pcd = mesh.sample_points_uniformly(number_of_points=max(100, int(area / spacing ** 2)), use_triangle_normal=True)
        p, n = np.asarray(pcd.points), np.asarray(pcd.normals)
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
