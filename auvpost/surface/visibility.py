"""What the sonar could see of a true surface: a point is seen when some ping's fan passes through it (within
half the fan's thickness), within the fan's width, with nothing of the truth between it and the sonar. Recall
is measured on these points only, as photogrammetry's is on what its cameras saw."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from auvpost.surface.points import Returns

OCCLUSION_TOLERANCE = 0.05  # m: a ray that meets the truth this close before the point still sees it


def seen_by_sonar(points: np.ndarray, truth: o3d.geometry.TriangleMesh, returns: Returns, fan_thickness: float) -> np.ndarray:
    """(N,) True where some ping of `returns` sees the point."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(truth))
    seen = np.zeros(len(points), bool)
    for origin, normal, axis, half in zip(returns.ping_origins, returns.fan_normals, returns.fan_axes, returns.half_swath):
        d = points - origin
        candidate = ~seen & (np.abs(d @ normal) <= fan_thickness / 2)
        if not candidate.any():
            continue
        idx = np.nonzero(candidate)[0]
        dist = np.linalg.norm(d[idx], axis=1)
        direction = d[idx] / dist[:, None]
        in_plane = direction - (direction @ normal)[:, None] * normal
        angle = np.arccos(np.clip((in_plane @ axis) / np.maximum(np.linalg.norm(in_plane, axis=1), 1e-12), -1, 1))
        idx, dist, direction = idx[angle <= half], dist[angle <= half], direction[angle <= half]
        if not len(idx):
            continue
        rays = np.hstack([np.broadcast_to(origin, (len(idx), 3)), direction]).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        seen[idx[hit >= dist - OCCLUSION_TOLERANCE]] = True
    return seen
